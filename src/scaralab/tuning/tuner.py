"""The tuner: fixed-structure gains that meet a :class:`~scaralab.tuning.spec.TuningSpec` at every plant of its set.

Each law is tuned through a **family**: one speed parameter per axis (the scale) and a few discrete shapes, in the
order a drive is tuned.

* ``independent`` / ``decoupled_feedforward`` (the cascade): the current PI first, by pole–zero cancellation to the
  spec's current-loop bandwidth ω_i (K_p = L·ω_i, K_i = R·ω_i: the winding's pole cancelled, the closed current loop
  a first order at ω_i); then the speed PI and the position P together, from the speed-loop crossover ω_v at the
  *lightest* inertia of the set (the highest crossover, where the delay binds): K_vp = J_min ω_v / K_t; the speed
  PI's zero and the position loop are placed against the crossover at the *heaviest* inertia, ω_h = ω_v J_min /
  J_max (the lowest crossover, where their phase lag binds): K_vi = K_vp ω_h / r_i, K_pp = ω_h / r_p; the position
  loop's I and D zero (a P–PI cascade, as drives ship it; the speed integrator rejects a constant torque by
  itself). Shapes: (r_i, r_p). With ``tune(..., schedule=True)`` each axis may also take a gain schedule over the
  pose (its speed PI scaled by M̂_jj(q)/J_s every sample): the shapes come fixed and scheduled, the inertias of a
  scheduled one being those the scheduled loop sees (:func:`scheduled_inertias`: only the payload and the model
  error still spread them), and the objective chooses per axis.
* ``dob`` (the disturbance observer on the cascade): the cascade's family, each axis' Q-filter cut-off tied to its
  the Q-filter's cut-off f_Q a shape; shapes (r_i, r_p, f_Q).
* ``computed_torque`` with PID outer loops: the outer PD's natural frequency ω_n per axis (K_p = ω_n², K_d = 2ζω_n);
  shapes: the damping ζ.

The search: for each shape, every axis' scale is raised as far as all its constraints hold at every plant, with the
other axes at their current scales — all four axes at once, each with its own bracket, one evaluation of the whole
set per step (:class:`~scaralab.tuning.plants.LoopSet`): first a scan over a log grid of scales, then bisection
between the last feasible and the first infeasible grid point of the *lowest* feasible band (feasibility need not
be monotone in the scale; a band above an infeasible one is not used: a loop there turns infeasible when its gain
falls, as it does when the inertia grows). The joint point is checked again (the axes couple)
and an axis that fails is lowered until all pass. Among the shapes the objective chooses, per axis. The chosen
gains are then checked by the exact loop analysis at every plant (the certificate of :func:`tune`); the grid
margins it searched on agree with the exact ones within the grid's resolution (tests/test_tuning.py).

An infeasible spec (no scale in the range meets it at every plant) is refused with :class:`TuningInfeasible`, which
names the axis, the binding constraint and plant, and the best value reachable.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ..control.servo import AxisCascadeGains, AxisPD, ServoConfig
from ..errors import ScaralabError
from ..model.dynamics import mass_matrix
from ..model.records import JOINT_NAMES, Robot
from ..sim.conditions import Conditions
from .plants import LoopMetrics, LoopSet, Plant, reference_inertias
from .spec import AxisSpec, TuningSpec

__all__ = ["Family", "TuningInfeasible", "SearchResult", "cascade_family", "computed_torque_family", "dob_family",
           "search", "constraint_values", "current_pi"]  # fmt: skip


class TuningInfeasible(ScaralabError, ValueError):
    """No gains of the family meet the spec at every plant: names the axis, the binding constraint and the best
    value reachable."""

    def __init__(self, axis: str, constraint: str, best: float, limit: float, plant: str, detail: str = ""):
        self.axis, self.constraint, self.best, self.limit, self.plant = axis, constraint, best, limit, plant
        tail = f" ({detail})" if detail else ""
        super().__init__(
            f"tuning infeasible on the {axis}: {constraint} reaches at best {best:.4g} (spec {limit:.4g}) at "
            f"{plant}{tail}; relax the spec, shrink the plant set or change the structure"
        )


@dataclasses.dataclass(frozen=True)
class Family:
    """A law's tuning family: ``config(scales (4,), shape)`` → a ServoConfig; the scale's unit and range."""

    law: str
    scale_name: str
    scale_unit: str
    shapes: tuple
    lo: float
    hi: float
    config: Callable[[np.ndarray, object], ServoConfig]
    describe: Callable[[np.ndarray, object], list[dict]]


def current_pi(robot: Robot, bandwidth_hz: Sequence[float]) -> list[tuple[float, float]]:
    """(K_p [V/A], K_i [V/(A·s)]) per axis: the PI zero on the winding's pole R/L, the closed loop at ω_i."""
    out = []
    for d, f in zip(robot.drives.as_tuple(), bandwidth_hz):
        wi = 2.0 * math.pi * f
        out.append((d.motor.inductance * wi, d.motor.resistance * wi))
    return out


