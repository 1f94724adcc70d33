"""What the studio computes for a tuning: the loops at the pose, and the simulated move.

The loops (:meth:`Workbench.loops`) are those of :func:`scaralab.analysis.loop_analysis` on the tuning's scenario
at its pose — the same plant, the same law model, the same margins — computed faster for a page that redraws on
every keystroke: the part of the loop that the law's gains do not change (the true plant at the pose lifted to the
servo rate with its current loop, the computation delay and the velocity sensing) is the tuner's
:class:`~scaralab.tuning.plants.LoopSet`, built once per pose, payload and current loop and kept; a gain change then
costs only the law's own linear model and matrix algebra on the frequency grid. The margins are read by the loop
analysis' own refinement, the four axes together (:func:`~scaralab.analysis.loops.stability_margins_many`:
crossings refined on the model, not the grid; the peak sensitivity by ``_peaks``), so they equal
``loop_analysis(...)``'s to the root finder's tolerance
(``tests/test_studio.py`` compares them on four laws, stable and unstable). Left out, as ``friction_check=False``
leaves it out: the second evaluation with the friction's linearisation at rest (``friction_held``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping

import numpy as np

from ..model.records import JOINT_NAMES
from ..tuning.spec import TuningSpec
from .model import Session, Tuning, scenario_data, scenario_of

__all__ = [
    "AxisView",
    "LoopView",
    "MoveView",
    "WorkspaceView",
    "EnvelopeView",
    "DisturbanceView",
    "Workbench",
    "PLANT_CACHE_SIZE",
    "SCOPE_SIGNALS",
    "ENVELOPE_DRAWS",
    "ENVELOPE_SPREAD",
    "DISTURBANCE_FRACTION",
    "DISTURBANCE_DURATION_S",
]

#: The scope's signals of a run: name → (SimulationResult attribute, None: the error q_ref − q; the rotary axes'
#: display unit; its factor from SI; the chart's short title).
SCOPE_SIGNALS: Mapping[str, tuple[str | None, str, float, str]] = {
    "following error q_ref − q": (None, "µrad", 1e6, "q_ref − q"),
    "measured error q_ref − q_meas": ("measured_error", "µrad", 1e6, "q_ref − q_meas"),
    "velocity estimate": ("qd_est", "rad/s", 1.0, "q̂̇"),
    "current command": ("current_cmd", "A", 1.0, "i_cmd"),
    "torque command": ("torque_cmd", "N·m", 1.0, "τ_cmd"),
    "winding voltage": ("voltage", "V", 1.0, "v"),
}

#: The Monte-Carlo envelope's draws (runs, seeds 1…N) and the spread of its model error: every link mass, inertia
#: and centroid of the controller's model scaled by U(1 ± spread) (``Mismatch.random_spread``), and the true payload
#: mass drawn U(0, the spec's largest payload): the recipe of :func:`scaralab.tuning.montecarlo.monte_carlo_check`.
ENVELOPE_DRAWS = 8
ENVELOPE_SPREAD = 0.1

#: The disturbance step on each rotary axis: this fraction of the axis' peak torque (K_t × peak current), above the
#: Coulomb friction's level on every axis of the paper's robot; the run's length after the step.
DISTURBANCE_FRACTION = 0.1
DISTURBANCE_DURATION_S = 0.3
DISTURBANCE_STEP_TIME_S = 0.01

#: Plant sides kept (one per pose × payload × current loop): a return to a recent pose costs no rebuild.
PLANT_CACHE_SIZE = 32


@dataclasses.dataclass(frozen=True)
class AxisView:
    """One axis' loop broken at its command, the other axes closed: margins and responses on the grid ``w``."""

    name: str
    gain_margin_db: float
    phase_margin_deg: float
    delay_margin_s: float
    peak_sensitivity: float
    crossover_hz: float
    open_loop: np.ndarray
    sensitivity: np.ndarray
    complementary: np.ndarray
    passes: Mapping[str, bool]


