"""The base parameters from a drive log: weighted least squares, physically consistent, and the robot they make.

The model (:mod:`scaralab.model.regressor`) is τ = Y(q, q̇, q̈)·β, β the 15 base parameters. The estimate:

1. the log processed (:mod:`scaralab.identification.processing`) and Y stacked over its samples;
2. rank: Y's columns scaled to unit norm and QR-factorised with pivoting; a parameter whose column the log leaves
   (numerically) dependent on the others is refused by name — the log does not excite it;
3. ordinary least squares, then **weighted** least squares with each axis's rows weighted by the inverse of its
   residual standard deviation (the axes' torques differ in size and noise); the covariance is
   s²·(YᵀWY)⁻¹ with s² the weighted residual variance, each parameter's standard deviation its diagonal's root;
4. **physical consistency** with the parameters the torques cannot separate held at their nominal values (link
   masses, the shoulder link's centroid, rotor inertias, payload): every link's centroid on the link
   (0 ≤ L ≤ R), every centroidal inertia ≥ 0, the Z axis's moving mass at least the arm's, friction ≥ 0. When the
   least-squares estimate breaks one of them, the weighted problem is solved again under them (SLSQP: bounds and
   two convex constraints), and the identification says which were active;
5. the identified robot: the nominal record with every parameter the base parameters determine set from them
   (:func:`identified_robot`); its dynamics equal τ = Y·β̂ exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, optimize

from ..errors import ParameterError, PoorlyExcitedError
from ..model.friction import rescaled_bristles
from ..model.records import JOINT_NAMES, Robot, replace
from ..model.regressor import BASE_PARAMETERS, N_BASE, base_parameters, base_regressor
from .log import DriveLog, check_efforts, check_positions, check_speeds, num
from .processing import Processed, process_log

__all__ = [
    "Identification",
    "Validation",
    "identify",
    "identified_robot",
    "validate",
    "KEPT_NOMINAL",
    "POORLY_EXCITED",
    "NEGLIGIBLE_EFFECT",
    "BOUND_TOLERANCE",
    "POORLY_CONDITIONED",
]

#: the largest relative standard deviation of a parameter that :func:`identify` accepts without
#: ``allow_poorly_excited``: above it the 2σ interval holds zero (docs/identification.md, "Poorly excited logs":
#: well-excited logs measured at most 0.29, the first second of an excitation without its period 0.93 to 6)
POORLY_EXCITED = 0.5
#: the largest condition number σ_max/σ_min of the stacked regressor (each column scaled to unit norm) that
#: :func:`identify` accepts without ``allow_poorly_excited``: above it some parameters are nearly collinear in the
#: log, and the errors its standard deviations do not hold (noise in the differentiated positions, model error)
#: grow with it (docs/identification.md, "Poorly excited logs": well-excited logs measured 4.4 to 6.9, the first 2 s
#: of the paper robot's excitation without its period 24, its rigid-body parameters 23 % off at a relative std of
#: 0.36; its first 3 s 6.1, 0.5 % off)
POORLY_CONDITIONED = 15.0
#: a parameter's relative standard deviation is measured against max(|value|, the value whose term reaches this
#: fraction of its axis's peak torque): a term below 1 % of the torque is known well enough when known to itself
NEGLIGIBLE_EFFECT = 0.01
#: a physical bound broken by no more than this fraction of the parameter's scale (an inertia of −1.9e-11 kg·m²
#: against the paper robot's A3 = 0.028 kg·m²: the optimiser's rounding) is met, the value snapped onto the bound
BOUND_TOLERANCE = 1e-9

#: what the torques cannot separate, kept at the nominal robot's values, and what was identified in their place
KEPT_NOMINAL = {
    "links.*.mass, links.shoulder.com": "kept where the identified A1–A3, h2, h3 leave them a physical robot, else "
    "moved the least (in ratio) that makes it one; A1 sets links.shoulder.inertia, A2 and h2 links.elbow.inertia "
    "and .com, A3 and h3 links.wrist.inertia and .com",
    "drives.*.motor.rotor_inertia, payload, link lengths": "kept (the inertias of rotor and link add up in A_i)",
    "drives.z.motor.rotor_inertia (forcer mass)": "kept: m_z sets z_axis.moving_mass",
    "gravity": "kept: F_z is reported beside m_z·g; the robot's weight stays m_z·g",
    "drives.*.friction.stribeck": "set to 0: the identified Coulomb level stands for Coulomb and Stribeck together",
}


@dataclass(frozen=True)
class Validation:
    """The identified model's torques on a log: RMS error per axis [N·m, N], and as % of the log's RMS torque."""

    rms_error: np.ndarray
    rms_torque: np.ndarray
    measured: np.ndarray = field(repr=False)
    predicted: np.ndarray = field(repr=False)

    @property
    def percent(self) -> np.ndarray:
        return 100.0 * self.rms_error / np.where(self.rms_torque > 0, self.rms_torque, np.nan)


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`: β̂ with its standard deviations, the nominal β, the fit, the robot."""

    beta: np.ndarray
    std: np.ndarray
    nominal_beta: np.ndarray
    covariance: np.ndarray = field(repr=False)
    robot: Robot = field(repr=False)
    nominal: Robot = field(repr=False)
    fit: Validation = field(repr=False)
    processed: Processed = field(repr=False)
    least_squares: np.ndarray = field(repr=False)
    active_constraints: tuple[str, ...] = ()
    samples: int = 0
    log_name: str = "log"
    scale: np.ndarray | None = field(default=None, repr=False)
    warnings: tuple[str, ...] = ()
    condition: float = math.nan

    @property
    def relative_std(self) -> np.ndarray:
        """Each parameter's standard deviation over max(|value|, the value whose term is a negligible share of
        its axis's torque, :data:`NEGLIGIBLE_EFFECT`), the value the physically consistent one: what
        :data:`POORLY_EXCITED` is compared with."""
        scale = np.abs(self.beta) if self.scale is None else self.scale
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(scale > 0, self.std / scale, np.inf)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in BASE_PARAMETERS)

    def table(self) -> list[dict]:
        """One row per base parameter: name, unit, meaning, nominal, identified, std, relative std."""
        rows = []
        for p, nom, est, sd, rel in zip(BASE_PARAMETERS, self.nominal_beta, self.beta, self.std, self.relative_std):
            row = {"name": p.name, "unit": p.unit, "meaning": p.meaning, "nominal": float(nom)}
            rows.append({**row, "identified": float(est), "std": float(sd), "relative_std": float(rel)})
        return rows


