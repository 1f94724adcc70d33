"""Named poses and straight radial moves of the blade through the shoulder axis.

A radial move keeps the tool point on the line at angle α through the shoulder axis, with the blade heading φ held
equal to α (pointing out along the line), and the Z axis still. The path parameter is the tool radius r(t); its time
law is jerk-limited (S-curve or ruckig) or any other :class:`~scaralab.trajectory.TimeLaw`. Joint values come from
the closed-form inverse kinematics (with ``near=`` continuity), and the derivatives are exact:

    q̇ = J⁻¹ ẋ,   q̈ = J⁻¹ (ẍ − J̇ q̇),   x = (r cos α, r sin α, α).

q⃛ (used only for the jerk extrema) is a central difference of q̈.

Along such a line the wrist centre sits at signed distance d = r − R3 from the shoulder; the elbow angle follows
cos θE = (d² − R1² − R2²)/(2 R1 R2). The arm is singular where θE = ±π (folded, wrist over the shoulder: d = |R1 − R2|)
and θE = 0 (stretched: d = R1 + R2); a path that comes within ``singularity_margin`` of either is refused.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import UnreachableError
from ..model.kinematics import Elbow, inverse_kinematics, jacobian, jacobian_dot
from ..model.records import Robot
from .base import NDOF, Trajectory
from .joint import MAX_MOVE_TIME, PlanningError, finite_number
from .laws import Profile, SpeedSet, TimeLaw, optimal_profile

__all__ = [
    "folded_pose",
    "extended_pose",
    "radial_pose",
    "folded_radius",
    "RadialMove",
    "radial_move",
    "DEFAULT_FOLD_MARGIN",
    "DEFAULT_SINGULARITY_MARGIN",
]

#: How far the folded pose keeps the elbow from its position limit [rad].
DEFAULT_FOLD_MARGIN = 0.05
#: Smallest distance of θE from 0 and ±π a radial path may come to [rad].
DEFAULT_SINGULARITY_MARGIN = 0.02


def _elbow_angle_of_radius(robot: Robot, r):
    r1, r2, r3 = (link.length for link in robot.links.as_tuple())
    d = np.asarray(r, dtype=float) - r3
    c = (d * d - r1 * r1 - r2 * r2) / (2 * r1 * r2)
    return np.arccos(np.clip(c, -1.0, 1.0)), c


def folded_radius(robot: Robot, *, margin: float = DEFAULT_FOLD_MARGIN, elbow: Elbow = Elbow.POSITIVE) -> float:
    """Tool radius of the folded pose: elbow at (limit − margin), wrist centre on the line just beyond the shoulder."""
    lim = robot.limits.elbow.position
    te = (lim[1] if elbow is Elbow.POSITIVE else -lim[0]) - margin
    te = min(te, math.pi - margin)
    r1, r2, r3 = (link.length for link in robot.links.as_tuple())
    d = math.sqrt(max(r1 * r1 + r2 * r2 + 2 * r1 * r2 * math.cos(te), 0.0))
    return r3 + d


def radial_pose(
    robot: Robot, angle: float, radius: float, z: float, *, elbow: Elbow = Elbow.POSITIVE, near=None
) -> np.ndarray:
    """Joint vector with the tool point at ``radius`` on the line at ``angle`` [rad], blade heading = angle."""
    pose = np.array([radius * math.cos(angle), radius * math.sin(angle), angle, z])
    try:
        q = inverse_kinematics(robot, pose, elbow=elbow, near=near if near is not None else [angle, 0, 0, z])
    except UnreachableError as exc:
        raise PlanningError(
            f"tool radius {radius:.6g} m at {math.degrees(angle):.6g}° is unreachable "
            f"with the blade pointing along the line: {exc}"
        ) from None
    return q


def folded_pose(
    robot: Robot,
    angle: float = 0.0,
    z: float | None = None,
    *,
    margin: float = DEFAULT_FOLD_MARGIN,
    elbow: Elbow = Elbow.POSITIVE,
) -> np.ndarray:
    """The folded pose facing ``angle``: elbow at ±(limit − margin), wrist over the shoulder, blade along the line.

    ``z`` defaults to the bottom of the Z axis's position limits.
    """
    z = robot.limits.z.position[0] if z is None else z
    return radial_pose(robot, angle, folded_radius(robot, margin=margin, elbow=elbow), z, elbow=elbow)


def extended_pose(robot: Robot, angle: float = 0.0, z: float | None = None) -> np.ndarray:
    """q = (angle, 0, 0, z): the arm stretched straight along the line at ``angle`` (paper eq. 3 rotated)."""
    z = robot.limits.z.position[0] if z is None else z
    return np.array([angle, 0.0, 0.0, z])


class RadialMove(Trajectory):
    """Tool point on the line at ``angle`` from radius r0 to r1 following ``profile``; heading and z held."""

    __slots__ = ("_robot", "_angle", "_r0", "_r1", "_z", "_elbow", "_profile", "_q0", "_q1")

    def __init__(
        self,
        robot: Robot,
        angle: float,
        r0: float,
        r1: float,
        z: float,
        profile: Profile,
        *,
        elbow: Elbow = Elbow.POSITIVE,
        near=None,
        label: str = "radial move",
        carrying: bool = False,
        singularity_margin: float = DEFAULT_SINGULARITY_MARGIN,
    ):
        check_radial_path(robot, angle, r0, r1, margin=singularity_margin)
        super().__init__(profile.duration, label=label, kind="radial", carrying=carrying)
        q0 = radial_pose(robot, angle, r0, z, elbow=elbow, near=near)
        q1 = radial_pose(robot, angle, r1, z, elbow=elbow, near=q0)
        for name, val in (
            ("_robot", robot),
            ("_angle", float(angle)),
            ("_r0", float(r0)),
            ("_r1", float(r1)),
            ("_z", float(z)),
            ("_elbow", elbow),
            ("_profile", profile),
            ("_q0", q0),
            ("_q1", q1),
        ):
            if isinstance(val, np.ndarray):
                val.flags.writeable = False
            object.__setattr__(self, name, val)

    @property
    def angle(self) -> float:
        return self._angle

    @property
    def radii(self) -> tuple[float, float]:
        return (self._r0, self._r1)

    def path(self, t):
        """Tool radius r(t) and its derivatives ṙ, r̈, r⃛ along the line."""
        s, sd, sdd, sddd = self._profile.evaluate(t)
        dr = self._r1 - self._r0
        return self._r0 + dr * s, dr * sd, dr * sdd, dr * sddd

    def _joint_state(self, t):
        r, rd, rdd, _ = self.path(t)
        ca, sa = math.cos(self._angle), math.sin(self._angle)
        n = t.shape[0]
        pose = np.stack([r * ca, r * sa, np.full(n, self._angle), np.full(n, self._z)], -1)
        q = inverse_kinematics(self._robot, pose, elbow=self._elbow, near=self._q0, z_tol=1e-9)
        J = jacobian(self._robot, q[:, :3])
        xd = np.stack([rd * ca, rd * sa, np.zeros(n)], -1)
        xdd = np.stack([rdd * ca, rdd * sa, np.zeros(n)], -1)
        qd3 = np.linalg.solve(J, xd[..., None])[..., 0]
        Jd = jacobian_dot(self._robot, q[:, :3], qd3)
        qdd3 = np.linalg.solve(J, (xdd - np.einsum("tij,tj->ti", Jd, qd3))[..., None])[..., 0]
        qd = np.zeros((n, NDOF))
        qdd = np.zeros((n, NDOF))
        qd[:, :3] = qd3
        qdd[:, :3] = qdd3
        if self.duration > 0:
            q[t <= 0.0] = self._q0
            q[t >= self.duration] = self._q1
        return q, qd, qdd

    def _evaluate(self, t):
        q, qd, qdd = self._joint_state(t)
        h = max(1e-7, 1e-6 * self.duration)
        if self.duration > 0:
            tp = np.clip(t + h, 0.0, self.duration)
            tm = np.clip(t - h, 0.0, self.duration)
            _, _, a_p = self._joint_state(tp)
            _, _, a_m = self._joint_state(tm)
            qddd = (a_p - a_m) / np.where(tp - tm > 0, tp - tm, 1.0)[:, None]
        else:
            qddd = np.zeros_like(qdd)
        return q, qd, qdd, qddd


def check_radial_path(
    robot: Robot, angle: float, r0: float, r1: float, *, margin: float = DEFAULT_SINGULARITY_MARGIN
) -> None:
    """Raise :class:`PlanningError` if the radial path [r0, r1] is unreachable or passes near a singularity."""
    r1_, r2_, r3 = (link.length for link in robot.links.as_tuple())
    lo, hi = sorted((float(r0), float(r1)))
    deg = math.degrees(angle)
    d_lo, d_hi = lo - r3, hi - r3
    d_max = max(abs(d_lo), abs(d_hi))
    d_min = 0.0 if d_lo <= 0.0 <= d_hi else min(abs(d_lo), abs(d_hi))
    if d_max > r1_ + r2_ + 1e-12 or d_min < abs(r1_ - r2_) - 1e-12:
        raise PlanningError(
            f"radial path at {deg:.6g}° from r = {r0:.6g} m to {r1:.6g} m is unreachable with the blade along the "
            f"line: the wrist centre would be {d_min:.6g}..{d_max:.6g} m from the shoulder, reachable "
            f"[{abs(r1_ - r2_):.6g}, {r1_ + r2_:.6g}] m "
            f"(tool radius [{r3 + abs(r1_ - r2_):.6g}, {r3 + r1_ + r2_:.6g}] m)"
        )
    te_small, _ = _elbow_angle_of_radius(robot, r3 + d_max)  # stretched end: θE nearest 0
    te_big, _ = _elbow_angle_of_radius(robot, r3 + d_min)  # folded end: θE nearest π
    if te_small < margin:
        raise PlanningError(
            f"radial path at {deg:.6g}° from r = {r0:.6g} m to {r1:.6g} m comes within {te_small:.3g} rad of the "
            f"stretched singularity θE = 0 (at tool radius {r3 + r1_ + r2_:.6g} m); keep |θE| >= {margin:g} rad"
        )
    if te_big > math.pi - margin:
        raise PlanningError(
            f"radial path at {deg:.6g}° from r = {r0:.6g} m to {r1:.6g} m comes within {math.pi - te_big:.3g} rad of "
            f"the folded singularity θE = ±π (wrist over the shoulder near tool radius {r3:.6g} m); "
            f"keep |θE| <= π − {margin:g} rad"
        )


def radial_move(
    robot: Robot,
    angle: float,
    r_start: float,
    r_end: float,
    *,
    z: float,
    law: TimeLaw = TimeLaw.SCURVE,
    speed: SpeedSet | None = None,
    duration: float | None = None,
    elbow: Elbow = Elbow.POSITIVE,
    near=None,
    label: str = "radial move",
    carrying: bool = False,
    singularity_margin: float = DEFAULT_SINGULARITY_MARGIN,
) -> RadialMove:
    """Straight extend/retract of the blade along the line at ``angle`` [rad] from tool radius r_start to r_end [m].

    The time law of r(t) is the shortest of ``law`` under ``speed.linear_velocity / linear_acceleration /
    linear_jerk`` (or spans ``duration``). RUCKIG on the one path axis gives the same time as SCURVE and is
    evaluated through the closed-form double S. Joint-rate limits are not part of the path timing: check the plan
    with :func:`~scaralab.trajectory.check_limits` and stretch it if needed.
    """
    angle = finite_number("angle", angle, "rad")
    r_start = finite_number("r_start", r_start, "m", positive=True)
    r_end = finite_number("r_end", r_end, "m", positive=True)
    z = finite_number("z", z, "m")
    if duration is not None:
        duration = finite_number("duration", duration, "s", positive=True, maximum=MAX_MOVE_TIME)
    lo, hi = robot.limits.z.position
    if not (math.isfinite(z) and lo <= z <= hi):
        raise PlanningError(f"radial move: z = {z!r} m lies outside the Z axis's position limits [{lo:g}, {hi:g}] m")
    speed = SpeedSet.from_robot(robot) if speed is None else speed
    path_law = TimeLaw.SCURVE if law is TimeLaw.RUCKIG else law
    jerk = None if law is TimeLaw.TRAPEZOID else speed.linear_jerk
    prof = optimal_profile(path_law, r_end - r_start, speed.linear_velocity, speed.linear_acceleration, jerk)
    if duration is not None:
        prof = Profile(prof.shape, float(duration))
    return RadialMove(
        robot,
        angle,
        r_start,
        r_end,
        z,
        prof,
        elbow=elbow,
        near=near,
        label=label,
        carrying=carrying,
        singularity_margin=singularity_margin,
    )
