"""The tuner's plant set, and every loop of a candidate controller on it, evaluated fast.

:func:`plant_set` turns a scenario and a :class:`~scaralab.tuning.spec.PlantSet` into plants: a pose (elbow, wrist),
a true robot (the scenario's robot carrying the payload, its links' masses and inertias off by the inertia error)
and the nominal robot the controller holds (the scenario's, unchanged: the controller does not know the wafer or
the error).

:class:`LoopSet` holds, per plant, the part of the linear servo loop that the outer gains do not change — the true
plant lifted to the servo rate with its current loop, the computation delay and the velocity sensing, from the
current command to (q, w): the same blocks :func:`scaralab.analysis.loops.loop_analysis` joins, built by the same
functions and joined with python-control's ``interconnect`` — once, as a state-space model and as its frequency
response on a grid. A candidate controller (a :class:`ServoConfig` with the same current loop) is then its law's
own linear model at each pose, and the loops of every plant follow by matrix algebra on the grid: the loop-at-a-time
L_j of each axis (broken at its command, the others closed), S_j = 1/(1 + L_j), the compliance |q_j / τ_j| (a torque
disturbance at the axis), and the closed loop's poles (stability). The margins are read off the grid
(:func:`grid_margins`: crossings located by linear interpolation) — the search's fast measure; the tuner's result is
then checked by the exact :func:`~scaralab.analysis.loops.loop_analysis` at every plant (its certificate), and the
two agree within the grid's resolution (tests/test_tuning.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..analysis import loops as _loops
from ..control.servo import ServoConfig
from ..model.dynamics import mass_matrix
from ..model.records import Payload, Robot, replace
from ..sim.conditions import Conditions, nominal_robot
from ..sim.simulate import Scenario
from .spec import PlantSet

__all__ = ["Plant", "plant_set", "LoopSet", "LoopMetrics", "grid_margins", "GRID_POINTS"]

#: points of the search's log frequency grid (0.05 Hz to 0.98 of the servo Nyquist frequency): 3 % spacing, within
#: the grid allowance of a well-damped loop's margins (tests/test_tuning.py); more points cost time linearly
GRID_POINTS = 360


@dataclasses.dataclass(frozen=True)
class Plant:
    """One plant of the set: the pose q (4), the true robot and its labels."""

    q: np.ndarray
    robot: Robot
    elbow_deg: float
    wrist_deg: float
    payload_kg: float
    inertia_error: float

    @property
    def label(self) -> str:
        return f"elbow {self.elbow_deg:g} deg, wrist {self.wrist_deg:g} deg, payload {self.payload_kg:g} kg" + (
            f", inertia error {self.inertia_error:+g}" if self.inertia_error else ""
        )


def _payload(mass: float, offset: float) -> Payload:
    """A payload of ``mass`` at ``offset``: the 300 mm wafer's shape (a thin disc), scaled to the mass."""
    if mass == 0.0:
        return Payload()
    return Payload(mass=mass, offset=offset, inertia=0.5 * mass * 0.150**2)


def _with_inertia_error(robot: Robot, err: float) -> Robot:
    if err == 0.0:
        return robot
    f = 1.0 + err
    links = {
        name: dict(length=k.length, com=k.com, inertia=k.inertia * f, mass=k.mass * f)
        for name, k in zip(("shoulder", "elbow", "wrist"), robot.links.as_tuple())
    }
    data = robot.model_dump()
    data["links"] = links
    data["z_axis"] = dict(data["z_axis"], moving_mass=robot.z_axis.moving_mass * f)
    return type(robot)(**data)


def plant_set(robot: Robot, plants: PlantSet) -> list[Plant]:
    """Every (elbow, wrist, payload, inertia error) of ``plants`` on ``robot`` (shoulder at 0, z at mid-stroke)."""
    z_mid = 0.5 * sum(robot.limits.z.position)
    out = []
    for err in plants.inertia_errors:
        base = _with_inertia_error(robot, err)
        for m in plants.payloads_kg:
            rob = replace(base, payload=_payload(m, plants.payload_offset).model_dump())
            for e in plants.elbow_deg:
                for w in plants.wrist_deg:
                    q = np.array([0.0, math.radians(e), math.radians(w), z_mid])
                    out.append(Plant(q, rob, float(e), float(w), float(m), float(err)))
    return out


