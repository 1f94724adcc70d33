"""Synchronised 4-axis joint moves: all axes start and finish together."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ScaralabError
from ..model.records import JOINT_NAMES, Robot
from .base import NDOF, Trajectory
from .laws import Profile, SpeedSet, TimeLaw, optimal_profile, shape_for

__all__ = ["JointMove", "RuckigMove", "joint_move", "PlanningError"]


class PlanningError(ScaralabError, ValueError):
    """A move could not be planned (bad input, unreachable pose, singular path, a planner refusing)."""


def _as_q(q, name: str) -> np.ndarray:
    arr = np.array(q, dtype=float)
    if arr.shape != (NDOF,):
        raise PlanningError(f"{name} = {q!r}: must be 4 joint values (θS, θE, θW, z), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PlanningError(f"{name} = {arr.tolist()!r}: must be finite")
    arr.flags.writeable = False
    return arr


class JointMove(Trajectory):
    """q(t) = q_start + (q_end − q_start)·s(t) with one shared profile s: a straight line in joint space."""

    __slots__ = ("_q0", "_dq", "_profile")

    def __init__(
        self,
        q_start,
        q_end,
        profile: Profile,
        *,
        label: str = "joint move",
        carrying: bool = False,
        kind: str = "joint",
    ):
        super().__init__(profile.duration, label=label, kind=kind, carrying=carrying)
        q0 = _as_q(q_start, "q_start")
        dq = _as_q(q_end, "q_end") - q0
        dq.flags.writeable = False
        object.__setattr__(self, "_q0", q0)
        object.__setattr__(self, "_dq", dq)
        object.__setattr__(self, "_profile", profile)

    @property
    def profile(self) -> Profile:
        return self._profile

    def _evaluate(self, t):
        s, sd, sdd, sddd = self._profile.evaluate(t)
        dq = self._dq
        q = self._q0 + s[:, None] * dq
        if self.duration > 0:
            # exact end point: s(T) = 1 in floating point may leave 1 ulp
            q[t >= self.duration] = self._q0 + dq
        return q, sd[:, None] * dq, sdd[:, None] * dq, sddd[:, None] * dq


class RuckigMove(Trajectory):
    """A ruckig time-optimal jerk-limited state-to-state move from rest to rest, evaluated exactly.

    The plan is calculated offline once (``ruckig.Ruckig(dofs).calculate``, time synchronisation, no intermediate
    waypoints); its piecewise-constant-jerk phases are copied out, so the value holds no ruckig object.
    """

    __slots__ = ("_tk", "_pk", "_vk", "_ak", "_jk", "_q1")

    def __init__(
        self,
        q_start,
        q_end,
        speed: SpeedSet,
        *,
        duration: float | None = None,
        label: str = "joint move",
        carrying: bool = False,
        kind: str = "joint",
    ):
        from ruckig import InputParameter, Result, Ruckig, Synchronization
        from ruckig import Trajectory as RTrajectory

        q0 = _as_q(q_start, "q_start")
        q1 = _as_q(q_end, "q_end")
        inp = InputParameter(NDOF)
        inp.current_position = q0.tolist()
        inp.current_velocity = [0.0] * NDOF
        inp.current_acceleration = [0.0] * NDOF
        inp.target_position = q1.tolist()
        inp.target_velocity = [0.0] * NDOF
        inp.target_acceleration = [0.0] * NDOF
        inp.max_velocity = list(speed.velocity)
        inp.max_acceleration = list(speed.acceleration)
        inp.max_jerk = list(speed.jerk)
        inp.synchronization = Synchronization.Time
        if duration is not None:
            inp.minimum_duration = float(duration)
        traj = RTrajectory(NDOF)
        res = Ruckig(NDOF).calculate(inp, traj)
        if res not in (Result.Working, Result.Finished):
            raise PlanningError(f"ruckig could not plan {q0.tolist()} -> {q1.tolist()}: {res}")
        tk = np.zeros((NDOF, 8))
        pk = np.zeros((NDOF, 8))
        vk = np.zeros((NDOF, 8))
        ak = np.zeros((NDOF, 8))
        jk = np.zeros((NDOF, 8))
        for i, prof in enumerate(traj.profiles[0]):
            if prof.brake.duration > 0 or prof.accel.duration > 0:
                raise PlanningError("ruckig returned a brake/accel pre-trajectory, unexpected for a rest-to-rest move")
            tk[i, 1:] = np.cumsum(prof.t)
            pk[i], vk[i], ak[i] = prof.p, prof.v, prof.a
            jk[i, :7] = prof.j
        for a in (tk, pk, vk, ak, jk, q1):
            a.flags.writeable = False
        super().__init__(float(traj.duration), label=label, kind=kind, carrying=carrying)
        for name, val in (("_tk", tk), ("_pk", pk), ("_vk", vk), ("_ak", ak), ("_jk", jk), ("_q1", q1)):
            object.__setattr__(self, name, val)

    def _evaluate(self, t):
        n = t.shape[0]
        out = [np.empty((n, NDOF)) for _ in range(4)]
        for i in range(NDOF):
            k = np.clip(np.searchsorted(self._tk[i], t, side="right") - 1, 0, 7)
            u = t - self._tk[i, k]
            p, v, a, j = self._pk[i, k], self._vk[i, k], self._ak[i, k], self._jk[i, k]
            out[0][:, i] = p + u * (v + u * (a / 2 + u * j / 6))
            out[1][:, i] = v + u * (a + u * j / 2)
            out[2][:, i] = a + u * j
            out[3][:, i] = j
        if self.duration > 0:
            end = t >= self.duration
            out[0][end] = self._q1
        return tuple(out)


#: the longest move a trajectory accepts [s]: no wafer-handling move lasts a day, and beyond ~1e100 s the time
#: law's powers of the duration overflow (tests/test_fuzz_loaders.py found a move_time of 5.6e102 s)
MAX_MOVE_TIME = 86400.0


def finite_number(
    name: str,
    value,
    unit: str = "",
    *,
    minimum: float | None = None,
    positive: bool = False,
    maximum: float | None = None,
) -> float:
    """``value`` as a float, or a :class:`PlanningError` naming ``name``: a finite real number (not a string, not a
    boolean), ≥ ``minimum`` or (``positive``) > 0, and ≤ ``maximum``."""
    u = f" {unit}" if unit else ""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PlanningError(f"{name} = {value!r}{u}: must be a finite number, not a {type(value).__name__}")
    v = float(value)
    if not math.isfinite(v):
        raise PlanningError(f"{name} = {v!r}{u}: must be a finite number")
    if positive and v <= 0:
        raise PlanningError(f"{name} = {v!r}{u}: must be > 0")
    if minimum is not None and v < minimum:
        raise PlanningError(f"{name} = {v!r}{u}: must be >= {minimum:g}")
    if maximum is not None and v > maximum:
        raise PlanningError(f"{name} = {v!r}{u}: must be <= {maximum:g}{u}")
    return v


def _check_positions(robot: Robot, q: np.ndarray, name: str) -> None:
    for i, (jn, lim) in enumerate(zip(JOINT_NAMES, robot.limits.as_tuple())):
        lo, hi = lim.position
        if not (lo - 1e-12 <= q[i] <= hi + 1e-12):
            hint = ""
            if i < 3 and abs(q[i]) > 2 * math.pi:
                hint = (
                    f" (|{jn}| > 2π rad: degrees where radians are expected? In a scenario file give "
                    'angle_unit = "deg"; in Python convert with numpy.radians)'
                )
            raise PlanningError(
                f"{name}: {jn} = {q[i]:.6g} lies outside its position limits [{lo:g}, {hi:g}] rad{hint}"
                if i < 3
                else f"{name}: {jn} = {q[i]:.6g} lies outside its position limits [{lo:g}, {hi:g}] m"
            )


def joint_move(
    robot: Robot,
    q_start,
    q_end,
    *,
    law: TimeLaw = TimeLaw.SCURVE,
    duration: float | None = None,
    speed: SpeedSet | None = None,
    label: str = "joint move",
    carrying: bool = False,
    kind: str = "joint",
) -> Trajectory:
    """A synchronised rest-to-rest move of all four axes from ``q_start`` to ``q_end``.

    With ``duration=None`` the slowest axis under ``speed`` (default: the robot's velocity and acceleration
    limits, jerk = acceleration / 20 ms) sets the time; every other axis follows the same normalised profile, so all
    start and finish together. With a ``duration`` the slowest axis's shape is played over that time (shorter than
    the minimum violates the bounds, which :func:`~scaralab.trajectory.check_limits` reports).

    End points outside the robot's joint position limits raise :class:`PlanningError`.
    """
    if not isinstance(law, TimeLaw):
        raise PlanningError(f"law = {law!r}: must be a TimeLaw member ({', '.join(m.name for m in TimeLaw)})")
    q0 = _as_q(q_start, "q_start")
    q1 = _as_q(q_end, "q_end")
    _check_positions(robot, q0, "q_start")
    _check_positions(robot, q1, "q_end")
    if duration is not None:
        duration = finite_number("duration", duration, "s", minimum=0.0, maximum=MAX_MOVE_TIME)
    speed = SpeedSet.from_robot(robot) if speed is None else speed
    dq = q1 - q0
    if law is TimeLaw.RUCKIG:
        if not np.any(dq):
            return JointMove(
                q0, q1, Profile(shape_for(TimeLaw.QUINTIC), duration or 0.0), label=label, carrying=carrying, kind=kind
            )
        return RuckigMove(q0, q1, speed, duration=duration, label=label, carrying=carrying, kind=kind)
    jerk_of = (lambda i: speed.jerk[i]) if law is not TimeLaw.TRAPEZOID else (lambda i: None)
    profiles = [optimal_profile(law, dq[i], speed.velocity[i], speed.acceleration[i], jerk_of(i)) for i in range(NDOF)]
    slowest = max(range(NDOF), key=lambda i: profiles[i].duration)
    shape = profiles[slowest].shape
    if profiles[slowest].duration == 0:
        shape = shape_for(law)
    base = Profile(shape, 1.0)
    t_min = max(
        base.required_duration(dq[i], speed.velocity[i], speed.acceleration[i], jerk_of(i)) for i in range(NDOF)
    )
    return JointMove(
        q0,
        q1,
        Profile(shape, t_min if duration is None else float(duration)),
        label=label,
        carrying=carrying,
        kind=kind,
    )