class _Realisation:
    """The robots that realise a β: the unseparable parameters u = (ln m1, ln m2, ln m_w, L1) free, the rest of the
    nominal robot (lengths, payload, rotor inertias) fixed; the links' centroids and inertias follow from β and u.
    ``constraints(beta, u)`` ≥ 0 (elementwise) holds exactly when that robot is physical."""

    NAMES = (
        "links.shoulder.com >= 0", "links.shoulder.com <= links.shoulder.length", "links.shoulder.inertia >= 0",
        "links.elbow.com >= 0", "links.elbow.com <= links.elbow.length", "links.elbow.inertia >= 0",
        "links.wrist.com >= 0", "links.wrist.com <= links.wrist.length", "links.wrist.inertia >= 0",
        "z_axis.moving_mass >= the arm's mass",
        *(f"{p.name} >= 0" for p in BASE_PARAMETERS[7:]),
    )  # fmt: skip

    def __init__(self, nominal: Robot):
        s, e, w = nominal.links.as_tuple()
        self.r = (s.length, e.length, w.length)
        self.j = nominal.rotor_inertias()
        p = nominal.payload
        self.mp, self.po, self.ip = p.mass, p.offset, p.inertia
        self.u0 = np.array([np.log(s.mass), np.log(e.mass), np.log(w.mass), s.com])
        nom = base_parameters(nominal)
        self.scale = np.array([nom[0], nom[1], nom[2], nom[5]])  # > 0: inertias and mass scales of the constraints

    def links(self, beta, u):
        """(m, L, I) of the three links."""
        r1, r2, _ = self.r
        j1, j2, j3, _ = self.j
        m1, m2, mw = np.exp(u[:3])
        l1 = u[3]
        m3 = mw + self.mp
        lw = (beta[4] - self.mp * self.po) / mw
        iw = beta[2] - j3 - self.ip - self.mp * self.po**2 - mw * lw**2
        l2 = (beta[3] - m3 * r2) / m2
        i2 = beta[1] - j2 - m2 * l2**2 - m3 * r2**2
        i1 = beta[0] - j1 - m1 * l1**2 - (m2 + m3) * r1**2
        return (m1, l1, i1), (m2, l2, i2), (mw, lw, iw)

    def constraints(self, beta, u):
        (m1, l1, i1), (m2, l2, i2), (mw, lw, iw) = self.links(beta, u)
        r1, r2, r3 = self.r
        arm = m1 + m2 + mw + self.mp + self.j[3]
        # lengths as fractions of the link, inertias as fractions of the A they come from, masses of m_z
        a1, a2, a3, mz = self.scale
        g = [l1 / r1, 1 - l1 / r1, i1 / a1, l2 / r2, 1 - l2 / r2, i2 / a2, lw / r3, 1 - lw / r3, iw / a3,
             (beta[5] - arm) / mz]  # fmt: skip
        return np.array(g + list(beta[7:]))

    def deviation(self, u):
        return float(np.sum((u[:3] - self.u0[:3]) ** 2) + ((u[3] - self.u0[3]) / self.r[0]) ** 2)