def grid_margins(loop: np.ndarray, w: np.ndarray) -> dict[str, np.ndarray]:
    """Margins of the loops ``loop`` (..., n_w) on the grid ``w`` [rad/s], crossings by linear interpolation.

    Returns arrays over the leading axes: ``gm_db`` (the smallest |20 log10 |L|| at a phase crossover, Re L < 0;
    inf without one), ``pm_deg`` (the smallest 180° + ∠L at a gain crossover; inf without one), ``dm_s`` (the
    smallest phase margin / crossover frequency), ``wc`` (the crossover of the smallest phase margin [rad/s]) and
    ``ms`` (max |1/(1 + L)| on the grid).
    """
    lw = np.asarray(loop, complex)
    lead = lw.shape[:-1]
    lw2 = lw.reshape(-1, lw.shape[-1])
    n = lw2.shape[0]
    gm = np.full(n, np.inf)
    pm = np.full(n, np.inf)
    dm = np.full(n, np.inf)
    wc = np.full(n, np.nan)
    mag = np.abs(lw2)
    ms = np.max(1.0 / np.abs(1.0 + lw2), axis=1)
    im = lw2.imag
    # phase crossovers: Im L changes sign with Re L < 0
    r, k = np.nonzero(np.sign(im[:, :-1]) * np.sign(im[:, 1:]) <= 0)
    if r.size:
        t = np.where(im[r, k] != im[r, k + 1], im[r, k] / (im[r, k] - im[r, k + 1]), 0.0)
        re = lw2[r, k].real + t * (lw2[r, k + 1].real - lw2[r, k].real)
        keep = re < 0
        val = np.abs(20.0 * np.log10(np.maximum(np.abs(re[keep]), 1e-300)))
        np.minimum.at(gm, r[keep], val)
    # gain crossovers: |L| − 1 changes sign
    d = mag - 1.0
    r, k = np.nonzero(np.sign(d[:, :-1]) * np.sign(d[:, 1:]) < 0)
    if r.size:
        t = d[r, k] / (d[r, k] - d[r, k + 1])
        lc = lw2[r, k] + t * (lw2[r, k + 1] - lw2[r, k])
        wx = w[k] + t * (w[k + 1] - w[k])
        p = np.degrees(np.angle(-lc))
        np.minimum.at(dm, r, np.maximum(p, 0.0) * math.pi / 180.0 / wx)
        np.minimum.at(pm, r, p)
        at = p == pm[r]  # the crossover where each loop's smallest phase margin is attained
        wc[r[at]] = wx[at]
    return {
        "gm_db": gm.reshape(lead),
        "pm_deg": pm.reshape(lead),
        "dm_s": dm.reshape(lead),
        "wc": wc.reshape(lead),
        "ms": ms.reshape(lead),
    }


@dataclasses.dataclass(frozen=True)
class LoopMetrics:
    """The loops of one candidate on every plant: arrays (n_plants, 4) unless noted."""

    gm_db: np.ndarray
    pm_deg: np.ndarray
    dm_s: np.ndarray
    wc: np.ndarray
    ms: np.ndarray
    compliance: np.ndarray  # peak |q_j / τ_j| [rad/(N·m), m/N for z]
    bandwidth: np.ndarray  # −3 dB bandwidth of the feedback response q_j / q_ref,j [rad/s] (nan: not on the grid)
    stable: np.ndarray  # (n_plants,) every closed-loop pole inside the unit circle
    spectral_radius: np.ndarray  # (n_plants,)


def _abcd(sys) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return tuple(np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))


