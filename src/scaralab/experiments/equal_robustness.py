"""The paper's comparison at equal robustness: each controller tuned by :func:`scaralab.tune` to the same
specification over the same plants, then run on the paper's two moves under the fairness rule.

The reproduction's headline compares the controllers at Table 2's gains (as the project reads them), whose
independent cascade has a gain margin of a fraction of a dB at the extended pose with one sample of delay, and
computed torque matched to it by bandwidth. Here every controller is instead tuned to the same spec
(:class:`~scaralab.tuning.TuningSpec`, default GM ≥ 8 dB, PM ≥ 45°, M_s ≤ 1.6 at 72 plants), each by its own
family (``docs/tuning.md``), each certified by the exact loop analysis at the plants and between them:

* the independent cascade and the decoupled cascade share the tuned cascade's feedback gains. The decoupling
  feedforward changes no loop, so the pair differs only in the decoupling, the fairness rule's pair. Both get the
  velocity feedforward.
* computed torque gets its tuned PD outer loops, and, as "PD plus robust", its tuned H∞ outer loops (the W_S
  crossover and the weight structure per axis chosen by the tuner's H∞ family);
* the disturbance observer its own tuned cascade and Q-filter (its family: ``docs/tuning.md``), with the velocity
  feedforward of the cascades;
* the independent cascade with its speed loop's gain schedule over the pose (speed gains ∝ M̂_jj(q)), tuned to the
  same spec: its ratio to the fixed-gain independent cascade says whether the schedule beats fixed gains;
* every tunable law that the reproduction compares joins the same way (:data:`CONTROLLERS`).

Beside them: Table 2's independent cascade (the reproduction's headline baseline) on the same moves and conditions,
and its worst margins over the same plant set, so the tuned baseline's peaks can be read against Table 2's.

Conditions: the reproduction's realistic ones (quantised encoders, estimated velocity, friction, one servo sample
of computation delay, the seeded model mismatch), the same for every run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ..analysis.metrics import run_metrics
from ..control.servo import AxisCascadeGains, CascadeGains, ServoConfig, Table2Reading
from ..model.records import JOINT_NAMES, Robot
from ..sim.batch import simulate_many
from ..sim.simulate import Scenario, SimulationDiverged
from ..tuning import LoopSet, TuningResult, TuningSpec, plant_set, tune
from ..tuning.plants import scenario_parts
from ..tuning.tuner import conditions_for
from ..viz.formatting import ratio_for_json
from .paper import ReproductionSpec, _scenario, paper_moves, realistic_conditions

__all__ = ["EqualRobustness", "equal_robustness", "CONTROLLERS", "table2_servo", "tune_controllers", "tuned_servos"]

#: the controllers compared at equal robustness → the tuning they take their gains from
CONTROLLERS = {"independent": "cascade", "decoupled_feedforward": "cascade", "computed_torque": "computed_torque",
               "computed_torque_hinf": "computed_torque_hinf", "dob": "dob",
               "independent_scheduled": "cascade_scheduled"}  # fmt: skip
#: the tunings run: name → (the law tune() tunes, with the speed loop's gain schedule over the pose, computed
#: torque's outer loops)
TUNINGS = {"cascade": ("independent", False, None), "computed_torque": ("computed_torque", False, "pid"),
           "computed_torque_hinf": ("computed_torque", False, "hinf"), "dob": ("dob", False, None),
           "cascade_scheduled": ("independent", True, None)}  # fmt: skip
_ROT = JOINT_NAMES[:3]


@dataclasses.dataclass(frozen=True)
class EqualRobustness:
    """The tuned controllers, their runs' peak errors [rad, m for z], the ratios independent ÷ controller, and
    Table 2's independent cascade beside them (its peaks on the same runs' conditions and its grid margins over
    the same plant set)."""

    spec: TuningSpec
    tuned: dict[str, TuningResult]
    peaks: dict[str, dict[str, np.ndarray]]  # move -> controller -> (4,)
    conditions: str
    table2_peaks: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # move -> (4,)
    table2_margins: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)  # axis -> worst margins
    wall_s: float = 0.0
    servos: dict[str, ServoConfig] = dataclasses.field(default_factory=dict)  # controller -> what it ran

    def ratios(self, move: str) -> dict[str, np.ndarray]:
        """independent ÷ controller per axis (the reproduction's conventions: x ÷ 0 = inf, 0 ÷ 0 = NaN)."""
        base = self.peaks[move]["independent"]
        return {c: _ratio(base, p) for c, p in self.peaks[move].items() if c != "independent"}

    def table2_over_tuned(self, move: str) -> np.ndarray:
        """Table 2's independent peak ÷ the tuned independent cascade's, per axis (> 1: the tuned loop follows
        better)."""
        return _ratio(self.table2_peaks[move], self.peaks[move]["independent"])

    def margins(self, tuning: str) -> dict[str, dict[str, float]]:
        """The certified worst margins of one tuning per axis (GM [dB], PM [°], M_s), from its certificate."""
        c = self.tuned[tuning].certificate
        return {a: {"gm_db": c.min_gain_margin_db[a], "pm_deg": c.min_phase_margin_deg[a],
                    "ms": c.max_peak_sensitivity[a]} for a in JOINT_NAMES}  # fmt: skip

    def rows(self) -> list[dict]:
        out = []
        for move, per in self.peaks.items():
            r = self.ratios(move)
            for c, p in per.items():
                row = {"move": move, "controller": c}
                for j, a in enumerate(_ROT):
                    row[f"{a} peak [rad]"] = float(p[j])
                    row[f"{a} ratio"] = float(r[c][j]) if c in r else 1.0
                out.append(row)
        return out

    def to_dict(self) -> dict:
        """Plain data for metrics.json: the spec, per tuning its certificate and gains, per move the peaks and ratios,
        Table 2's peaks and margins."""

        def num(x):
            x = float(x)
            return None if math.isnan(x) else (("inf" if x > 0 else "-inf") if math.isinf(x) else x)

        tunings = {}
        for name, t in self.tuned.items():
            c = t.certificate
            tunings[name] = {
                "law": t.law, "search_s": t.wall_s, "evaluations": t.evaluations,
                "certificate": None if c is None else {
                    "passed": c.passed, "plants_checked": c.plants_checked,
                    "between_grid_points": c.between_grid_points, "wall_s": c.wall_s,
                    "failures": list(c.failures), "unstable": list(c.unstable),
                    "worst": {a: {k: num(v) for k, v in m.items()} for a, m in self.margins(name).items()},
                },
                "parameters": {a: p for a, p in zip(JOINT_NAMES, t.parameters)},
                "binding": [dataclasses.asdict(b) for b in t.binding],
            }  # fmt: skip
        moves = {}
        for move, per in self.peaks.items():
            moves[move] = {
                # peak errors in rad, Z's in m
                "peak_error": {c: {a: num(p[j]) for j, a in enumerate(JOINT_NAMES)} for c, p in per.items()},
                "ratio_independent_over": {c: {a: ratio_for_json(float(r[j])) for j, a in enumerate(_ROT)}
                                           for c, r in self.ratios(move).items()},
                "table2_independent_peak_error": {a: num(v) for a, v in zip(JOINT_NAMES, self.table2_peaks[move])},
                "table2_over_tuned_independent": {a: ratio_for_json(float(v))
                                                  for a, v in zip(_ROT, self.table2_over_tuned(move))},
            }  # fmt: skip
        return {
            "spec": self.spec.model_dump(mode="json"),
            "conditions": self.conditions,
            "tunings": tunings,
            "moves": moves,
            "table2_margins": {a: {k: num(v) for k, v in m.items()} for a, m in self.table2_margins.items()},
            "wall_s": self.wall_s,
        }


def tuning_jobs(robot: Robot, rep: ReproductionSpec, spec: TuningSpec | None = None) -> list[tuple]:
    """The tunings :func:`equal_robustness` makes, as picklable jobs for :func:`run_tuning_job` (a caller may run them
    in worker processes into a cache that :func:`equal_robustness` then reads)."""
    _, spec, seed_sc = _setting(robot, rep, spec)
    return [(seed_sc, spec, *t) for t in TUNINGS.values()]


def _setting(robot: Robot, rep: ReproductionSpec, spec: TuningSpec | None):
    """(the paper's moves, the spec, the scenario every tuning starts from) of the comparison."""
    if spec is None:
        spec = TuningSpec(plants=rep.tuning_plants, delay_samples=rep.delay_samples)
    moves = paper_moves(robot, settle_time=rep.settle_time)
    base_servo = ServoConfig(acceleration_filter_hz=rep.acceleration_filter_hz)
    seed_sc = _scenario(moves[0], robot, base_servo, realistic_conditions(rep), rep.mismatch, rep.seed,
                        "equal-robustness")  # fmt: skip
    return moves, spec, seed_sc


def run_tuning_job(job, cache) -> bool:
    """Run one job of :func:`tuning_jobs` into the tuning cache ``cache`` (its result is read back from there);
    True where it was already there."""
    sc, spec, law, schedule, outer = job
    return tune(sc, spec, law=law, workers=1, cache=cache, schedule=schedule, outer_loops=outer).from_cache


def _ratio(base: np.ndarray, p: np.ndarray) -> np.ndarray:
    safe = np.where(p > 0, p, 1.0)
    return np.where(p > 0, base / safe, np.where(base > 0, np.inf, np.nan))


def _with_velocity_feedforward(servo: ServoConfig) -> ServoConfig:
    """``servo`` with q̇_d into every axis' speed command (the fairness rule's setting for every cascade)."""
    casc = servo.cascade
    vff = {n: getattr(casc, n).model_copy(update={"velocity_feedforward": 1.0}) for n in JOINT_NAMES}
    return servo.model_copy(update={"cascade": casc.model_validate(vff)})


def table2_servo(rep: ReproductionSpec) -> ServoConfig:
    """The reproduction's headline baseline: Table 2's cascade (series reading) with velocity feedforward."""
    g = AxisCascadeGains.table2(Table2Reading.SERIES, velocity_feedforward=1.0)
    return ServoConfig(cascade=CascadeGains(shoulder=g, elbow=g, wrist=g, z=g),
                       acceleration_filter_hz=rep.acceleration_filter_hz)  # fmt: skip


def _set_margins(scenario, spec: TuningSpec) -> dict[str, dict[str, float]]:
    """A configuration's worst grid margins per axis over the spec's plant set (the tuner's evaluator: GM [dB] and
    PM [°] at the crossings, M_s), taken over the plants whose closed loop is stable, and how many of the plants
    are unstable (``unstable_plants`` of ``plants``)."""
    servo, robot, nominal, cond = scenario_parts(scenario)
    plants = plant_set(robot, spec.plants)
    cond_t, delay = conditions_for(spec, cond)
    m = LoopSet(servo, nominal, plants, cond_t, delay).evaluate(servo)
    out = {}
    stable = np.asarray(m.stable, bool)
    for j, a in enumerate(JOINT_NAMES):
        # the worst over the plants whose closed loop is stable: a margin of an unstable loop describes no loop
        # (NaN where none is stable)
        worst = {k: float(f(v[stable, j])) if stable.any() else math.nan
                 for k, f, v in (("gm_db", np.nanmin, m.gm_db), ("pm_deg", np.nanmin, m.pm_deg),
                                 ("ms", np.nanmax, m.ms))}  # fmt: skip
        out[a] = {**worst, "unstable_plants": int(np.sum(~stable)), "plants": int(stable.size)}
    return out


def tune_controllers(seed: Scenario, spec: TuningSpec, *, progress: Callable[[str], None] | None = None,
                     workers: int | None = None, cache=None, controllers=None) -> dict[str, TuningResult]:  # fmt: skip
    """The tunings of :data:`TUNINGS` that ``controllers`` (names of :data:`CONTROLLERS`; None: all) take their
    gains from (name → :class:`~scaralab.tuning.TuningResult`), each by :func:`scaralab.tune` from the scenario
    ``seed`` (its robot, servo rates and conditions) to ``spec``; ``progress(label)`` before each. The one place the
    comparison's tunings are made: the reproduction's comparison at equal robustness and the throughput study's
    (``scaralab.cycle``) both call it."""
    say = progress or (lambda label: None)
    wanted = set(TUNINGS) if controllers is None else {CONTROLLERS[c] for c in controllers}
    tuned = {}
    for name, (law, schedule, outer) in TUNINGS.items():
        if name not in wanted:
            continue
        say(f"tuning {name} to the spec ({len(plant_set(seed.robot, spec.plants))} plants) and certifying it")
        tuned[name] = tune(seed, spec, law=law, workers=workers, cache=cache, schedule=schedule, outer_loops=outer)
    return tuned


def tuned_servos(tuned: dict[str, TuningResult]) -> dict[str, ServoConfig]:
    """The controllers of the comparison (:data:`CONTROLLERS`) whose tunings ``tuned`` holds, from
    :func:`tune_controllers`' tunings, under the
    fairness rule: the independent and the decoupled cascade share the tuned cascade's feedback gains, and every
    cascade (the observer's included) gets the velocity feedforward."""
    out = {}
    if "cascade" in tuned:
        casc = _with_velocity_feedforward(tuned["cascade"].config).cascade
        for law in ("independent", "decoupled_feedforward"):
            out[law] = tuned["cascade"].config.model_copy(update={"law": law, "cascade": casc})
    if "computed_torque" in tuned:
        out["computed_torque"] = tuned["computed_torque"].config
    if "computed_torque_hinf" in tuned:
        out["computed_torque_hinf"] = tuned["computed_torque_hinf"].config
    if "dob" in tuned:
        out["dob"] = _with_velocity_feedforward(tuned["dob"].config)
    if "cascade_scheduled" in tuned:
        out["independent_scheduled"] = _with_velocity_feedforward(tuned["cascade_scheduled"].config)
    return out


def equal_robustness(robot: Robot, spec: TuningSpec | None = None, *, reproduction: ReproductionSpec | None = None,
                     progress: Callable[[str], None] | None = None,
                     workers: int | None = None, cache=None,
                     tuned_here: frozenset[str] = frozenset()) -> EqualRobustness:  # fmt: skip
    """Tune the cascade and computed torque to ``spec`` (default: the default spec on the reproduction's plant set,
    with its delay) and run the controllers and Table 2's cascade on the paper's two moves (module docstring).
    ``progress(label)`` is called before each step; ``workers``: the certificates' processes
    (:func:`scaralab.tuning.tune.certify`; 1: in this process, as a caller running it in a thread needs);
    ``cache``: the tunings' cache (:func:`scaralab.tune`'s ``cache``); ``tuned_here``: the tunings a caller has just
    computed into it (:func:`run_tuning_job`), which are then not reported as read back from an earlier run."""
    import time

    t0 = time.perf_counter()
    rep = ReproductionSpec() if reproduction is None else reproduction
    moves, spec, seed_sc = _setting(robot, rep, spec)
    say = progress or (lambda label: None)
    cond = seed_sc.conditions
    tuned = tune_controllers(seed_sc, spec, progress=say, workers=workers, cache=cache)
    for name in tuned_here & tuned.keys():
        tuned[name] = dataclasses.replace(tuned[name], from_cache=False)
    servos = {**tuned_servos(tuned), "table2": table2_servo(rep)}
    say("Table 2's margins over the same plants")
    t2_margins = _set_margins(dataclasses.replace(seed_sc, servo=servos["table2"]), spec)
    scenarios, keys = [], []
    for mv in moves:
        for c, servo in servos.items():
            sc = _scenario(mv, robot, servo, cond, rep.mismatch, rep.seed, f"{mv.name}-{c}-tuned")
            scenarios.append(sc if rep.safety is None else dataclasses.replace(sc, safety=rep.safety))
            keys.append((mv, c))
    say(f"simulating the {len(scenarios)} runs at equal robustness")
    results = simulate_many(scenarios)
    for (mv, c), res in zip(keys, results):
        if isinstance(res, SimulationDiverged):
            raise res
    peaks: dict[str, dict[str, np.ndarray]] = {}
    t2_peaks: dict[str, np.ndarray] = {}
    for (mv, c), res in zip(keys, results):
        m = run_metrics(res, robot, move_end=mv.move_time)
        p = np.array([m.axes[a].peak_error_rad for a in JOINT_NAMES])
        if c == "table2":
            t2_peaks[mv.name] = p
        else:
            peaks.setdefault(mv.name, {})[c] = p
    delay = f"{rep.delay_samples} servo sample{'' if rep.delay_samples == 1 else 's'} of delay"
    conditions = (f"realistic: quantised encoders, estimated velocity, friction, {delay}, seeded model mismatch "
                  f"±{rep.model_spread:g}, torque constants {rep.torque_constant_error:+.0%}; velocity feedforward "
                  "in every cascade")  # fmt: skip
    return EqualRobustness(spec, tuned, peaks, conditions, t2_peaks, t2_margins, time.perf_counter() - t0, servos)