def _check_rank(y: np.ndarray, name: str = "log") -> None:
    norms = np.linalg.norm(y, axis=0)
    # a column at rounding level (an axis at rest: its velocity and acceleration are zero but for the 1e-17 of the
    # differentiation) is no excitation, however it would look after scaling to unit norm
    dead = [BASE_PARAMETERS[k].name for k in np.flatnonzero(norms <= 1e-9 * norms.max())]
    if dead:
        why = "their regressor columns are zero (an axis that never moves, or never accelerates)"
        raise ParameterError([(name, f"does not excite {', '.join(dead)}: {why}; log a motion of every axis")])
    _, r, piv = linalg.qr(y / norms, mode="economic", pivoting=True)
    d = np.abs(np.diag(r))
    weak = [BASE_PARAMETERS[piv[k]].name for k in range(len(d)) if d[k] < 1e-8 * d[0]]
    if weak:
        why = "the regressor is rank-deficient: the motion excites too few of the dynamics"
        raise ParameterError(
            [
                (
                    name,
                    f"does not separate {', '.join(weak)} from the other parameters ({why}); use an excitation "
                    "trajectory (scaralab excite)",
                )
            ]  # fmt: skip
        )


def _stack(nominal: Robot, proc: Processed):
    """Y and τ filtered and decimated alike, stacked axis by axis: (4·S, P), (4·S,), and S."""
    y = proc.reduce(base_regressor(nominal, proc.q, proc.qd, proc.qdd))  # (S, 4, P)
    tau = proc.reduce(proc.tau)  # (S, 4)
    return y.transpose(1, 0, 2).reshape(-1, N_BASE), tau.T.reshape(-1), tau.shape[0]


def identify(
    log: DriveLog,
    nominal: Robot,
    *,
    period: float | None = None,
    skip: float = 0.0,
    cutoff_hz: float | None = None,
    allow_poorly_excited: bool = False,
) -> Identification:
    """Identify the base parameters of the robot that made ``log``, starting from ``nominal`` (see the module).

    ``period`` [s]: the excitation's period, when the log repeats it (periods are averaged; see
    :func:`~scaralab.identification.processing.process_log`); ``skip`` [s]: drop the log's start (a transient);
    ``cutoff_hz``: the low-pass cut-off (default: 10 × the motion's band).

    A log whose positions leave the nominal robot's joint limits, whose speeds exceed its speed limits or whose
    torques its effort limits (:func:`~scaralab.identification.log.check_positions`, ``check_speeds``,
    ``check_efforts``: a log in degrees, or of milliamps, say) is refused. An estimate with a parameter's
    relative standard deviation above :data:`POORLY_EXCITED` raises :class:`~scaralab.errors.PoorlyExcitedError`
    naming them, unless ``allow_poorly_excited``: then it is returned with the same text in ``warnings``.
    """
    if not isinstance(log, DriveLog):
        raise TypeError(f"log must be a DriveLog (scaralab.io.load_drive_log reads files), not {type(log).__name__}")
    if not isinstance(nominal, Robot):
        raise TypeError(f"nominal must be a Robot record, not {type(nominal).__name__}")
    check_positions(log, nominal)
    check_efforts(log, nominal)
    proc = process_log(log, period=period, skip=skip, cutoff_hz=cutoff_hz)
    _check_speeds(log, nominal, proc, skip)
    y, tau, s = _stack(nominal, proc)
    _check_rank(y, log.name)
    ols, *_ = np.linalg.lstsq(y, tau, rcond=None)
    res = (tau - y @ ols).reshape(4, s)
    sigma = np.sqrt(np.sum(res**2, axis=1) / max(s - N_BASE / 4, 1.0))
    sigma = np.maximum(sigma, 1e-12 * np.maximum(np.sqrt(np.mean(proc.tau**2, axis=0)), 1e-300))
    wrow = np.repeat(1.0 / sigma, s)
    a, b = y * wrow[:, None], tau * wrow
    beta_ls, *_ = np.linalg.lstsq(a, b, rcond=None)
    dof = max(a.shape[0] - N_BASE, 1)
    s2 = float(np.sum((b - a @ beta_ls) ** 2) / dof)
    cov = s2 * np.linalg.inv(a.T @ a)
    real = _Realisation(nominal)
    beta, u, active = _physical(a, b, beta_ls, real)
    # measured against the physical estimate: a least-squares friction of −3 ± 0.2 that the bound sets to 0 is
    # not known to 7 %, it is not known at all
    std = np.sqrt(np.diag(cov))
    scale = np.maximum(np.abs(beta), _negligible(y, tau, s))
    condition, collinear = _conditioning(y)
    warnings = _excitation_warnings(log.name, std / scale, allow_poorly_excited, condition, collinear)
    robot = identified_robot(nominal, beta, unseparable=u)
    pred = (y @ beta).reshape(4, s).T
    measured = tau.reshape(4, s).T
    fit = Validation(_rms(measured - pred), _rms(measured), measured, pred)
    return Identification(
        beta=beta,
        std=std,
        nominal_beta=base_parameters(nominal),
        covariance=cov,
        robot=robot,
        nominal=nominal,
        fit=fit,
        processed=proc,
        least_squares=beta_ls,
        active_constraints=active,
        samples=s,
        log_name=log.name,
        scale=scale,
        condition=condition,
        warnings=warnings,
    )


