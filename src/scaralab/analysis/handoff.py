"""The handoff rule of a transfer move, read from a closed-loop run: is the wafer in position in time, within the
drive's current and the wafer's slip limit? (``scaralab.cycle`` searches moves with it; the reproduction's
``cycle_time`` study judges its fixed runs with it.)

A candidate of a move is the planned move played ``k`` times slower (``time_scaled``: q(t/k), q̇/k, q̈/k², q⃛/k³).
It is **feasible** when, simulated in closed loop (the scenario's controller, conditions, model mismatch and seed;
the wafer in the true plant on carrying moves):

* no current command reaches its drive's limit (no ``current_limit`` event), nor, with ``spec.current_fraction``
  below 1, that share of it;
* on carrying moves the wafer centre's horizontal acceleration (second differences of the true plant's tool point
  at the servo samples) stays within the slip limit μ (g + z̈ + Δp·A/m) (times ``spec.slip_fraction``), z̈ the
  difference of the true Z velocity;
* the wafer centre (the tool point of the true joint angles) comes within the handoff tolerance of the move's end
  point, in the plane and in z, no later than the end of the move plus the settle window, and stays inside for the
  dwell.

:class:`ThroughputSpec` holds the rule's figures (and those of the throughput search); :class:`MoveRunner` builds
a candidate's run and judges it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..control.layout import G_IMAX
from ..control.servo import ServoController
from ..errors import ParameterError
from ..model.kinematics import joint_positions
from ..model.records import JOINT_NAMES, Robot
from ..sim.batch import simulate_many
from ..sim.sequence import first_in_position, hold_samples, segment_phase
from ..sim.simulate import Scenario, SimulationDiverged
from ..trajectory.base import Trajectory, time_scaled
from ..trajectory.limits import WaferGrip

__all__ = ["ThroughputSpec", "Move", "Candidate", "MoveRunner", "moves_of", "loaded_robot"]


@dataclass(frozen=True)
class ThroughputSpec:
    """The specification of a throughput study (SI units).

    plane_tolerance, z_tolerance : the wafer centre's handoff tolerance [m] in the plane (distance of the tool
        point from its target) and in z
    dwell : how long it must stay inside [s]; settle_window : how long after the end of the move it may take to
        come inside [s]
    wafer : the wafer and its grip (mass, pad friction, vacuum): the payload of carrying moves and the slip limit
    current_fraction, slip_fraction : the share of the drive's current limit and of the slip limit a move may use
        (1: up to the limit; less leaves a margin for model error and payload, ``scaralab.cycle.robustness``)
    schedule : the transfers ``"A -> B -> C"`` (``scaralab.cycle.schedule``); "" : the layout's default route
    slot : the FOUP slot served
    scale_min, scale_max : the first scan's range of the time scale (1 = the planned move); coarse : scales in it;
        refine : scales per refining round; rel_tol : the bracket's final width relative to the scale found;
        widen, max_widen : scales added (on the scan's spacing) each time the scan holds no bracket, and how often
    """

    plane_tolerance: float = 50e-6
    z_tolerance: float = 20e-6
    dwell: float = 0.010
    settle_window: float = 0.050
    wafer: WaferGrip = field(default_factory=WaferGrip)
    current_fraction: float = 1.0
    slip_fraction: float = 1.0
    schedule: str = ""
    slot: int = 1
    scale_min: float = 0.3
    scale_max: float = 1.0
    coarse: int = 5
    refine: int = 7
    rel_tol: float = 5e-3
    widen: int = 3
    max_widen: int = 4

    def __post_init__(self):
        problems = []

        def need(name, ok, rule):
            v = getattr(self, name)
            if not ok(v):
                problems.append((name, f"= {v!r}: {rule}"))

        pos = lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v > 0  # noqa: E731
        nonneg = lambda v: isinstance(v, (int, float)) and math.isfinite(v) and v >= 0  # noqa: E731
        need("plane_tolerance", pos, "must be a finite length > 0 [m]")
        need("z_tolerance", pos, "must be a finite length > 0 [m]")
        need("dwell", nonneg, "must be a finite time >= 0 [s]")
        need("settle_window", nonneg, "must be a finite time >= 0 [s]")
        need("current_fraction", lambda v: pos(v) and v <= 1, "must be a number in (0, 1]")
        need("slip_fraction", lambda v: pos(v) and v <= 1, "must be a number in (0, 1]")
        need("scale_min", pos, "must be a finite number > 0")
        need("scale_max", lambda v: pos(v) and v > self.scale_min, "must be finite and > scale_min")
        need("coarse", lambda v: isinstance(v, int) and v >= 3, "must be a whole number >= 3")
        need("refine", lambda v: isinstance(v, int) and v >= 1, "must be a whole number >= 1")
        need("rel_tol", lambda v: pos(v) and v < 0.5, "must be a number in (0, 0.5)")
        need("max_widen", lambda v: isinstance(v, int) and v >= 0, "must be a whole number >= 0")
        need("widen", lambda v: isinstance(v, int) and v >= 1, "must be a whole number >= 1")
        need("slot", lambda v: isinstance(v, int) and v >= 1, "must be a whole number >= 1")
        if not isinstance(self.wafer, WaferGrip):
            problems.append(("wafer", f"= {self.wafer!r}: must be a WaferGrip"))
        if problems:
            raise ParameterError(problems)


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
