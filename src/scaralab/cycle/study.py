"""The throughput of a layout's transfer schedule under a scenario's controller: every move the shortest that
settles in closed loop (:mod:`scaralab.cycle.search`), the cycle they make, the controllers compared and the found
moves re-run over model errors and payloads."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..control.servo import AxisCascadeGains, CascadeGains, OuterLoops, ServoConfig, Table2Reading
from ..errors import ScaralabError, ThroughputError
from ..model.records import JOINT_NAMES, Robot
from ..sim.batch import simulate_many
from ..sim.conditions import nominal_robot
from ..sim.simulate import Scenario
from ..trajectory.stations import StationMap, TransferOptions, plan_transfer
from .schedule import Schedule, default_schedule, schedule_of
from .search import MoveResult, MoveRunner, find_moves, loaded_robot, moves_of
from .spec import ThroughputSpec

__all__ = [
    "ThroughputResult",
    "throughput",
    "CONTROLLERS",
    "controller_servo",
    "tuned_controllers",
    "ControllerComparison",
    "compare_controllers",
    "Robustness",
    "MoveRobustness",
    "robustness",
    "MOVING",
]

#: an axis counts as moving in a move when it travels more than this (rad on the rotary axes, m on Z)
MOVING = (1e-6, 1e-6, 1e-6, 1e-7)


@dataclass(frozen=True)
class ThroughputResult:
    """The found moves of one cycle of the schedule under one controller.

    ``moves`` in the order the robot makes them; each move's time in the cycle is until it is in position (the
    found duration plus its settling plus the dwell): the next move starts then. ``planned_cycle`` is the plan's
    cycle at its open-loop speed sets (no waits), for comparison.
    """

    controller: str
    schedule: Schedule
    spec: ThroughputSpec
    moves: tuple[MoveResult, ...]
    planned_cycle: float
    runs: int
    wall: float

    @property
    def cycle_time(self) -> float:
        return float(sum(m.time for m in self.moves))

    @property
    def wafers_per_hour(self) -> float:
        """One wafer per cycle (a single blade carries one wafer through the whole route)."""
        return 3600.0 / self.cycle_time

    def critical(self, n: int = 5) -> tuple[MoveResult, ...]:
        """The ``n`` moves that take longest (a single blade serves the route in series: every move is on the
        critical path; these are the ones worth speeding up)."""
        return tuple(sorted(self.moves, key=lambda m: -m.time)[:n])

    def timeline(self) -> list[dict]:
        """One row per move: start, end of the move, in position [s, in the cycle], the axes that move, the
        constraint that stops it going faster."""
        rows, t = [], 0.0
        for m in self.moves:
            moving = [JOINT_NAMES[j] for j, d in enumerate(m.move.displacement()) if d > MOVING[j]]
            rows.append(
                {
                    "label": m.label,
                    "phase": m.move.phase,
                    "carrying": m.move.carrying,
                    "start_s": t,
                    "move_end_s": t + m.duration,
                    "in_position_s": t + m.time,
                    "axes": moving,
                    "limit": m.limit,
                }
            )
            t += m.time
        return rows

    def as_dict(self) -> dict:
        return {
            "controller": self.controller,
            "schedule": self.schedule.text(),
            "slot": self.schedule.slot,
            "cycle_time_s": self.cycle_time,
            "planned_cycle_time_s": self.planned_cycle,
            "wafers_per_hour": self.wafers_per_hour,
            "runs": self.runs,
            "wall_s": self.wall,
            "critical": [m.label for m in self.critical()],
            "moves": [
                {
                    "label": m.label,
                    "phase": m.move.phase,
                    "carrying": m.move.carrying,
                    "planned_duration_s": m.move.planned_duration,
                    "scale": m.found.scale,
                    "duration_s": m.duration,
                    "in_position_s": m.time,
                    "settle_s": m.settle,
                    "bracket": list(m.bracket),
                    "limit": m.limit,
                    "peak_current_ratio": m.found.current_ratio,
                    "peak_slip_ratio": m.found.slip_ratio,
                    "plane_error_m": m.found.plane_error,
                    "z_error_m": m.found.z_error,
                    "candidates": len(m.candidates),
                    "rounds": m.rounds,
                }
                for m in self.moves
            ],
        }


def _stations(stations) -> tuple[StationMap, TransferOptions]:
    if isinstance(stations, tuple) and len(stations) == 2 and isinstance(stations[0], StationMap):
        return stations[0], stations[1]
    if isinstance(stations, StationMap):
        return stations, TransferOptions()
    raise ValueError(
        f"stations = {stations!r}: must be a StationMap or the (StationMap, TransferOptions) pair of "
        "scaralab.io.stations_file.load_stations"
    )


def _plan(robot: Robot, stations: StationMap, options: TransferOptions, spec: ThroughputSpec):
    schedule = schedule_of(spec.schedule or default_schedule(stations), stations, slot=spec.slot)
    # plan_transfer checks every station it serves (UnreachableStationError naming it) before any run
    plan = plan_transfer(robot, stations, schedule.sequence(stations), wafer=spec.wafer, options=options)
    bad = [v for v in plan.report.violations if v.quantity == "position"]
    if bad:
        raise ThroughputError(f"the planned transfer leaves a joint's position limits (no speed cures that): {bad[0]}")
    return schedule, plan


def throughput(
    stations,
    scenario: Scenario,
    spec: ThroughputSpec = ThroughputSpec(),
    *,
    controller: str | None = None,
    workers: int | None = None,
) -> ThroughputResult:
    """The fastest cycle of ``spec.schedule`` (default: the layout's FOUP → aligner → load lock → chamber → FOUP)
    that settles in closed loop under ``scenario``'s robot, controller, conditions, mismatch and seed (its
    trajectory is not used). ``stations``: a StationMap or ``load_stations``' (StationMap, TransferOptions) pair.

    Every move is searched over one time scale (:mod:`scaralab.cycle.search`), the rounds of all moves run together
    in batches on every core. Raises ScheduleError (the route), UnreachableStationError (a station out of reach),
    InfeasibleToleranceError (a tolerance no speed meets: the move, the direction, the floor and the axis) or
    ThroughputError.
    """
    if not isinstance(spec, ThroughputSpec):
        raise ValueError(f"spec = {spec!r}: must be a ThroughputSpec")
    stations, options = _stations(stations)
    wall = time.perf_counter()
    schedule, plan = _plan(scenario.robot, stations, options, spec)
    moves = moves_of(plan.trajectory)
    runners = [MoveRunner(scenario, spec, m, workers=workers) for m in moves]
    found, runs = find_moves(runners, workers=workers)
    return ThroughputResult(
        controller=controller or scenario.servo.law,
        schedule=schedule,
        spec=spec,
        moves=tuple(found),
        planned_cycle=float(plan.cycle_time),
        runs=runs,
        wall=time.perf_counter() - wall,
    )


# --- the controllers compared -----------------------------------------------------------------------------------

#: the controllers of the comparison (scaralab.control.laws names)
CONTROLLERS = ("independent", "decoupled_feedforward", "computed_torque", "dob")


def controller_servo(name: str, robot: Robot, base: ServoConfig) -> ServoConfig:
    """``base`` (rates, filters, current loop) running controller ``name`` with the reproduction's gains: Table 2's
    cascade (series reading) with velocity feedforward for both cascades and the disturbance observer's cascade
    (the fairness rule: the pair differs only in the decoupling), computed torque matched in bandwidth to that
    cascade at the extended pose (the reproduction's matching), the observer's default Q-filter."""
    from ..experiments.paper import _ct_gains  # the reproduction's one matching rule

    if name not in CONTROLLERS:
        raise ValueError(f"controller = {name!r}: must be one of {', '.join(CONTROLLERS)}")
    g = AxisCascadeGains.table2(Table2Reading.SERIES, velocity_feedforward=1.0)
    update = {
        "law": name,
        "cascade": CascadeGains(shoulder=g, elbow=g, wrist=g, z=g),
        "outer": OuterLoops(),
        "params": None,
    }
    if name == "computed_torque":
        update["computed_torque"] = _ct_gains(robot, Table2Reading.SERIES, np.zeros(4))[0]
    return base.model_copy(update=update)


def tuned_controllers(scenario: Scenario, spec=None, *, cache=None, workers: int | None = None,
                      controllers=CONTROLLERS) -> tuple[dict[str, ServoConfig], dict]:  # fmt: skip
    """Each controller tuned by :func:`scaralab.tune` to the same specification ``spec`` (a
    :class:`~scaralab.tuning.TuningSpec`; default: the default spec with the scenario's computation delay) from
    ``scenario`` (its robot, servo rates, current loop and conditions): the tunings of the reproduction's comparison
    at equal robustness (:func:`scaralab.experiments.equal_robustness.tune_controllers`, the same fairness rule:
    the two cascades share the tuned feedback gains, every cascade has the velocity feedforward). Returns
    (controller → servo, tuning name → :class:`~scaralab.tuning.TuningResult`). ``cache``: the tuning cache."""
    from ..experiments.equal_robustness import tune_controllers, tuned_servos
    from ..tuning import TuningSpec

    spec = TuningSpec(delay_samples=scenario.conditions.delay_samples) if spec is None else spec
    tuned = tune_controllers(scenario, spec, workers=workers, cache=cache, controllers=controllers)
    servos = tuned_servos(tuned)
    return {name: servos[name] for name in controllers}, tuned


@dataclass(frozen=True)
class ControllerComparison:
    """Each controller's throughput on the same layout, schedule, conditions and spec; ``baseline`` the one the
    savings are counted against (the first controller compared: by default the independent cascade); ``gains``:
    "table2" (the reproduction's Table 2 gains, :func:`controller_servo`) or "tuned" (each tuned to one spec,
    :func:`tuned_controllers`; ``margins``: each controller's worst certified GM [dB] / PM [deg] / M_s per axis)."""

    results: dict[str, ThroughputResult]
    failures: dict[str, str] = field(default_factory=dict)
    baseline: str = "independent"
    gains: str = "table2"
    margins: dict = field(default_factory=dict)

    def saved_per_cycle(self, name: str) -> float:
        """Seconds per cycle ``name`` saves against the baseline."""
        return self.results[self.baseline].cycle_time - self.results[name].cycle_time

    def saved_per_move(self, name: str) -> list[float]:
        base = self.results[self.baseline].moves
        return [b.time - m.time for b, m in zip(base, self.results[name].moves)]

    def as_dict(self) -> dict:
        out = {"baseline": self.baseline, "gains": self.gains, "controllers": {}, "failures": dict(self.failures)}
        if self.margins:
            out["margins"] = self.margins
        for name, r in self.results.items():
            entry = {
                "wafers_per_hour": r.wafers_per_hour,
                "cycle_time_s": r.cycle_time,
                "runs": r.runs,
                "wall_s": r.wall,
            }
            if self.baseline in self.results:
                entry["saved_per_cycle_s"] = self.saved_per_cycle(name)
                entry["saved_per_move_s"] = self.saved_per_move(name)
            out["controllers"][name] = entry
        return out


def compare_controllers(
    stations,
    scenario: Scenario,
    spec: ThroughputSpec = ThroughputSpec(),
    *,
    controllers=CONTROLLERS,
    workers: int | None = None,
    gains: str = "tuned",
    tuning_spec=None,
    cache=None,
) -> ControllerComparison:
    """:func:`throughput` of each controller on ``scenario``'s robot and conditions, with ``gains`` "table2"
    (:func:`controller_servo`) or "tuned" (:func:`tuned_controllers` to ``tuning_spec``, tunings kept in ``cache``).
    A controller whose study fails (e.g. a tolerance it cannot meet) is kept in ``failures`` with the message."""
    if gains not in ("table2", "tuned"):
        raise ValueError(f"gains = {gains!r}: must be 'table2' or 'tuned'")
    margins = {}
    if gains == "tuned":
        servos, tuned = tuned_controllers(scenario, tuning_spec, cache=cache, workers=workers, controllers=controllers)
        source = {"independent": "cascade", "decoupled_feedforward": "cascade"}
        for name in controllers:
            cert = tuned[source.get(name, name)].certificate
            margins[name] = {a: {"gm_db": cert.min_gain_margin_db[a], "pm_deg": cert.min_phase_margin_deg[a],
                                 "ms": cert.max_peak_sensitivity[a], "passed": cert.passed}
                             for a in JOINT_NAMES}  # fmt: skip
    else:
        servos = {name: controller_servo(name, scenario.robot, scenario.servo) for name in controllers}
    results, failures = {}, {}
    for name in controllers:
        sc = Scenario(
            robot=scenario.robot,
            trajectory=scenario.trajectory,
            servo=servos[name],
            conditions=scenario.conditions,
            mismatch=scenario.mismatch,
            seed=scenario.seed,
            name=f"{scenario.name}:{name}",
            nominal=scenario.nominal,
        )
        try:
            results[name] = throughput(stations, sc, spec, controller=name, workers=workers)
        except ScaralabError as exc:
            failures[name] = str(exc)
    return ControllerComparison(results, failures, baseline=controllers[0], gains=gains, margins=margins)


# --- robustness -------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MoveRobustness:
    """One found move over the samples: the share that misses (any rule) and by which rule (``reasons``: rule →
    share: "tolerance", "slip", "current", "diverged"), the in-position times [s] (NaN: not in position within the
    run), the margin [s] to add to its time for the yield, and on carrying moves the slip ratio's largest value over
    the samples with the time that slowing the move down would take to bring it to 1 (``slip_margin``: the move's
    duration × (√ratio − 1), the reference acceleration falling as 1/k²; 0 when it stays within)."""

    label: str
    miss_share: float
    reasons: dict
    in_position: np.ndarray
    margin: float
    slip_ratio: float = 0.0
    slip_margin: float = 0.0


@dataclass(frozen=True)
class Robustness:
    """The found moves of one controller re-run over ``samples`` draws of model error (``model_spread``: the
    U(1 − s, 1 + s) factors of the nominal model, a fresh seed per sample) and payload (the true wafer's mass × a
    factor in ``payload_range``; the controller's model keeps the nominal wafer).

    ``miss_share``: the share of transfers (whole cycles) with at least one move that misses; ``cycle_margin``: the
    time to add to the cycle so that a share ``yield_`` of the sampled cycles is in position in time (the
    empirical quantile; with fewer than ``needed_samples`` samples it is the largest, and says so)."""

    controller: str
    samples: int
    model_spread: float
    payload_range: tuple[float, float]
    yield_: float
    moves: tuple[MoveRobustness, ...]
    miss_share: float
    cycle_margin: float
    cycle_times: np.ndarray
    needed_samples: int
    wall: float
    _misses: dict = field(default_factory=dict, repr=False)

    @property
    def quantile_is_max(self) -> bool:
        return self.samples < self.needed_samples

    @property
    def slip_margin(self) -> float:
        """Seconds per cycle that slowing the slip-limited moves down would take to keep every sampled wafer on its
        pads (:class:`MoveRobustness`)."""
        return float(sum(m.slip_margin for m in self.moves))

    def miss_by_reason(self) -> dict[str, float]:
        """Rule → share of the sampled transfers in which some move broke it."""
        return {r: float(v.mean()) for r, v in self._misses.items()}

    def as_dict(self) -> dict:
        return {
            "controller": self.controller,
            "samples": self.samples,
            "model_spread": self.model_spread,
            "payload_range": list(self.payload_range),
            "yield": self.yield_,
            "miss_share": self.miss_share,
            "cycle_margin_s": self.cycle_margin,
            "needed_samples": self.needed_samples,
            "quantile_is_max": self.quantile_is_max,
            "wall_s": self.wall,
            "miss_by_reason": self.miss_by_reason(),
            "slip_margin_s": self.slip_margin,
            "moves": [
                {
                    "label": m.label,
                    "miss_share": m.miss_share,
                    "miss_by_reason": m.reasons,
                    "margin_s": m.margin,
                    "slip_ratio": m.slip_ratio,
                    "slip_margin_s": m.slip_margin,
                }
                for m in self.moves
            ],
        }


def robustness(
    result: ThroughputResult,
    scenario: Scenario,
    *,
    samples: int = 32,
    model_spread: float = 0.10,
    payload_range: tuple[float, float] = (0.8, 1.2),
    yield_: float = 0.999,
    seed: int = 0,
    horizon: float = 0.1,
    workers: int | None = None,
) -> Robustness:
    """Re-run ``result``'s found moves (``scenario``: the controller they were found for) over model errors and
    payloads (:class:`Robustness`); each run lasts ``horizon`` seconds beyond the settle window and the dwell, so
    that a late move's in-position time is measured, not only flagged."""
    if samples < 1:
        raise ValueError(f"samples = {samples!r}: must be >= 1")
    if not (0.0 <= model_spread < 1.0):
        raise ValueError(f"model_spread = {model_spread!r}: must be in [0, 1)")
    lo, hi = payload_range
    if not (0 < lo <= hi):
        raise ValueError(f"payload_range = {payload_range!r}: must be 0 < low <= high")
    if not (0.0 < yield_ < 1.0):
        raise ValueError(f"yield_ = {yield_!r}: must be in (0, 1)")
    wall = time.perf_counter()
    spec = result.spec
    rng = np.random.default_rng(seed)
    factors = rng.uniform(lo, hi, samples)
    seeds = rng.integers(0, 2**31 - 1, samples)
    mismatch = scenario.mismatch.model_copy(update={"random_spread": float(model_spread)})
    robot = scenario.robot
    jobs, judges = [], []
    for m in result.moves:
        runner = MoveRunner(scenario, spec, m.move, workers=workers)
        for f, s in zip(factors, seeds):
            true = loaded_robot(robot, spec.wafer, mass_factor=float(f)) if m.move.carrying else robot
            known = loaded_robot(robot, spec.wafer) if m.move.carrying and mismatch.payload_known else robot
            nominal = nominal_robot(known, mismatch, np.random.default_rng(int(s)))
            jobs.append(
                runner.scenario_for(
                    m.found.scale, true=true, nominal=nominal, seed=int(s), mismatch=mismatch, extra=horizon
                )
            )
            judges.append((runner, m.found.scale, true))
    outs = simulate_many(jobs, workers=workers)
    cands = [r.judge(k, res, robot=true) for (r, k, true), res in zip(judges, outs)]
    grid = np.array(cands, dtype=object).reshape(len(result.moves), samples)
    needed = int(math.ceil(1.0 / (1.0 - yield_)))
    rows = []
    ip_all = np.empty((len(result.moves), samples))
    miss_all = np.zeros((len(result.moves), samples), bool)
    for i, m in enumerate(result.moves):
        ip = np.array([c.in_position for c in grid[i]], float)
        miss = np.array([not c.feasible for c in grid[i]])
        limit_end = m.duration + spec.settle_window + spec.dwell + horizon
        ip_filled = np.where(np.isfinite(ip), ip, limit_end)  # not in position within the run: at least its end
        ip_all[i], miss_all[i] = ip_filled, miss
        q = float(np.quantile(ip_filled, yield_)) if samples >= needed else float(np.max(ip_filled))
        reasons = {}
        for c in grid[i]:
            if not c.feasible:
                reasons[c.reason] = reasons.get(c.reason, 0.0) + 1.0 / samples
        slip = float(max(c.slip_ratio for c in grid[i]))
        slip_margin = m.duration * (math.sqrt(slip) - 1.0) if math.isfinite(slip) and slip > 1.0 else 0.0
        if not math.isfinite(slip):
            slip_margin = math.inf
        rows.append(MoveRobustness(m.label, float(miss.mean()), reasons, ip, max(0.0, q - m.time), slip, slip_margin))
    misses: dict[str, np.ndarray] = {}
    for i in range(len(result.moves)):
        for s_, c in enumerate(grid[i]):
            if not c.feasible:
                misses.setdefault(c.reason, np.zeros(samples, bool))[s_] = True
    cycles = ip_all.sum(axis=0)
    qc = float(np.quantile(cycles, yield_)) if samples >= needed else float(np.max(cycles))
    return Robustness(
        controller=result.controller,
        samples=samples,
        model_spread=float(model_spread),
        payload_range=(float(lo), float(hi)),
        yield_=float(yield_),
        moves=tuple(rows),
        miss_share=float(miss_all.any(axis=0).mean()),
        cycle_margin=max(0.0, qc - result.cycle_time),
        cycle_times=cycles,
        needed_samples=needed,
        wall=time.perf_counter() - wall,
        _misses=misses,
    )