def _check_speeds(log: DriveLog, nominal: Robot, proc: Processed, skip: float) -> None:
    """The processed (filtered) speeds against the limits; times those of the log (the first averaged period)."""
    start = int(round(skip / log.dt))
    n = proc.qd.shape[0]
    keep = slice(proc.edge, n - proc.edge)
    t = log.t[start : start + n]
    raw = np.max(np.abs(np.gradient(log.q[start:], log.dt, axis=0)), axis=0)  # the log's own finite differences
    check_speeds(log, nominal, proc.qd[keep], t[keep], raw=raw)


def _negligible(y: np.ndarray, tau: np.ndarray, s: int) -> np.ndarray:
    """Per parameter, the value at which its term reaches :data:`NEGLIGIBLE_EFFECT` of its axis's peak torque on
    the first axis where it does (the smallest such value over the axes)."""
    peak_y = np.max(np.abs(y.reshape(4, s, N_BASE)), axis=1)  # (4, P)
    peak_tau = np.max(np.abs(tau.reshape(4, s)), axis=1)  # (4,)
    with np.errstate(divide="ignore"):
        value = np.where(peak_y > 0, NEGLIGIBLE_EFFECT * peak_tau[:, None] / peak_y, np.inf)
    out = np.min(value, axis=0)
    return np.where(np.isfinite(out), out, 0.0)


def _conditioning(y: np.ndarray) -> tuple[float, tuple[int, ...]]:
    """The condition number of ``y`` with its columns at unit norm, and the parameters of its weakest direction
    (the right singular vector of the smallest singular value: each with a weight of at least 0.3, largest first)."""
    yn = y / np.linalg.norm(y, axis=0)
    _, sv, vt = np.linalg.svd(yn, full_matrices=False)
    weak = np.abs(vt[-1])
    order = [int(k) for k in np.argsort(-weak) if weak[k] >= 0.3]
    return float(sv[0] / sv[-1]), tuple(order)


