"""The shortest closed-loop move: one move of a transfer, sped up or slowed down by one time scale, each candidate
simulated under the scenario's controller, the fastest one that meets every requirement kept.

A candidate is the planned move played ``k`` times slower (``time_scaled``: q(t/k), q̇/k, q̈/k², q⃛/k³), so one
number spans the law's speed: scaling its velocity, acceleration and jerk limits by 1/k, 1/k² and 1/k³ gives the
same profile, ``k`` times longer. A candidate is **feasible** when, simulated in closed loop (the scenario's
controller, conditions, model mismatch and seed; the wafer in the true plant on carrying moves):

* no current command reaches its drive's limit (no ``current_limit`` event), nor, with ``spec.current_fraction``
  below 1, that share of it;
* on carrying moves the wafer centre's horizontal acceleration (second differences of the true plant's tool point
  at the servo samples) stays within the slip limit μ (g + z̈ + Δp·A/m) (times ``spec.slip_fraction``), z̈ the
  difference of the true Z velocity;
* the wafer centre (the tool point of the true joint angles) comes within the handoff tolerance of the move's end
  point, in the plane and in z, no later than the end of the move plus the settle window, and stays inside for the
  dwell.

The search (:func:`find_move`): a coarse scan of ``spec.coarse`` scales, log-spaced over [``scale_min``,
``scale_max``] (default 0.3 … 1: faster than the plan, whose speed sets are open-loop limits), all run in one batch
(``simulate_many``: the compiled loop on every core); the fastest feasible scale and its faster neighbour bracket
the optimum. Where the scan holds no such pair it goes on, ``spec.widen`` scales at a time on the same spacing,
slower (none passed) or faster (the fastest passed), up to ``max_widen`` times; each further round runs
``spec.refine`` scales spaced evenly inside the bracket
and keeps the fastest feasible one and the slowest infeasible one faster than it, until the bracket is narrower than
``spec.rel_tol`` of its upper end. Scanned from the fast side, the first feasible bracket is the optimum as long as
the feasible set is an interval [k*, ∞) on the scan's resolution; where it is not (a slower move that rings longer,
a current peak that a resonance raises), the bracket still holds the fastest feasible scale of the coarse grid and
every refinement keeps the fastest feasible candidate it meets, so an infeasible island inside the bracket cannot
move the answer to a slower scale. A feasible island faster than the fastest feasible coarse point and narrower
than the coarse spacing can be missed; ``tests/test_throughput.py`` checks the answer against a dense scan and
``docs/throughput.md`` shows the scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.layout import G_IMAX
from ..control.servo import ServoController
from ..errors import InfeasibleToleranceError, ThroughputError
from ..model.kinematics import joint_positions
from ..model.records import JOINT_NAMES, Robot
from ..sim.batch import simulate_many
from ..sim.sequence import first_in_position, hold_samples, segment_phase
from ..sim.simulate import Scenario, SimulationDiverged
from ..trajectory.base import Trajectory, time_scaled
from ..trajectory.limits import WaferGrip
from .spec import ThroughputSpec

__all__ = [
    "Move",
    "Candidate",
    "MoveResult",
    "MoveRunner",
    "moves_of",
    "search_steps",
    "find_moves",
    "find_move",
    "loaded_robot",
]


@dataclass(frozen=True)
class Move:
    """One move of the cycle: its label (``"pick foup1:5 / extend"``), phase, whether the wafer is on the blade,
    and its planned trajectory (t from 0)."""

    index: int
    label: str
    phase: str
    carrying: bool
    trajectory: Trajectory

    @property
    def planned_duration(self) -> float:
        return float(self.trajectory.duration)

    def displacement(self) -> np.ndarray:
        """|q_end − q_start| per axis (rad, rad, rad, m)."""
        tr = self.trajectory
        return np.abs(np.asarray(tr.sample(tr.duration).q) - np.asarray(tr.sample(0.0).q))


def moves_of(trajectory) -> tuple[Move, ...]:
    """The moves of a planned transfer (one per piece of its concatenation)."""
    pieces = getattr(trajectory, "pieces", (trajectory,))
    out = []
    for i, p in enumerate(pieces):
        seg = p.segments[0]
        out.append(Move(i, seg.label, segment_phase(seg), bool(seg.carrying), p))
    return tuple(out)


@dataclass(frozen=True)
class Candidate:
    """One simulated candidate: scale ``k``, move duration [s], feasibility and why not (``reason``: "" or one of
    "current", "slip", "tolerance", "diverged"), the peak current command / limit (largest axis), the peak slip
    ratio (0 on empty moves), the smallest error held for the dwell within the settle window (plane, z [m]), the
    in-position time from the move's start [s] (entry + dwell; NaN when never), and the joint whose following
    error in counts is largest at the end of the window."""

    scale: float
    duration: float
    feasible: bool
    reason: str
    current_ratio: float
    slip_ratio: float
    plane_error: float
    z_error: float
    in_position: float
    worst_joint: str


@dataclass(frozen=True)
class MoveResult:
    """The fastest feasible candidate of one move and how it was found: the bracket (fastest infeasible scale, the
    found scale), the reason the faster side fails, every candidate run (in the order run) and the rounds."""

    move: Move
    found: Candidate
    bracket: tuple[float, float]
    limit: str
    candidates: tuple[Candidate, ...]
    rounds: int

    @property
    def label(self) -> str:
        return self.move.label

    @property
    def duration(self) -> float:
        return self.found.duration

    @property
    def time(self) -> float:
        """The move's time in the cycle: until in position (the next move starts then) [s]."""
        return self.found.in_position

    @property
    def settle(self) -> float:
        return self.found.in_position - self.found.duration