class LoopSet:
    """The gain-independent part of the servo loop on every plant (module docstring).

    ``config`` fixes what the part holds (the current loop gains, the sensing filters, the servo and current rates);
    ``conditions`` the sensing (ideal velocity or the filtered difference) and viscous friction; ``delay`` the
    computation delay [servo samples]; ``nominal`` the controller's model; ``progress(done, total)``, if given, is
    called after each plant's part is built.
    """

    def __init__(self, config: ServoConfig, nominal: Robot, plants: list[Plant], conditions: Conditions, delay: int,
                 frequencies: np.ndarray | None = None, *, progress=None):  # fmt: skip
        import control as ct  # imported here: python-control takes seconds to import

        self.config, self.nominal, self.plants, self.conditions, self.delay = config, nominal, plants, conditions, delay
        self.ts = config.servo_period
        w = _loops.default_frequencies(config, GRID_POINTS) if frequencies is None else frequencies
        self.w = np.asarray(w, float)
        names = _loops._names
        ss, freq = [], []
        for k, p in enumerate(plants):
            parts = [_loops._plant(p.robot, p.q, config, conditions, nominal), _loops._delay_line(delay, self.ts),
                     _loops._sensing(config, conditions)[0]]  # fmt: skip
            side = ct.interconnect(parts, inplist=names("c"), outlist=names("q", "w"), check_unused=False, name="side")
            a, b, c, d = _abcd(side)
            if np.any(d != 0.0):  # pragma: no cover - the lifted plant is strictly proper at the servo rate
                raise ValueError("the plant side has a direct feedthrough: the closed-loop formula needs D = 0")
            ss.append((a, b, c))
            freq.append(_loops._freq((a, b, c, d), self.w, self.ts))  # (n_w, 8, 4)
            if progress is not None:
                progress(k + 1, len(plants))
        self._ss = ss
        self._g = np.stack(freq)  # (n_plants, n_w, 8, 4): c -> (q, w) on the grid
        self.kt = np.array([[dd.motor.torque_constant for dd in p.robot.drives.as_tuple()] for p in plants])
        # poses: the law's linear model depends on the pose only through the nominal robot at q
        self._pose_keys = [tuple(np.round(p.q, 12)) for p in plants]

    def _controllers(self, config: ServoConfig):
        """The law's linear model per plant, stacked: (A, B over (e, w), C, D over (e, w)) per distinct pose, the
        frequency responses (n_plants, n_w, 4, 8) and the command matrices N (n_plants, 4, 4). A law whose feedback
        does not depend on the pose (``ControlLaw.pose_independent_feedback``) is built once."""
        law = config.control_law
        once = law.feedback_independent_of_pose(config)
        built: dict = {}
        keys = [() if once else k for k in self._pose_keys]
        if not once and hasattr(law, "linear_models"):
            # the law builds its model at every pose at once (its pose-independent part once)
            first = {}
            for key, p in zip(keys, self.plants):
                first.setdefault(key, p.q)
            models = law.linear_models(config, self.nominal, list(first.values()), self.w)
            for (key, q), (a, b, c, d, f) in zip(first.items(), models):
                n = np.asarray(law.command_matrix(config, self.nominal, q), float)
                built[key] = (a, b[:, :8], c, d[:, :8], f[..., :8], n, f[..., 8:12])
            return [built[k] for k in keys]
        for key, p in zip(keys, self.plants):
            if key in built:
                continue
            k = law.linear_controller(config, self.nominal, p.q)
            a, b, c, d = _abcd(k)
            b, d = b[:, :12], d[:, :12]  # inputs e0..e3, w0..w3, qde0..qde3 (LINEAR_INPUTS' order)
            n = np.asarray(law.command_matrix(config, self.nominal, p.q), float)
            f = _loops._freq((a, b, c, d), self.w, self.ts)
            built[key] = (a, b[:, :8], c, d[:, :8], f[..., :8], n, f[..., 8:12])
        return [built[k] for k in keys]

    def evaluate(self, config: ServoConfig, axes=range(4), *, poles: bool = True) -> LoopMetrics:
        """The loops of ``config`` (its law's linear model, with this set's current loop) on every plant; ``axes``:
        the axes whose loop-at-a-time margins are wanted (the others' are left at inf); ``poles``: check the
        closed loop's poles (else ``stable`` is all True)."""
        ks = self._controllers(config)
        n_p = len(self.plants)
        g = self._g  # (n_p, n_w, 8, 4)
        kf = np.stack([k[4] for k in ks])  # (n_p, n_w, 4, 8)
        nm = np.stack([k[5] for k in ks])[:, None]  # (n_p, 1, 4, 4)
        sgn = np.r_[-np.ones(4), np.ones(4)]  # [e; w] = S [q; w]: e = −q in the broken loop
        ksg = kf @ (sgn[:, None] * g)  # (n_p, n_w, 4, 4): c -> uc
        lm = -(ksg @ nm)  # broken at the command: x -> c = N x -> (q, w) -> (e, w) -> uc; L = −(K S G N)
        ainv = np.linalg.inv(np.eye(4) + lm)  # (I − K S G N)⁻¹ = (I + L)⁻¹, the one inverse per frequency
        loops = loop_at_a_time(lm, axes, ainv=ainv)
        # the position responses, by the push-through identity (I − N K)⁻¹ N = N (I − K N)⁻¹ with K = K S G (so no
        # second inverse): c = (I − N K)⁻¹ (…) and (I − N K)⁻¹ = I + N (I − K N)⁻¹ K
        gq = g[..., :4, :]
        dq = gq @ nm @ ainv  # G_q N (I − K N)⁻¹
        # torque disturbance τ at the plant input (c = N uc + Kt⁻¹ τ): q_j / τ_j = [G_q (I − N K)⁻¹]_jj / K_t,j
        diag = np.diagonal(gq, axis1=-2, axis2=-1) + np.einsum("pwik,pwki->pwi", dq, ksg)
        comp = np.max(np.abs(diag) / self.kt[:, None, :], axis=1)
        # feedback response q_j / q_ref,j through the error terms (the loop analysis' definition): e = q_ref − q and,
        # for a law that tracks q̇_d itself (computed torque's ė = q̇_d − q̂̇), q̇_de = jω q_ref; so
        # q = G_q (I − N K)⁻¹ N (K_e + jω K_qde) q_ref = G_q N (I − K N)⁻¹ (K_e + jω K_qde) q_ref
        kqde = np.stack([k[6] for k in ks])
        right = kf[..., :4] + 1j * self.w[None, :, None, None] * kqde
        fbr = np.moveaxis(np.abs(np.einsum("pwik,pwki->pwi", dq, right)), 1, 2)
        stable = np.ones(n_p, bool)
        rho = np.zeros(n_p)
        if poles:
            for i, ((ag, bg, cg), (ak, bk, ck, dk, _, n, _)) in enumerate(zip(self._ss, ks)):
                sc = sgn[:, None] * cg
                top = np.hstack([ag + bg @ n @ dk @ sc, bg @ n @ ck])
                acl = np.vstack([top, np.hstack([bk @ sc, ak])]) if ak.size else top[:, : ag.shape[0]]
                ev = np.linalg.eigvals(acl)
                rho[i] = float(np.max(np.abs(ev))) if ev.size else 0.0
            stable = rho < 1.0
        m = grid_margins(loops, self.w)
        for key in ("gm_db", "pm_deg", "dm_s", "ms"):
            m[key][:, [j for j in range(4) if j not in axes]] = np.nan
        bw = _first_below(fbr, self.w)
        return LoopMetrics(m["gm_db"], m["pm_deg"], m["dm_s"], m["wc"], m["ms"], comp, bw, stable, rho)