def _excitation_warnings(
    name: str, rel: np.ndarray, allow: bool, condition: float = 1.0, collinear: tuple[int, ...] = ()
) -> tuple[str, ...]:
    poor = [k for k in range(N_BASE) if not rel[k] <= POORLY_EXCITED]
    conditioned = not condition <= POORLY_CONDITIONED
    if not poor and not conditioned:
        return ()
    causes = []
    if poor:
        listing = ", ".join(f"{BASE_PARAMETERS[k].name} {num(rel[k])}" for k in poor)
        causes.append(f"determines {listing} poorly (relative standard deviation above {num(POORLY_EXCITED)})")
    if conditioned:
        together = ", ".join(BASE_PARAMETERS[k].name for k in collinear)
        causes.append(
            f"its regressor's condition number {num(condition)} (columns at unit norm) exceeds "
            f"{num(POORLY_CONDITIONED)}: {together} move nearly together in this log, and errors its standard "
            "deviations do not hold (noise in the differentiated positions) grow with it"
        )
    text = (
        f"{'; '.join(causes)}: a log too short for its excitation, or a periodic excitation identified without its "
        "period (or with another); log whole periods of an excitation (scaralab excite) and give the period"
    )
    if not allow:
        named = poor or list(collinear)  # the poorly determined parameters; else those that move together
        relative = {BASE_PARAMETERS[k].name: float(rel[k]) for k in named}
        refusal = (
            f"{text}; allow_poorly_excited=True (scaralab identify --allow-poorly-excited) writes the robot anyway"
        )
        raise PoorlyExcitedError([(name, refusal)], relative, POORLY_EXCITED)
    return (f"{name}: {text}",)


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def _physical(a, b, beta_ls, real: _Realisation):
    """(β, u, active constraints): β̂ of least squares when some physical robot realises it — u the unseparable
    parameters closest to the nominal ones that do (unchanged when the nominal ones do) — else the weighted
    least-squares β nearest to β̂ that some physical robot realises, with that robot's u."""
    feasible = lambda g: bool(np.all(g >= -BOUND_TOLERANCE))  # noqa: E731
    if feasible(real.constraints(beta_ls, real.u0)):
        return beta_ls, real.u0.copy(), ()
    cons = [{"type": "ineq", "fun": lambda u: real.constraints(beta_ls, u)}]
    opts = {"maxiter": 1000, "ftol": 1e-14}
    sol = optimize.minimize(real.deviation, real.u0, constraints=cons, method="SLSQP", options=opts)
    if feasible(real.constraints(beta_ls, sol.x)):
        return beta_ls, sol.x, ()
    # no physical robot realises β̂: the nearest β (weighted least squares) that one does, jointly with its u
    scale = np.maximum(np.abs(beta_ls), 1e-6 * np.max(np.abs(beta_ls)))
    an = a * scale
    h, g0, c0 = an.T @ an, an.T @ b, float(b @ b)
    n = len(beta_ls)

    def fun(x):
        beta = x[:n]
        return (0.5 * beta @ h @ beta - g0 @ beta + 0.5 * c0) / c0 + 1e-9 * real.deviation(x[n:])

    cons = [{"type": "ineq", "fun": lambda x: real.constraints(x[:n] * scale, x[n:])}]
    x0 = np.concatenate([beta_ls / scale, sol.x])
    sol = optimize.minimize(fun, x0, constraints=cons, method="SLSQP", options=opts)
    beta, u = sol.x[:n] * scale, sol.x[n:]
    beta[7:] = np.where((beta[7:] < 0) & (beta[7:] > -1e-9), 0.0, beta[7:])  # a friction on its bound, rounded
    g = real.constraints(beta, u)
    if not feasible(g):
        names = [real.NAMES[k] for k in np.flatnonzero(g < -BOUND_TOLERANCE)]
        raise ParameterError(
            [
                (
                    "identification",
                    f"found no physical robot near the estimate ({', '.join(names)} broken): check the "
                    "log (units, signs, torque constants) and the nominal robot's lengths",
                )
            ]  # fmt: skip
        )
    active = tuple(real.NAMES[k] for k in np.flatnonzero(np.abs(g) < 1e-7))
    return beta, u, active