def loaded_robot(robot: Robot, wafer: WaferGrip, *, mass_factor: float = 1.0) -> Robot:
    """``robot`` with the wafer (its mass × ``mass_factor``) on the blade, combined with any payload it has."""
    from ..sim.sequence import _combined  # one combination rule, the sequence runner's

    w = wafer.payload(robot)
    if mass_factor != 1.0:
        w = w.model_copy(update={"mass": w.mass * mass_factor, "inertia": w.inertia * mass_factor})
    return robot.with_payload(_combined(robot.payload, w))


class MoveRunner:
    """Runs candidates of one move under a scenario's controller and judges them (the rules of the module)."""

    def __init__(self, scenario: Scenario, spec: ThroughputSpec, move: Move, *, workers: int | None = None):
        self.scenario, self.spec, self.move, self.workers = scenario, spec, move, workers
        robot = scenario.robot
        self.true = loaded_robot(robot, spec.wafer) if move.carrying else robot
        self.nominal = None
        if scenario.nominal is not None:
            nom = scenario.nominal
            self.nominal = loaded_robot(nom, spec.wafer) if move.carrying and scenario.mismatch.payload_known else nom
        rate = scenario.servo.servo_rate_hz
        self.rate = rate
        self.hold_n = hold_samples(spec.dwell, rate)
        tr = move.trajectory
        self.q_end = np.asarray(tr.sample(tr.duration).q, float)
        self.xy_end = _wafer_centre(robot, self.q_end)
        self.quanta = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])
        self.i_max = ServoController(scenario.servo, robot).arrays[1][:, G_IMAX].copy()

    def scenario_for(
        self,
        k: float,
        *,
        true: Robot | None = None,
        nominal: Robot | None = None,
        seed=None,
        mismatch=None,
        extra: float = 0.0,
    ) -> Scenario:
        """The run of candidate ``k`` (optionally with another true robot, nominal robot, seed or mismatch, and
        ``extra`` seconds beyond the settle window and the dwell)."""
        tr = time_scaled(self.move.trajectory, float(k))
        length = tr.duration + self.spec.settle_window + self.spec.dwell + extra + 2.0 / self.rate
        sc = self.scenario
        return Scenario(
            robot=self.true if true is None else true,
            trajectory=tr,
            servo=sc.servo,
            conditions=sc.conditions,
            mismatch=sc.mismatch if mismatch is None else mismatch,
            duration=length,
            seed=sc.seed if seed is None else seed,
            name=f"{sc.name}:{self.move.label}:k={k:.6g}",
            nominal=self.nominal if nominal is None else nominal,
        )

    def run(self, scales) -> list[Candidate]:
        scales = [float(k) for k in scales]
        results = simulate_many([self.scenario_for(k) for k in scales], workers=self.workers)
        return [self.judge(k, r) for k, r in zip(scales, results)]

    def judge(self, k: float, res, *, robot: Robot | None = None) -> Candidate:
        """The candidate of scale ``k`` from its run ``res`` (a result or a SimulationDiverged)."""
        spec, robot, k = self.spec, self.true if robot is None else robot, float(k)
        T = k * self.move.planned_duration
        if isinstance(res, SimulationDiverged):
            return Candidate(k, T, False, "diverged", math.nan, math.nan, math.inf, math.inf, math.nan, "")
        q = np.asarray(res.q)
        icmd = np.abs(np.asarray(res.current_cmd))
        current_ratio = float(np.max(icmd / self.i_max))
        saturated = any(ev.kind == "current_limit" for ev in res.events)
        dt = 1.0 / self.rate
        n_t = int(round(T * self.rate))
        n_w = int(math.floor((T + spec.settle_window) * self.rate + 1e-9))
        slip_ratio = 0.0
        if self.move.carrying:  # the wafer centre's acceleration: second differences of the true tool point
            xy_all = _wafer_centre(robot, q)
            a = np.linalg.norm(np.gradient(np.gradient(xy_all, dt, axis=0), dt, axis=0), axis=-1)
            az = np.gradient(np.asarray(res.qd)[:, 3], dt)
            lim = spec.wafer.max_acceleration(robot.gravity, az)
            slip_ratio = float(np.max(np.where(lim > 0, a / np.where(lim > 0, lim, 1.0), np.inf)))
            xy = xy_all[n_t:]
        else:
            xy = _wafer_centre(robot, q[n_t:])
        # the wafer centre against the move's end point, from the end of the move on
        e_plane = np.linalg.norm(xy - self.xy_end, axis=-1)
        e_z = np.abs(q[n_t:, 3] - self.q_end[3])
        inside = (e_plane <= spec.plane_tolerance) & (e_z <= spec.z_tolerance)
        found = first_in_position(inside, self.hold_n)
        entry_ok = found is not None and found[0] <= n_w - n_t
        in_pos = (n_t + found[1]) / self.rate if found is not None else math.nan
        width = self.hold_n + 1
        last = min(n_w - n_t, e_plane.size - width)
        held_p = _held(e_plane, width, last)
        held_z = _held(e_z, width, last)
        j_end = min(n_w, q.shape[0] - 1)
        worst = JOINT_NAMES[int(np.argmax(np.abs(q[j_end] - self.q_end) / self.quanta))]
        if saturated or current_ratio > spec.current_fraction < 1.0:
            reason = "current"
        elif slip_ratio > spec.slip_fraction:
            reason = "slip"
        elif not entry_ok:
            reason = "tolerance"
        else:
            reason = ""
        return Candidate(k, T, reason == "", reason, current_ratio, slip_ratio, held_p, held_z, in_pos, worst)


