"""Limits checked on every plan, and time stretching until a plan fits.

Checked per segment on a dense time grid (default 1 ms, plus every segment boundary):

* joint position (lower/upper), |velocity|, |acceleration| against the robot's :class:`~scaralab.Limits`;
* joint torque/force through :func:`scaralab.inverse_dynamics` of the sampled plan (with the wafer as payload while
  it is carried);
* wafer slip while a wafer is carried: the horizontal acceleration of the wafer centre (the tool point),
  a = J_xy q̈ + J̇_xy q̇, must stay within μ (g + Δp·A/m) (friction μ, vacuum under-pressure Δp on pad area A).

Stretching a trajectory in time by k (q(t) → q(t/k)) divides velocities by k and accelerations by k²;
:func:`stretch_to_limits` grows k per piece of a sequence until every piece fits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.dynamics import inverse_dynamics
from ..model.kinematics import jacobian, jacobian_dot
from ..model.records import JOINT_NAMES, Payload, Robot
from .base import Concatenation, Trajectory, grid_times, time_scaled

__all__ = ["WaferGrip", "LimitViolation", "LimitReport", "check_limits", "stretch_to_limits", "QUANTITIES"]

#: The quantities a :class:`LimitReport` covers, in report order.
QUANTITIES = ("position", "velocity", "acceleration", "torque", "slip")


@dataclass(frozen=True)
class WaferGrip:
    """A wafer on the blade and how it is held.

    diameter [m]; mass [kg] (default: nominal for 200/300 mm, else from the area at 775 µm);
    friction μ between wafer and pads; vacuum_pressure Δp [Pa] below ambient on pad_area A [m²] (0: friction only).
    """

    diameter: float = 0.300
    mass: float | None = None
    friction: float = 0.25
    vacuum_pressure: float = 0.0
    pad_area: float = 0.0

    def __post_init__(self):
        for name in ("diameter", "friction"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"WaferGrip.{name} = {v!r}: must be a finite number > 0")
        for name in ("vacuum_pressure", "pad_area"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise ValueError(f"WaferGrip.{name} = {v!r}: must be a finite number >= 0")
        if self.mass is not None and not (self.mass > 0 and math.isfinite(self.mass)):
            raise ValueError(f"WaferGrip.mass = {self.mass!r}: must be a finite number > 0")

    def payload(self, robot: Robot) -> Payload:
        """The wafer as a payload centred on the tool point (R3 beyond the wrist axis)."""
        return Payload.wafer(self.diameter, offset=robot.links.wrist.length, mass=self.mass)

    def max_acceleration(self, gravity: float, vertical_acceleration=0.0):
        """Largest horizontal blade acceleration before the wafer slips: μ (g + a_z + Δp·A/m) [m/s²].

        ``vertical_acceleration`` a_z (up positive; scalar or array) changes the normal force: a blade accelerating
        downward at g would let the wafer float. The result is ≤ 0 where the wafer would leave the pads.
        """
        m = self.payload_mass
        return self.friction * (
            gravity + np.asarray(vertical_acceleration, float) + self.vacuum_pressure * self.pad_area / m
        )

    @property
    def payload_mass(self) -> float:
        return Payload.wafer(self.diameter, offset=0.0, mass=self.mass).mass


@dataclass(frozen=True)
class LimitViolation:
    """The worst excess of one limit on one axis within one segment."""

    segment: str
    time: float
    axis: str
    quantity: str
    value: float
    limit: float

    def __str__(self) -> str:
        return (
            f"{self.segment}: {self.axis} {self.quantity} = {self.value:.6g} exceeds the limit {self.limit:.6g} "
            f"at t = {self.time:.4f} s"
        )


@dataclass(frozen=True)
class LimitReport:
    """Outcome of :func:`check_limits`.

    utilisation : quantity → per-axis peak/limit (position: how far into the range, 1 = at a limit; slip: one
        value for the blade, 0 if no wafer was carried)
    violations : worst excess per (segment, quantity, axis)
    """

    utilisation: dict[str, tuple[float, ...]]
    violations: tuple[LimitViolation, ...]

    @property
    def ok(self) -> bool:
        return not self.violations

    def margin(self, quantity: str) -> float:
        """1 − the largest utilisation of ``quantity`` (negative when violated)."""
        return 1.0 - max(self.utilisation[quantity])


def _segment_times(traj: Trajectory, seg, dt: float) -> np.ndarray:
    t = seg.t_start + grid_times(max(seg.duration, 0.0), dt)
    t = np.clip(t, seg.t_start, seg.t_end)
    return np.unique(np.concatenate([t, [seg.t_start, seg.t_end]]))


def joint_limit_arrays(robot: Robot) -> tuple[np.ndarray, ...]:
    """(lower, upper, velocity, acceleration, effort) limits of the four axes, (4,) each."""
    rows = [(*lim.position, lim.velocity, lim.acceleration, lim.effort) for lim in robot.limits.as_tuple()]
    return tuple(np.array(column, float) for column in zip(*rows))


def check_limits(
    robot: Robot, traj: Trajectory, *, wafer: WaferGrip | None = None, dt: float = 1e-3, tol: float = 1e-9
) -> LimitReport:
    """Check ``traj`` against the robot's joint limits, torques and (for carrying segments) the wafer-slip limit."""
    lo, hi, vmax, amax, emax = joint_limit_arrays(robot)
    empty = robot.with_payload(None)
    loaded = empty.with_payload(wafer.payload(robot)) if wafer is not None else empty
    util = {q: np.zeros(4) for q in QUANTITIES[:4]}
    util["slip"] = np.zeros(1)
    viol: list[LimitViolation] = []
    centre, half = 0.5 * (hi + lo), 0.5 * (hi - lo)

    def worst(seg, name, axis, values, limit, t, excess):
        i = int(np.argmax(excess))
        lim_i = float(limit[i]) if np.ndim(limit) else float(limit)
        if excess[i] > tol * max(1.0, abs(lim_i)):
            viol.append(LimitViolation(seg.label, float(t[i]), axis, name, float(values[i]), lim_i))

    for seg in traj.segments:
        t = _segment_times(traj, seg, dt)
        s = traj.sample(t)
        carrying = seg.carrying and wafer is not None
        rob = loaded if carrying else empty
        tau = inverse_dynamics(rob, s.q, s.qd, s.qdd)
        util["position"] = np.maximum(util["position"], (np.abs(s.q - centre) / half).max(0))
        util["velocity"] = np.maximum(util["velocity"], (np.abs(s.qd) / vmax).max(0))
        util["acceleration"] = np.maximum(util["acceleration"], (np.abs(s.qdd) / amax).max(0))
        util["torque"] = np.maximum(util["torque"], (np.abs(tau) / emax).max(0))
        for i, jn in enumerate(JOINT_NAMES):
            below, above = lo[i] - s.q[:, i], s.q[:, i] - hi[i]
            worst(seg, "position", jn, s.q[:, i], lo[i], t, below)
            worst(seg, "position", jn, s.q[:, i], hi[i], t, above)
            worst(seg, "velocity", jn, s.qd[:, i], vmax[i], t, np.abs(s.qd[:, i]) - vmax[i])
            worst(seg, "acceleration", jn, s.qdd[:, i], amax[i], t, np.abs(s.qdd[:, i]) - amax[i])
            worst(seg, "torque", jn, tau[:, i], emax[i], t, np.abs(tau[:, i]) - emax[i])
        if carrying:
            a = blade_acceleration(robot, s.q, s.qd, s.qdd)
            an = np.hypot(a[:, 0], a[:, 1])
            # the Z axis' acceleration changes the normal force on the pads, hence the friction limit
            slip_lim = wafer.max_acceleration(robot.gravity, s.qdd[:, 3])
            ratio = np.where(slip_lim > 0, an / np.where(slip_lim > 0, slip_lim, 1.0), np.inf)
            util["slip"] = np.maximum(util["slip"], ratio.max())
            worst(seg, "slip", "blade", an, slip_lim, t, an - slip_lim)
    return LimitReport({k: tuple(float(x) for x in v) for k, v in util.items()}, tuple(viol))