def _current_bandwidths(spec: TuningSpec, base: ServoConfig) -> list[float]:
    rate = base.servo_rate_hz * base.current_loop_ratio
    return [a.current_bandwidth_hz or rate / 10.0 for a in spec.as_tuple()]


def scheduled_inertias(plants: list[Plant], nominal: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J_s, J_eff,min, J_eff,max) per axis for the speed loop's gain schedule: J_s the smallest nominal diagonal
    inertia M̂_jj(q) over the set's poses, and the inertias the scheduled loop sees, J_eff = M_jj(q) J_s / M̂_jj(q)
    (the true one over the schedule's scale), at their lightest and heaviest over the set."""
    nom = np.array([np.diag(mass_matrix(nominal, p.q)) for p in plants])
    true = np.array([np.diag(mass_matrix(p.robot, p.q)) for p in plants])
    js = np.min(nom, axis=0)
    eff = true * js / nom
    return js, np.min(eff, axis=0), np.max(eff, axis=0)


def cascade_family(base: ServoConfig, robot: Robot, plants: list[Plant], spec: TuningSpec, *,
                   schedule_nominal: Robot | None = None,
                   inertias: tuple[np.ndarray, np.ndarray] | None = None) -> Family:  # fmt: skip
    """The cascade's family (module docstring) on top of ``base`` (its law, filters, feedforwards kept).

    ``inertias``: (lightest, heaviest) per axis instead of the plants' (a measured FRD's, tuning/frd.py).

    ``schedule_nominal``: each axis' speed loop may also take a gain schedule over the pose (``speed_schedule_inertia``
    J_s, the smallest M̂_jj(q) of the controller's model ``schedule_nominal`` over the set): every shape then comes
    twice, fixed and scheduled, and the objective chooses per axis. A scheduled shape uses the same formulas with the
    inertias the scheduled loop sees (:func:`scheduled_inertias`) in place of the true ones, so the spread
    J_max/J_min that lowers ω_h is only what the schedule does not follow (payload, model error)."""
    if inertias is None:
        fixed = (reference_inertias(plants), reference_inertias(plants, heaviest=True))
    else:
        fixed = tuple(np.asarray(v, float) for v in inertias)
    js, *sched = scheduled_inertias(plants, schedule_nominal) if schedule_nominal is not None else (None, None, None)
    kt = np.array([d.motor.torque_constant for d in robot.drives.as_tuple()])
    cur = current_pi(robot, _current_bandwidths(spec, base))
    nyq = math.pi / base.servo_period
    ceiling = [a.max_speed_gain for a in spec.as_tuple()]

    def config(scales, shape):
        ri, rp = shape[:2]
        scheduled = len(shape) > 2 and shape[2]
        jmin, jmax = sched if scheduled else fixed
        axes = {}
        for j, name in enumerate(JOINT_NAMES):
            old = getattr(base.cascade, name)
            wv = float(scales[j])
            wh = wv * jmin[j] / jmax[j]
            kvp = jmin[j] * wv / kt[j]
            if ceiling[j] is not None:
                kvp = min(kvp, ceiling[j])
            axes[name] = AxisCascadeGains(
                position_p=wh / rp, position_i=0.0, position_d=0.0, derivative_filter=old.derivative_filter,
                speed_p=kvp, speed_i=kvp * wh / ri, current_p=cur[j][0], current_i=cur[j][1],
                velocity_feedforward=old.velocity_feedforward, acceleration_feedforward=old.acceleration_feedforward,
                speed_schedule_inertia=float(js[j]) if scheduled else None,
            )  # fmt: skip
        return base.model_copy(update={"cascade": base.cascade.model_validate(axes)})

    def describe(scales, shape):
        ri, rp = shape[:2]
        scheduled = len(shape) > 2 and shape[2]
        jmin, jmax = sched if scheduled else fixed
        rows = [
            {"speed_crossover_hz": float(scales[j]) / (2 * math.pi), "speed_integral_ratio": ri,
             "position_ratio": rp, "lightest_inertia": float(jmin[j]), "heaviest_inertia": float(jmax[j])}
            for j in range(4)
        ]  # fmt: skip
        if schedule_nominal is not None:
            for j, r in enumerate(rows):
                r["schedule_inertia"] = float(js[j]) if scheduled else None
        return rows

    shapes = ((4.0, 4.0), (2.0, 4.0), (4.0, 2.0), (6.0, 6.0))
    if schedule_nominal is not None:
        shapes = tuple((*s, False) for s in shapes) + tuple((*s, True) for s in shapes)
    return Family(base.law, "speed-loop crossover at the lightest inertia", "rad/s", shapes, 2 * math.pi * 2.0,
                  0.5 * nyq, config, describe)  # fmt: skip


def dob_family(base: ServoConfig, robot: Robot, plants: list[Plant], spec: TuningSpec) -> Family:
    """The disturbance observer on the cascade: the cascade's family (its current PI, speed PI and position P from
    the same scale, the speed-loop crossover ω_v at the lightest inertia) with a Q-filter cut-off f_Q per shape.
    Shapes: (r_i, r_p, f_Q [Hz]); the observer's order and nominal inertia are the base configuration's (default:
    order 2, M̂_jj(q) at the measured pose). f_Q is a shape, not tied to the scale: the observer's own loop (its
    Q-filter against the delay) sets how high it may go, whatever the cascade's crossover (measured on the paper
    robot: with f_Q tied to the crossover, f_Q = 0.5–1 × ω_v / 2π, the spec was infeasible on the shoulder, its
    phase margin 40.8° at best at the extended pose with 1 kg)."""
    from ..control.laws.dob import DobGains

    casc = cascade_family(base, robot, plants, spec)
    old = base.params if isinstance(base.params, DobGains) else DobGains()

    def config(scales, shape):
        ri, rp, fq = shape
        cfg = casc.config(scales, (ri, rp))
        axes = {name: getattr(old, name).model_copy(update={"cutoff_hz": fq}) for name in JOINT_NAMES}
        return cfg.model_copy(update={"params": DobGains(**axes)})

    def describe(scales, shape):
        ri, rp, fq = shape
        rows = casc.describe(scales, (ri, rp))
        for r in rows:
            r["q_filter_cutoff_hz"] = fq
        return rows

    shapes = ((4.0, 4.0, 20.0), (4.0, 4.0, 40.0), (2.0, 4.0, 40.0), (4.0, 4.0, 80.0))
    return Family(base.law, casc.scale_name, casc.scale_unit, shapes, casc.lo, casc.hi, config, describe)


def computed_torque_family(base: ServoConfig, robot: Robot, plants: list[Plant], spec: TuningSpec) -> Family:
    """Computed torque's PD outer loops (module docstring); the current loop tuned as the cascade's."""
    cur = current_pi(robot, _current_bandwidths(spec, base))
    nyq = math.pi / base.servo_period

    def config(scales, shape):
        zeta = shape
        ct_axes = {name: AxisPD(natural_frequency=float(scales[j]), damping=zeta, integral=0.0)
                   for j, name in enumerate(JOINT_NAMES)}  # fmt: skip
        casc = {name: getattr(base.cascade, name).model_copy(update={"current_p": cur[j][0], "current_i": cur[j][1]})
                for j, name in enumerate(JOINT_NAMES)}  # fmt: skip
        return base.model_copy(update={
            "computed_torque": base.computed_torque.model_validate(ct_axes),
            "cascade": base.cascade.model_validate(casc),
        })  # fmt: skip

    def describe(scales, shape):
        return [{"natural_frequency_hz": float(scales[j]) / (2 * math.pi), "damping": shape} for j in range(4)]

    return Family(base.law, "outer-loop natural frequency", "rad/s", (0.7, 1.0, 1.4), 2 * math.pi * 0.5,
                  0.25 * nyq, config, describe)  # fmt: skip


def constraint_values(m: LoopMetrics, spec: TuningSpec) -> dict[str, np.ndarray]:
    """Each constraint's slack per (plant, axis): >= 0 where it holds (dB, °, s, -), and stability (±1)."""
    a = spec.as_tuple()
    gm = np.array([s.min_gain_margin_db for s in a])
    pm = np.array([s.min_phase_margin_deg for s in a])
    dm = np.array([s.min_delay_margin_s for s in a])
    ms = np.array([s.max_peak_sensitivity for s in a])
    return {
        "stability": np.where(m.stable, 1.0, -1.0)[:, None] * np.ones((1, 4)),
        "gain margin [dB]": m.gm_db - gm,
        "phase margin [deg]": m.pm_deg - pm,
        "delay margin [s]": m.dm_s - dm,
        "peak sensitivity M_s": ms - m.ms,
    }


def _feasible(m: LoopMetrics, spec: TuningSpec) -> np.ndarray:
    """(4,) every constraint of each axis holds at every plant."""
    ok = np.ones(4, bool)
    for v in constraint_values(m, spec).values():
        ok &= np.all(np.nan_to_num(v, nan=-1.0) >= 0.0, axis=0)
    return ok


def _objective(m: LoopMetrics, spec: TuningSpec) -> np.ndarray:
    """(4,) larger is better: −worst compliance peak (rejection) or the worst bandwidth."""
    if spec.objective == "rejection":
        return -np.max(m.compliance, axis=0)
    return np.nanmin(np.where(np.isnan(m.bandwidth), 0.0, m.bandwidth), axis=0)


@dataclasses.dataclass(frozen=True)
class SearchResult:
    family: Family
    scales: np.ndarray
    shapes: tuple
    config: ServoConfig
    metrics: LoopMetrics
    evaluations: int


class _Counter:
    def __init__(self, loops: LoopSet, family: Family, progress=None):
        self.loops, self.family, self.n, self.progress = loops, family, 0, progress

    def __call__(self, scales, shapes) -> LoopMetrics:
        self.n += 1
        if self.progress is not None:
            self.progress(self.n)
        try:
            cfg = _mixed_config(self.family, scales, shapes)
        except ScaralabError:
            # a family whose configuration is a synthesis (H∞) can find no controller at some scales (measured: the
            # reproduction's drawn nominal model, seed 1, at a crossover of the scan): that point is infeasible
            # (tests/test_tuning.py::test_a_candidate_that_cannot_be_built_is_infeasible)
            return _infeasible_metrics(len(self.loops.plants))
        return self.loops.evaluate(cfg)


def _infeasible_metrics(n: int) -> LoopMetrics:
    """The loops of a candidate that could not be built: unstable on every plant, every margin −inf."""
    bad = np.full((n, 4), -np.inf)
    nan, inf = np.full((n, 4), np.nan), np.full((n, 4), np.inf)
    return LoopMetrics(bad, bad.copy(), bad.copy(), nan, inf, inf.copy(), nan.copy(), np.zeros(n, bool),
                       np.full(n, np.inf))  # fmt: skip


def _mixed_config(family: Family, scales, shapes) -> ServoConfig:
    """A config with axis j's gains from shape ``shapes[j]``: built shape by shape, axis tables taken from each."""
    if all(s == shapes[0] for s in shapes):
        return family.config(np.asarray(scales, float), shapes[0])
    configs = {s: family.config(np.asarray(scales, float), s) for s in set(shapes)}
    first = configs[shapes[0]]
    upd = {}
    for table in ("cascade", "computed_torque", "outer", "params"):
        if not all(hasattr(getattr(first, table), name) for name in JOINT_NAMES):
            continue  # no per-axis table (a law without parameters of its own)
        axes = {name: getattr(getattr(configs[shapes[j]], table), name) for j, name in enumerate(JOINT_NAMES)}
        upd[table] = getattr(first, table).model_validate(axes)
    return first.model_copy(update=upd)


def _raise(evaluate, family: Family, spec: TuningSpec, shapes, n_scan: int = 12, n_bisect: int = 7):
    """Every axis' highest feasible scale with the others at theirs (module docstring). Returns (scales, ok)."""
    grid = np.geomspace(family.lo, family.hi, n_scan)
    feas = np.zeros((n_scan, 4), bool)
    for k, s in enumerate(grid):
        feas[k] = _feasible(evaluate(np.full(4, s), shapes), spec)
    lo = np.full(4, np.nan)
    hi = np.full(4, np.nan)
    for j in range(4):
        idx = np.flatnonzero(feas[:, j])
        if idx.size == 0:
            continue
        # the highest feasible point below the first failure above the lowest feasible point
        k = idx[0]
        while k + 1 < n_scan and feas[k + 1, j]:
            k += 1
        lo[j] = grid[k]
        hi[j] = grid[k + 1] if k + 1 < n_scan else grid[k]
    ok = ~np.isnan(lo)
    cur = np.where(ok, lo, family.lo)
    for _ in range(n_bisect):
        mid = np.where(ok & (hi > lo), np.sqrt(np.where(ok, lo * hi, 1.0)), cur)
        f = _feasible(evaluate(mid, shapes), spec)
        lo = np.where(ok & f, mid, lo)
        hi = np.where(ok & ~f, mid, hi)
        cur = np.where(ok, lo, cur)
    # the joint point: lower a failing axis until every axis passes
    for _ in range(20):
        f = _feasible(evaluate(cur, shapes), spec)
        if np.all(f | ~ok):
            break
        cur = np.where(ok & ~f, np.maximum(cur * 0.9, family.lo), cur)
    return cur, ok


def search(loops: LoopSet, family: Family, spec: TuningSpec, *, progress=None) -> SearchResult:
    """The family's best gains on ``loops`` for ``spec`` (module docstring); :class:`TuningInfeasible` if none.
    ``progress(evaluations)``, if given, is called after each candidate's evaluation."""
    evaluate = _Counter(loops, family, progress)
    per_shape = {}
    for shape in family.shapes:
        shapes = (shape,) * 4
        scales, ok = _raise(evaluate, family, spec, shapes)
        m = evaluate(scales, shapes)
        per_shape[shape] = (scales, ok & _feasible(m, spec), _objective(m, spec))
    best_shapes, best_scales = [], np.zeros(4)
    for j in range(4):
        cands = [(obj[j], s) for s, (sc, ok, obj) in per_shape.items() if ok[j]]
        if not cands:
            _infeasible(loops, family, spec, j, evaluate)
        _, s = max(cands, key=lambda c: c[0])
        best_shapes.append(s)
        best_scales[j] = per_shape[s][0][j]
    shapes = tuple(best_shapes)
    # the mixed point (each axis at its own shape): checked jointly, a failing axis lowered (the axes couple)
    m = evaluate(best_scales, shapes)
    f = _feasible(m, spec)
    for _ in range(20):
        if np.all(f):
            break
        best_scales = np.where(f, best_scales, np.maximum(best_scales * 0.9, family.lo))
        m = evaluate(best_scales, shapes)
        f = _feasible(m, spec)
    if not np.all(f):
        _infeasible(loops, family, spec, int(np.flatnonzero(~f)[0]), evaluate)
    cfg = _mixed_config(family, best_scales, shapes)
    return SearchResult(family, best_scales, shapes, cfg, m, evaluate.n)


def _infeasible(loops: LoopSet, family: Family, spec: TuningSpec, j: int, evaluate) -> None:
    """Raise :class:`TuningInfeasible` for axis j: the constraint furthest from holding at the lowest scale (the
    most robust point of the family) and the best value it reaches over the scan."""
    best = None
    for shape in family.shapes:
        for s in np.geomspace(family.lo, family.hi, 8):
            m = evaluate(np.full(4, s), (shape,) * 4)
            cv = constraint_values(m, spec)
            worst_name, worst_slack, worst_i = None, np.inf, 0
            for name, v in cv.items():
                col = np.nan_to_num(v[:, j], nan=-np.inf)
                i = int(np.argmin(col))
                if col[i] < worst_slack:
                    worst_name, worst_slack, worst_i = name, float(col[i]), i
            if best is None or worst_slack > best[1]:
                best = (worst_name, worst_slack, worst_i, s, shape)
    name, slack, i, s, shape = best
    lim = _limit(spec.axis(j), name)
    value = lim + slack if name != "peak sensitivity M_s" else lim - slack
    raise TuningInfeasible(JOINT_NAMES[j], name, value, lim, loops.plants[i].label,
                           f"{family.scale_name} {s:.4g} {family.scale_unit}, shape {shape}")  # fmt: skip


def _limit(a: AxisSpec, name: str) -> float:
    return {
        "stability": 0.0,
        "gain margin [dB]": a.min_gain_margin_db,
        "phase margin [deg]": a.min_phase_margin_deg,
        "delay margin [s]": a.min_delay_margin_s,
        "peak sensitivity M_s": a.max_peak_sensitivity,
    }[name]


def conditions_for(spec: TuningSpec, conditions: Conditions) -> tuple[Conditions, int]:
    """The loop conditions of the tuning (the scenario's sensing and friction) and the delay [servo samples]."""
    delay = conditions.delay_samples if spec.delay_samples is None else spec.delay_samples
    return conditions, int(delay)