def _wafer_centre(robot: Robot, q) -> np.ndarray:
    """The tool point (the wafer centre) in the plane, (..., 2) [m]: ``joint_positions``' last point (NumPy, which
    on long series is several times faster here than the compiled ``forward_kinematics``' parallel driver)."""
    return joint_positions(robot, q)[..., 3, :]


def _held(err: np.ndarray, width: int, last: int) -> float:
    """The smallest, over windows of ``width`` samples starting at 0..last, of the largest error in the window."""
    if err.size < width:
        return float(np.max(err)) if err.size else math.inf
    win = np.lib.stride_tricks.sliding_window_view(err, width)
    return float(np.min(np.max(win[: max(last, 0) + 1], axis=1)))


def search_steps(runner: MoveRunner):
    """The search of ``runner``'s move as a generator: it yields the scales it wants run next and is sent back
    their candidates (so that a driver can run the rounds of many moves in one batch); it returns the
    :class:`MoveResult` (module docstring). Raises :class:`InfeasibleToleranceError` when no scale up to the widened
    slow end meets the tolerance, :class:`ThroughputError` when another rule fails there."""
    spec = runner.spec
    grid = np.geomspace(spec.scale_min, spec.scale_max, spec.coarse)
    ratio = grid[1] / grid[0]  # the scan's spacing, kept when it widens
    lo, hi = float(grid[0]), float(grid[-1])
    tried: list[Candidate] = list((yield list(grid)))
    rounds = 1
    for _ in range(spec.max_widen):
        if any(c.feasible for c in tried) and not _sorted(tried)[0].feasible:
            break
        steps = ratio ** np.arange(1, spec.widen + 1)
        if not any(c.feasible for c in tried):  # even the slowest fails: slower still, on the same spacing
            ext = list(hi * steps)
            hi = ext[-1]
        else:  # the fastest passes: faster still
            ext = list(lo / steps[::-1])
            lo = ext[0]
        tried += yield ext
        rounds += 1
    ordered = _sorted(tried)
    ok = [c for c in ordered if c.feasible]
    if not ok:
        raise _infeasible(runner, ordered)
    best = ok[0]
    faster = [c for c in ordered if c.scale < best.scale]
    if not faster:  # feasible down to the fastest scale tried: the bracket is open on the fast side
        return MoveResult(
            runner.move, best, (math.nan, best.scale), "none within the scales tried", tuple(tried), rounds
        )
    bad = faster[-1]
    while (best.scale - bad.scale) > spec.rel_tol * best.scale:
        new = yield list(np.linspace(bad.scale, best.scale, spec.refine + 2)[1:-1])
        tried += new
        rounds += 1
        pool = _sorted([bad, best] + list(new))
        best = [c for c in pool if c.feasible][0]
        bad = [c for c in pool if c.scale < best.scale][-1]
    return MoveResult(runner.move, best, (bad.scale, best.scale), bad.reason, tuple(tried), rounds)