def blade_acceleration(robot: Robot, q, qd, qdd) -> np.ndarray:
    """Horizontal acceleration (ẍ, ÿ) of the tool point: J_xy q̈ + J̇_xy q̇, (..., 2) [m/s²]."""
    q3, qd3, qdd3 = (np.asarray(a)[..., :3] for a in (q, qd, qdd))
    J = jacobian(robot, q3)[..., :2, :]
    Jd = jacobian_dot(robot, q3, qd3)[..., :2, :]
    return np.einsum("...ij,...j->...i", J, qdd3) + np.einsum("...ij,...j->...i", Jd, qd3)


def _stretch_one(robot, piece, wafer, dt, max_iter=40):
    k = 1.0
    rep = check_limits(robot, piece, wafer=wafer, dt=dt)
    for _ in range(max_iter):
        kinds = {v.quantity for v in rep.violations}
        if not kinds or kinds == {"position"}:
            break
        rv = max(rep.utilisation["velocity"])
        ra = max(max(rep.utilisation["acceleration"]), max(rep.utilisation["torque"]), rep.utilisation["slip"][0])
        step = max(rv, math.sqrt(ra), 1.0) * 1.0005
        k *= step
        rep = check_limits(robot, time_scaled(piece, k), wafer=wafer, dt=dt)
    return (piece if k == 1.0 else time_scaled(piece, k)), k


def stretch_to_limits(
    robot: Robot, traj: Trajectory, *, wafer: WaferGrip | None = None, dt: float = 1e-3
) -> tuple[Trajectory, LimitReport]:
    """Slow ``traj`` down until it meets velocity, acceleration, torque and slip limits.

    Each piece of a concatenated sequence is stretched by its own factor (only the pieces that need it get slower).
    Position violations cannot be cured by time and stay in the returned report.
    """
    if isinstance(traj, Concatenation):
        out = Concatenation([_stretch_one(robot, p, wafer, dt)[0] for p in traj.pieces])
    else:
        out = _stretch_one(robot, traj, wafer, dt)[0]
    return out, check_limits(robot, out, wafer=wafer, dt=dt)