@dataclasses.dataclass(frozen=True)
class LoopView:
    """The loops of a tuning at its pose: ``stable`` (every closed-loop pole inside the unit circle, without the
    Coulomb/Stribeck friction, as ``loop_analysis`` says it), its spectral radius, per axis an :class:`AxisView`,
    and the frequencies ``w`` [rad/s]."""

    q: np.ndarray
    w: np.ndarray
    stable: bool
    spectral_radius: float
    axes: tuple[AxisView, ...]
    seconds: float


@dataclasses.dataclass(frozen=True)
class MoveView:
    """The scenario's move simulated by the compiled loop: time [s], the tracking error q_ref − q (T, 4) [rad, m],
    the scope's signals by name (:data:`SCOPE_SIGNALS`, each (T, 4) in SI units), the wafer centre's reference path
    (x, y) (T, 2) [m] and its error there, reference − actual (T, 2) [m] (the tool point: forward kinematics of
    q_ref and of q),
    the figures ``scaralab simulate`` prints (``tracking_metrics``), the loop's wall time, and what stopped it
    (None: it ran to the end)."""

    t: np.ndarray
    error: np.ndarray
    signals: Mapping[str, np.ndarray]
    wafer_path: np.ndarray
    wafer_error: np.ndarray
    max_error: tuple[float, ...]
    rms_error: tuple[float, ...]
    final_error: tuple[float, ...]
    diverged: str | None
    seconds: float
    events: tuple[Mapping[str, object], ...] = ()


@dataclasses.dataclass(frozen=True)
class EnvelopeView:
    """The move under model error (:data:`ENVELOPE_DRAWS` draws): time [s] and per scope signal the quantiles
    p5, p50, p95 over the finished runs (3, T, 4) in SI units; the payload mass of each draw [kg], the draws that
    diverged (left out of the quantiles) and the wall time."""

    t: np.ndarray
    quantiles: Mapping[str, np.ndarray]
    payloads_kg: tuple[float, ...]
    spread: float
    diverged: int
    seconds: float


@dataclasses.dataclass(frozen=True)
class DisturbanceView:
    """Per rotary axis j a run of the compiled simulator holding the analysis pose with a torque step of
    ``step[j]`` [N·m] on axis j at ``step_time`` [s]: ``response[j]`` (T, 4) the deviation of every axis from the
    pose [rad, m] (its own axis: the disturbance rejection; the others: the coupling in time). And the frequency
    coupling of the closed loop from ``loop_analysis``: ``coupling`` (n, 4, 4), [k, i, j] = |q_j / q_ref,i| on the
    frequencies ``w`` [rad/s]; ``diverged[j]``: axis j's run stopped as diverged (its response up to then, the
    others cut to its length)."""

    t: np.ndarray
    step: tuple[float, ...]
    step_time: float
    response: np.ndarray
    w: np.ndarray
    coupling: np.ndarray
    seconds: float
    diverged: tuple[bool, ...] = (False, False, False)


@dataclasses.dataclass(frozen=True)
class WorkspaceView:
    """The worst margins of the three rotary axes over the tuner's plant set (``TuningSpec.plants``), arrays
    (n_payloads, n_elbow, n_wrist): ``gm_db``, ``pm_deg``, ``ms`` and ``stable``; the margins are read off the
    frequency grid (the tuner's fast measure, :func:`scaralab.tuning.plants.grid_margins`)."""

    elbow_deg: tuple[float, ...]
    wrist_deg: tuple[float, ...]
    payloads_kg: tuple[float, ...]
    gm_db: np.ndarray
    pm_deg: np.ndarray
    ms: np.ndarray
    stable: np.ndarray
    seconds: float


def _plant_key(tuning: Tuning, conditions, q: np.ndarray) -> str:
    """What the gain-independent part of the loop depends on: everything of the servo but the law's own gains (the
    current-loop gains kept), the payload, the conditions and the pose."""
    servo = tuning.servo.to_dict()
    for key in ("law", "computed_torque", "outer", "params"):
        servo.pop(key, None)
    servo["cascade"] = {a: {k: v for k, v in t.items() if k in ("current_p", "current_i")}
                        for a, t in servo.get("cascade", {}).items()}  # fmt: skip
    parts = {"servo": servo, "payload": dataclasses.astuple(tuning)[3:], "conditions": conditions.to_dict(),
             "q": [round(float(x), 12) for x in q]}  # fmt: skip
    return json.dumps(parts, sort_keys=True, default=str)