def find_moves(runners, *, workers: int | None = None) -> tuple[list[MoveResult], int]:
    """Every runner's search, its rounds run together: each round's candidates of all moves in one batch
    (``simulate_many``). Returns the results in the runners' order and the number of runs."""
    gens = [search_steps(r) for r in runners]
    results: list[MoveResult | None] = [None] * len(gens)
    pending = {i: g.send(None) for i, g in enumerate(gens)}
    runs = 0
    while pending:
        jobs = [(i, k) for i, scales in pending.items() for k in scales]
        outs = simulate_many([runners[i].scenario_for(k) for i, k in jobs], workers=workers)
        runs += len(jobs)
        got: dict[int, list[Candidate]] = {i: [] for i in pending}
        for (i, k), res in zip(jobs, outs):
            got[i].append(runners[i].judge(k, res))
        nxt = {}
        for i, cands in got.items():
            try:
                nxt[i] = gens[i].send(cands)
            except StopIteration as stop:
                results[i] = stop.value
        pending = nxt
    return results, runs  # type: ignore[return-value]


def find_move(runner: MoveRunner) -> MoveResult:
    """The fastest feasible scale of one move (:func:`search_steps`, its rounds run one batch each)."""
    return find_moves([runner], workers=runner.workers)[0][0]


def _sorted(cands) -> list[Candidate]:
    return sorted(cands, key=lambda c: c.scale)


def _infeasible(runner: MoveRunner, ordered: list[Candidate]) -> Exception:
    spec, move = runner.spec, runner.move
    slow = ordered[-1]
    tol = [c for c in ordered if c.reason == "tolerance"]
    if slow.reason == "tolerance" and tol:
        best = min(tol, key=lambda c: max(c.plane_error / spec.plane_tolerance, c.z_error / spec.z_tolerance))
        plane = best.plane_error / spec.plane_tolerance >= best.z_error / spec.z_tolerance
        direction = "plane" if plane else "z"
        floor = best.plane_error if plane else best.z_error
        tolerance = spec.plane_tolerance if plane else spec.z_tolerance
        return InfeasibleToleranceError(
            f"move {move.label!r}: no duration meets the {direction} tolerance {tolerance * 1e6:.4g} µm within "
            f"the {spec.settle_window * 1e3:.4g} ms settle window held for {spec.dwell * 1e3:.4g} ms: the smallest "
            f"error held is {floor * 1e6:.4g} µm (at {best.scale:.3g}× the planned {move.planned_duration:.4g} s; "
            f"scales {ordered[0].scale:.3g}..{slow.scale:.3g}× tried), largest following error on the "
            f"{best.worst_joint} axis",
            move=move.label,
            direction=direction,
            axis=best.worst_joint,
            floor=floor,
            tolerance=tolerance,
        )
    return ThroughputError(
        f"move {move.label!r}: no duration up to {slow.scale:.3g}× the planned {move.planned_duration:.4g} s is "
        f"feasible; the slowest fails by {slow.reason} (peak current {slow.current_ratio:.3g}× its limit, slip "
        f"{slow.slip_ratio:.3g}× its limit)"
    )