def loop_at_a_time(lm: np.ndarray, axes=range(4), *, ainv: np.ndarray | None = None) -> np.ndarray:
    """Each axis' loop with the other axes' loops closed, (…, 4, 4) broken loop matrix → (n_p, 4, n_w).

    ``lm`` is L (n_p, n_w, 4, 4), the loop broken at every axis' command. With A = I + L, [A⁻¹]_jj = 1 / (1 + L_j)
    (the Schur complement of the other axes' closed loops), so S_j = [A⁻¹]_jj and L_j = 1 / S_j − 1: one 4×4 inverse
    per frequency for all axes, against the direct L_jj − L_jo (I + L_oo)⁻¹ L_oj per axis
    (tests/test_tuning.py::test_loop_at_a_time_equals_the_schur_complement_per_axis). Axes not in ``axes`` get
    1e-12 (no loop). ``ainv``: (I + L)⁻¹ where the caller has it.
    """
    n_p, n_w = lm.shape[:2]
    sd = np.diagonal(np.linalg.inv(np.eye(4) + lm) if ainv is None else ainv, axis1=-2, axis2=-1)  # (n_p, n_w, 4)
    loops = np.full((n_p, 4, n_w), 1e-12 + 0j)
    idx = list(axes)
    loops[:, idx] = np.moveaxis(1.0 / sd[..., idx] - 1.0, 1, 2)
    return loops


def _first_below(mag: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The first frequency where ``mag`` (..., n_w) falls below its first value / √2 (interpolated; nan: never)."""
    level = mag[..., :1] / math.sqrt(2.0)
    below = mag < level
    idx = np.argmax(below, axis=-1)
    any_ = np.any(below, axis=-1)
    k = np.maximum(idx, 1)
    m0 = np.take_along_axis(mag, (k - 1)[..., None], -1)[..., 0]
    m1 = np.take_along_axis(mag, k[..., None], -1)[..., 0]
    lv = level[..., 0]
    t = np.where(m0 != m1, (m0 - lv) / (m0 - m1), 0.0)
    out = w[k - 1] + t * (w[k] - w[k - 1])
    return np.where(any_, out, np.nan)


def scenario_parts(scenario: Scenario):
    """(servo, robot, nominal, conditions) of a scenario, its nominal robot drawn as ``simulate`` draws it."""
    nom = scenario.nominal or nominal_robot(scenario.robot, scenario.mismatch, np.random.default_rng(scenario.seed))
    return scenario.servo, scenario.robot, nom, scenario.conditions


def reference_inertias(plants: list[Plant], *, heaviest: bool = False) -> np.ndarray:
    """The smallest (or with ``heaviest`` the largest) true diagonal inertia M_jj over the plants (rotor inertias
    included) [kg·m², kg for z]."""
    d = [np.diag(mass_matrix(p.robot, p.q)) for p in plants]
    return np.max(d, axis=0) if heaviest else np.min(d, axis=0)