def identified_robot(nominal: Robot, beta, *, unseparable=None) -> Robot:
    """``nominal`` with every parameter that the base parameters ``beta`` determine set from them: the links'
    inertias and the elbow's and wrist's centroids, the Z axis's moving mass, friction (:data:`KEPT_NOMINAL`).
    The parameters β cannot separate — the link masses and the shoulder's centroid — are ``unseparable`` =
    (ln m1, ln m2, ln m_wrist, L1) (default: the nominal ones). Raises :class:`ParameterError` if the result is not
    a physical robot."""
    beta = np.asarray(beta, float)
    if beta.shape != (N_BASE,) or not np.all(np.isfinite(beta)):
        raise ParameterError([("beta", f"must be {N_BASE} finite base parameters, got shape {beta.shape}")])
    real = _Realisation(nominal)
    u = real.u0 if unseparable is None else np.asarray(unseparable, float)
    (m1, l1, i1), (m2, l2, i2), (mw, lw, iw) = real.links(beta, u)
    s, e, w = nominal.links.as_tuple()
    # rounding of an estimate on a constraint's boundary (an inertia of −1.9e-11 kg·m²) is not a physical
    # violation: within BOUND_TOLERANCE of the scale the physical-consistency step measures the constraint in (the
    # nominal A the inertia comes from, the link's length, the nominal m_z), the value is snapped onto its bound
    i1, i2, iw = (_snap(v, 0.0, np.inf, BOUND_TOLERANCE * a) for v, a in zip((i1, i2, iw), real.scale[:3]))
    l1, l2, lw = (_snap(v, 0.0, r, BOUND_TOLERANCE * r) for v, r in ((l1, s.length), (l2, e.length), (lw, w.length)))
    moving = _snap(
        float(beta[5] - nominal.payload.mass - real.j[3]), m1 + m2 + mw, np.inf, BOUND_TOLERANCE * real.scale[3]
    )
    problems = []
    for name, com, inertia, r in zip(("shoulder", "elbow", "wrist"), (l1, l2, lw), (i1, i2, iw), real.r):
        if not inertia >= 0:
            problems.append((f"identified links.{name}.inertia", f"= {num(inertia)} kg·m²: must be >= 0"))
        if not 0 <= com <= r:
            problems.append(
                (f"identified links.{name}.com", f"= {num(com)} m: must lie on the link, in [0, {num(r)}] m")
            )
    if not moving >= m1 + m2 + mw:
        why = f"must be at least the arm's mass {num(m1 + m2 + mw)} kg"
        problems.append(("identified z_axis.moving_mass", f"= {num(moving)} kg: {why}"))
    if problems:
        raise ParameterError(problems)
    links = {
        "shoulder": {**s.to_dict(), "mass": float(m1), "com": float(l1), "inertia": float(i1)},
        "elbow": {**e.to_dict(), "mass": float(m2), "com": float(l2), "inertia": float(i2)},
        "wrist": {**w.to_dict(), "mass": float(mw), "com": float(lw), "inertia": float(iw)},
    }
    changes = {"links": links, "z_axis": {**nominal.z_axis.to_dict(), "moving_mass": float(moving)}}
    if nominal.drives is not None:
        drives = nominal.drives.to_dict()
        for j, name in enumerate(JOINT_NAMES):
            fr = drives[name].setdefault("friction", {})
            fv, fc = (_snap(float(v), 0.0, np.inf, 1e-9) for v in (beta[7 + j], beta[11 + j]))
            fr.update(viscous=fv, coulomb=fc, stribeck=0.0)
            if fr.get("model") == "lugre":  # the bristles are not identified: the nominal's rule kept
                fr.update(rescaled_bristles(nominal.drives.as_tuple()[j].friction, fc))
                if fr.get("bristle_damping") is not None:  # a Coulomb level far below the nominal's: σ1 ∝ √fc
                    # shrinks slower than the passivity bound ∝ fc, so it is capped at that bound
                    bound = 4.0 * fc * math.sqrt(2.0 * math.e) / fr["stribeck_velocity"]
                    fr["bristle_damping"] = min(fr["bristle_damping"], bound)
        changes["drives"] = drives
    name = nominal.name if nominal.name.endswith("-identified") else f"{nominal.name}-identified"
    try:
        return replace(nominal, name=name, **changes)
    except ParameterError as exc:
        raise ParameterError(
            [(f"identified {path}" if path else "identified robot", msg) for path, msg in exc.problems]
        ) from None


def _snap(v: float, lo: float, hi: float, tol: float) -> float:
    """``v`` moved onto [lo, hi] when it lies outside by no more than ``tol`` (rounding), else unchanged."""
    if lo - tol <= v < lo:
        return lo
    if hi < v <= hi + tol:
        return hi
    return v


def validate(identification: Identification, log: DriveLog, **processing) -> Validation:
    """The identified model's torques against a second log (a different trajectory): RMS error per axis. The log
    is processed like the identification's (``processing``: ``period``, ``skip``, ``cutoff_hz``; the cut-off
    defaults to the identification's)."""
    processing.setdefault("cutoff_hz", identification.processed.cutoff_hz)
    check_positions(log, identification.nominal)
    check_efforts(log, identification.nominal)
    proc = process_log(log, **processing)
    _check_speeds(log, identification.nominal, proc, processing.get("skip", 0.0))
    y, tau, s = _stack(identification.nominal, proc)
    pred = (y @ identification.beta).reshape(4, s).T
    measured = tau.reshape(4, s).T
    return Validation(_rms(measured - pred), _rms(measured), measured, pred)