class Workbench:
    """The studio's computations on one session, with the plant sides it has built (a bounded cache, guarded by a
    lock: the server answers requests on several threads). ``spec``: the margins' pass/fail (default
    :class:`~scaralab.tuning.spec.TuningSpec`'s: GM ≥ 8 dB, PM ≥ 45°, M_s ≤ 1.6)."""

    def __init__(self, session: Session, spec: TuningSpec | None = None):
        self.session = session
        self.spec = spec if spec is not None else TuningSpec()
        self._plants: OrderedDict[str, object] = OrderedDict()
        self._robots: OrderedDict[tuple, object] = OrderedDict()
        self._lock = threading.Lock()

    def _loopset(self, tuning: Tuning, scenario, q: np.ndarray):
        from ..analysis.loops import default_frequencies
        from ..tuning.plants import LoopSet, Plant, scenario_parts

        key = _plant_key(tuning, scenario.conditions, q)
        with self._lock:
            hit = self._plants.get(key)
            if hit is not None:
                self._plants.move_to_end(key)
                return hit
        servo, robot, nominal, cond = scenario_parts(scenario)
        plant = Plant(q=q, robot=robot, elbow_deg=tuning.elbow_deg, wrist_deg=tuning.wrist_deg,
                      payload_kg=tuning.payload_mass, inertia_error=0.0)  # fmt: skip
        ls = LoopSet(servo, nominal, [plant], cond, cond.delay_samples, frequencies=default_frequencies(servo))
        with self._lock:
            self._plants[key] = ls
            while len(self._plants) > PLANT_CACHE_SIZE:
                self._plants.popitem(last=False)
        return ls

    def scenario(self, tuning: Tuning):
        """:func:`~scaralab.studio.model.scenario_of` ``tuning``, with the robot of its payload built once and
        kept (a gain change builds the servo, not the robot again: a tenth of the loops' time)."""
        key = (tuning.payload_mass, tuning.payload_offset, tuning.payload_inertia)
        with self._lock:
            robot = self._robots.get(key)
        scenario = scenario_of(self.session, tuning, robot=robot)
        if robot is None:
            with self._lock:
                self._robots[key] = scenario.robot
                while len(self._robots) > PLANT_CACHE_SIZE:
                    self._robots.popitem(last=False)
        return scenario

    def pose(self, tuning: Tuning, scenario=None) -> np.ndarray:
        """The analysis pose q (4): shoulder and z of the move's start, elbow and wrist of the tuning."""
        sc = self.scenario(tuning) if scenario is None else scenario
        q0 = np.asarray(sc.trajectory.sample(np.array([0.0])).q[0], float)
        return np.array([q0[0], math.radians(tuning.elbow_deg), math.radians(tuning.wrist_deg), q0[3]])

    def loops(self, tuning: Tuning) -> LoopView:
        """The loops of ``tuning`` at its pose (module docstring)."""
        from ..analysis.loops import _freq, _peaks, stability_margins_many

        start = time.perf_counter()
        scenario = self.scenario(tuning)
        q = self.pose(tuning, scenario)
        ls = self._loopset(tuning, scenario, q)
        servo = scenario.servo
        ts = servo.servo_period
        w = ls.w
        ag, bg, cg = ls._ss[0]
        ak, bk, ck, dk, kf, n, _ = ls._controllers(servo)[0]
        sgn = np.r_[-np.ones(4), np.ones(4)]  # [e; w] from [q; w]: e = −q in the broken loop
        dg = np.zeros((cg.shape[0], bg.shape[1]))
        sc = sgn[:, None] * cg

        def lmat(x):
            """L (len(x), 4, 4) broken at every command: c = N u → (q, w) → (e, w) → u; L = −K S G N."""
            g = _freq((ag, bg, sc, dg), x, ts)
            k = _freq((ak, bk, ck, dk), x, ts)
            return -(k @ g @ n)

        # on the grid from the responses the LoopSet keeps (the plant side's, the law model's): no new solve
        lm_grid = -(kf @ (sgn[:, None] * ls._g[0]) @ n)
        ainv_grid = np.linalg.inv(np.eye(4) + lm_grid)
        on_grid = 1.0 / np.einsum("wjj->jw", ainv_grid) - 1.0  # (4, n_w): L_j with the other axes closed

        def loops_at(x, i):
            """L of axis i[k] at x[k] with the other axes closed: [(I + L)⁻¹]_jj = 1/(1 + L_j). The refinements
            of all four axes ask together; a frequency asked for several axes is evaluated once."""
            ux, inv = np.unique(np.asarray(x, float), return_inverse=True)
            ainv = np.linalg.inv(np.eye(4) + lmat(ux))
            return 1.0 / ainv[inv, i, i] - 1.0

        # the closed loop's poles, as LoopSet.evaluate forms them (plant side, law model, command matrix)
        top = np.hstack([ag + bg @ n @ dk @ sc, bg @ n @ ck])
        acl = np.vstack([top, np.hstack([bk @ sc, ak])]) if ak.size else top[:, : ag.shape[0]]
        ev = np.linalg.eigvals(acl)
        rho = float(np.max(np.abs(ev))) if ev.size else 0.0
        axes = []
        sens = 1.0 / (1.0 + on_grid)
        margins = stability_margins_many(loops_at, w, on_grid)
        peaks = _peaks(lambda x, i: 1.0 / (1.0 + loops_at(x, i)), w, np.abs(sens))
        for j, name in enumerate(JOINT_NAMES):
            lj, sj, mar, ms = on_grid[j], sens[j], margins[j], peaks[j]
            spec = self.spec.axis(j)
            gm, pm, dm = mar.gain_margin_db, mar.phase_margin_deg, mar.delay_margin_s
            passes = {
                "gain_margin_db": bool(gm >= spec.min_gain_margin_db),
                "phase_margin_deg": bool(pm >= spec.min_phase_margin_deg),
                "delay_margin_ms": bool(dm >= spec.min_delay_margin_s),
                "peak_sensitivity": bool(ms <= spec.max_peak_sensitivity),
            }
            axes.append(AxisView(name=name, gain_margin_db=gm, phase_margin_deg=pm, delay_margin_s=dm,
                                 peak_sensitivity=ms, crossover_hz=mar.crossover_frequency / (2 * math.pi),
                                 open_loop=lj, sensitivity=sj, complementary=lj * sj, passes=passes))  # fmt: skip
        return LoopView(q=q, w=w, stable=rho < 1.0, spectral_radius=rho, axes=tuple(axes),
                        seconds=time.perf_counter() - start)  # fmt: skip

    def workspace(self, tuning: Tuning) -> WorkspaceView:
        """The worst rotary-axis margins of ``tuning``'s gains over the spec's plant set, as ``scaralab tune`` sees
        them: the session's robot carrying each payload of the set (the controller's model without it: the tuner's
        rule), every elbow × wrist of the set. The plant sides are built once per current loop and kept."""
        from ..tuning.plants import LoopSet, plant_set, scenario_parts

        start = time.perf_counter()
        bare = dataclasses.replace(tuning, payload_mass=0.0, payload_inertia=0.0)
        scenario = self.scenario(bare)
        servo, robot, nominal, cond = scenario_parts(scenario)
        ps = self.spec.plants.model_copy(update={"inertia_errors": (0.0,)})  # the map is over pose and payload
        key = "workspace:" + _plant_key(bare, cond, np.zeros(4))
        with self._lock:
            ls = self._plants.get(key)
        if ls is None:
            ls = LoopSet(servo, nominal, plant_set(robot, ps), cond, cond.delay_samples)
            with self._lock:
                self._plants[key] = ls
        with np.errstate(invalid="ignore", divide="ignore"):  # grid_margins' np.where evaluates both branches
            m = ls.evaluate(scenario.servo, axes=(0, 1, 2))
        shape = (len(ps.payloads_kg), len(ps.elbow_deg), len(ps.wrist_deg))

        def worst(a, fn):
            return fn(a[:, :3], axis=1).reshape(shape)

        return WorkspaceView(elbow_deg=tuple(ps.elbow_deg), wrist_deg=tuple(ps.wrist_deg),
                             payloads_kg=tuple(ps.payloads_kg), gm_db=worst(m.gm_db, np.min),
                             pm_deg=worst(m.pm_deg, np.min), ms=worst(m.ms, np.max),
                             stable=m.stable.reshape(shape), seconds=time.perf_counter() - start)  # fmt: skip

    def move(self, tuning: Tuning) -> MoveView:
        """The scenario's move with ``tuning``, run by the compiled simulator (as ``scaralab simulate`` runs it)."""
        from ..analysis import tracking_metrics
        from ..model.kinematics import forward_kinematics
        from ..sim import SimulationDiverged, simulate

        start = time.perf_counter()
        scenario = self.scenario(tuning)
        diverged = None
        try:
            res = simulate(scenario)
        except SimulationDiverged as exc:
            res, diverged = exc.result, str(exc)
        m = tracking_metrics(res)
        signals = {name: np.asarray(getattr(res, attr) if attr else res.error, float)
                   for name, (attr, _, _, _) in SCOPE_SIGNALS.items()}  # fmt: skip
        path = forward_kinematics(scenario.robot, res.q_ref[:, :3])[:, :2]
        actual = forward_kinematics(scenario.robot, res.q[:, :3])[:, :2]
        events = tuple({"kind": e.kind, "time": float(e.time), "axis": e.axis, "value": float(e.value),
                        "detail": e.detail} for e in res.events)  # fmt: skip
        return MoveView(t=res.t, error=res.error, signals=signals, wafer_path=path, wafer_error=path - actual,
                        max_error=m.max_error, rms_error=m.rms_error,
                        final_error=m.final_error, diverged=diverged,
                        seconds=time.perf_counter() - start, events=events)  # fmt: skip

    def envelope_scenarios(self, tuning: Tuning, draws: int = ENVELOPE_DRAWS, spread: float = ENVELOPE_SPREAD):
        """The scenarios of :meth:`envelope`: ``tuning``'s, draw k (seed k + 1) with the controller's model error of
        ``spread`` and a true payload mass drawn U(0, the spec's largest payload) from the same seed."""
        if not (isinstance(draws, int) and draws >= 2):
            raise ValueError(f"draws = {draws!r}: the envelope needs an integer number of runs >= 2")
        if not (math.isfinite(spread) and 0.0 <= spread < 1.0):
            raise ValueError(f"spread = {spread!r}: the model error's spread must be in [0, 1)")
        top = max(self.spec.plants.payloads_kg)
        out = []
        for k in range(draws):
            seed = k + 1
            mass = float(np.random.default_rng(seed).uniform(0.0, top))
            sc = self.scenario(dataclasses.replace(tuning, payload_mass=mass, payload_inertia=0.0))
            mis = sc.mismatch.model_copy(update={"random_spread": float(spread)})
            out.append((mass, dataclasses.replace(sc, mismatch=mis, seed=seed)))
        return out

    def envelope(self, tuning: Tuning, draws: int = ENVELOPE_DRAWS, spread: float = ENVELOPE_SPREAD) -> EnvelopeView:
        """The scenario's move under model error: :meth:`envelope_scenarios` run by the batch runner
        (:func:`scaralab.sim.simulate_many`, the same compiled loop as the move), p5/p50/p95 of every scope signal
        per sample over the runs that finished."""
        from ..sim import SimulationDiverged
        from ..sim.batch import simulate_many

        start = time.perf_counter()
        pairs = self.envelope_scenarios(tuning, draws, spread)
        runs = simulate_many([sc for _, sc in pairs])
        done = [r for r in runs if not isinstance(r, SimulationDiverged)]
        if not done:
            raise ValueError(f"every one of the {draws} model-error runs diverged: no envelope")
        t = done[0].t
        quantiles = {}
        for name, (attr, _, _, _) in SCOPE_SIGNALS.items():
            stack = np.stack([np.asarray(getattr(r, attr) if attr else r.error, float) for r in done])
            quantiles[name] = np.percentile(stack, [5.0, 50.0, 95.0], axis=0)
        return EnvelopeView(t=t, quantiles=quantiles, payloads_kg=tuple(m for m, _ in pairs), spread=float(spread),
                            diverged=len(runs) - len(done), seconds=time.perf_counter() - start)  # fmt: skip

    def disturbance_scenarios(self, tuning: Tuning, conditions=None):
        """The runs of :meth:`disturbance`: per rotary axis j, ``tuning``'s scenario holding the analysis pose for
        :data:`DISTURBANCE_DURATION_S` with a step of :data:`DISTURBANCE_FRACTION` of axis j's peak torque at
        :data:`DISTURBANCE_STEP_TIME_S` (``conditions``: instead of the scenario's, e.g. without friction)."""
        from ..sim.conditions import AxisDisturbance, Disturbances
        from ..trajectory.base import Hold

        sc = self.scenario(tuning)
        q = self.pose(tuning, sc)
        cond = sc.conditions if conditions is None else conditions
        duration = DISTURBANCE_STEP_TIME_S + DISTURBANCE_DURATION_S
        steps, out = [], []
        for j, drive in enumerate(sc.robot.drives.as_tuple()[:3]):
            step = DISTURBANCE_FRACTION * drive.motor.torque_constant * drive.motor.peak_current
            axes = [AxisDisturbance()] * 4
            axes[j] = AxisDisturbance(step=step, step_time=DISTURBANCE_STEP_TIME_S)
            c = cond.model_copy(update={"initial_offset": (0.0, 0.0, 0.0, 0.0), "settled_start": True,
                                        "disturbance": Disturbances(**dict(zip(JOINT_NAMES, axes)))})  # fmt: skip
            steps.append(step)
            out.append(dataclasses.replace(sc, trajectory=Hold(q, duration), duration=duration, conditions=c,
                                           safety=None))  # fmt: skip
        return tuple(steps), out

    def disturbance(self, tuning: Tuning) -> DisturbanceView:
        """The disturbance step per rotary axis (:meth:`disturbance_scenarios`, run by the batch runner) and the
        axis-to-axis coupling of ``loop_analysis`` at the pose (``friction_check=False``, as the margins)."""
        from ..analysis.loops import loop_analysis
        from ..sim import SimulationDiverged
        from ..sim.batch import simulate_many

        start = time.perf_counter()
        steps, scenarios = self.disturbance_scenarios(tuning)
        runs = simulate_many(scenarios)
        n = min(r.result.t.size if isinstance(r, SimulationDiverged) else r.t.size for r in runs)
        first = runs[0].result if isinstance(runs[0], SimulationDiverged) else runs[0]
        resp = np.full((3, n, 4), np.nan)
        for j, r in enumerate(runs):
            res = r.result if isinstance(r, SimulationDiverged) else r
            resp[j] = res.q[:n] - res.q_ref[:n]
        la = loop_analysis(self.scenario(tuning), pose=self.pose(tuning), friction_check=False)
        return DisturbanceView(t=first.t[:n], step=steps, step_time=DISTURBANCE_STEP_TIME_S, response=resp,
                               w=la.mimo.frequencies, coupling=la.mimo.coupling, seconds=time.perf_counter() - start,
                               diverged=tuple(isinstance(r, SimulationDiverged) for r in runs))  # fmt: skip

    def scenario_text(self, tuning: Tuning) -> str:
        """The scenario file's text for ``tuning`` with absolute paths (what the page offers to download)."""
        import tomli_w

        return tomli_w.dumps(scenario_data(self.session, tuning))
