"""Time laws: normalised 1-D profiles s(t) from 0 to 1 with exact derivatives, and their time-optimal timing.

Three shapes are closed form on the normalised time τ = t/T ∈ [0, 1]:

* :class:`QuinticShape` — s = 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and acceleration at both ends);
* :class:`TrapezoidShape` — constant acceleration, cruise, constant deceleration (velocity trapezoid; the jerk is
  a train of impulses and is reported as zero between them);
* :class:`DoubleSShape` — the 7-phase jerk-limited "double S" (jerk ±J, acceleration ±A, cruise V).

:func:`optimal_profile` gives the shortest profile of each shape for a distance under velocity, acceleration (and
jerk) bounds. A ruckig-planned (time-optimal, jerk-limited, multi-axis) move is in :mod:`.joint`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from ..model.records import JOINT_NAMES, Robot

__all__ = [
    "TimeLaw",
    "QuinticShape",
    "TrapezoidShape",
    "DoubleSShape",
    "Profile",
    "SpeedSet",
    "optimal_profile",
    "shape_for",
]


class TimeLaw(enum.Enum):
    """Time law of a move."""

    QUINTIC = "quintic"
    TRAPEZOID = "trapezoid"
    SCURVE = "scurve"  # closed-form 7-phase double S
    RUCKIG = "ruckig"  # ruckig's time-optimal jerk-limited state-to-state plan (offline, no waypoints)


@dataclass(frozen=True)
class QuinticShape:
    """s(τ) = 10τ³ − 15τ⁴ + 6τ⁵."""

    @property
    def peaks(self) -> tuple[float, float, float]:
        """max |s'|, |s''|, |s'''| on τ ∈ [0, 1]."""
        return (1.875, 10.0 / math.sqrt(3.0), 60.0)

    def evaluate(self, tau: np.ndarray):
        x = tau
        f = x**3 * (10 + x * (-15 + 6 * x))
        f1 = 30 * x**2 * (1 - x) ** 2
        f2 = 60 * x * (1 + x * (-3 + 2 * x))
        f3 = 60 * (1 + x * (-6 + 6 * x))
        return f, f1, f2, f3


@dataclass(frozen=True)
class TrapezoidShape:
    """Velocity trapezoid with acceleration time ``alpha`` (fraction of the move, 0 < alpha <= 1/2)."""

    alpha: float = 0.25

    def __post_init__(self):
        if not (0.0 < self.alpha <= 0.5):
            raise ValueError(f"alpha = {self.alpha!r}: must satisfy 0 < alpha <= 0.5")

    @property
    def peaks(self) -> tuple[float, float, float]:
        v = 1.0 / (1.0 - self.alpha)
        return (v, v / self.alpha, math.inf)

    def evaluate(self, tau: np.ndarray):
        return _symmetric(tau, self._half)

    def _half(self, x):
        al = self.alpha
        v = 1.0 / (1.0 - al)
        a = v / al
        acc = x < al
        f = np.where(acc, 0.5 * a * x**2, 0.5 * a * al**2 + v * (x - al))
        f1 = np.where(acc, a * x, v)
        f2 = np.where(acc, a, 0.0)
        return f, f1, f2, np.zeros_like(x)


@dataclass(frozen=True)
class DoubleSShape:
    """7-phase jerk-limited profile with jerk time ``tj`` and acceleration time ``ta`` (fractions of the move).

    0 < tj <= ta/2, ta <= 1/2; the cruise lasts 1 − 2·ta.
    """

    tj: float = 0.125
    ta: float = 0.25

    def __post_init__(self):
        if not (0.0 < self.tj <= 0.5 * self.ta + 1e-15 and 0.0 < self.ta <= 0.5 + 1e-15):
            raise ValueError(f"tj = {self.tj!r}, ta = {self.ta!r}: need 0 < tj <= ta/2 and ta <= 1/2")

    @property
    def _vaj(self):
        v = 1.0 / (1.0 - self.ta)
        a = v / (self.ta - self.tj)
        return v, a, a / self.tj

    @property
    def peaks(self) -> tuple[float, float, float]:
        return self._vaj

    def evaluate(self, tau: np.ndarray):
        return _symmetric(tau, self._half)

    def _half(self, x):
        v, a, j = self._vaj
        tj, ta = self.tj, self.ta
        v1, s1 = 0.5 * j * tj**2, j * tj**3 / 6.0
        d2 = ta - 2 * tj
        v2, s2 = v1 + a * d2, s1 + v1 * d2 + 0.5 * a * d2**2
        s3 = 0.5 * v * ta
        f = np.empty_like(x)
        f1 = np.empty_like(x)
        f2 = np.empty_like(x)
        f3 = np.empty_like(x)
        p1 = x < tj
        p2 = (~p1) & (x < ta - tj)
        # without a cruise (ta = ½, the half's end) the midpoint still belongs to the jerk phase: its jerk is −J on
        # both sides, not the cruise's 0
        p3 = (~p1) & (~p2) & ((x < ta) | (ta >= 0.5))
        p4 = ~(p1 | p2 | p3)
        u = x[p1]
        f[p1], f1[p1], f2[p1], f3[p1] = j * u**3 / 6, 0.5 * j * u**2, j * u, j
        u = x[p2] - tj
        f[p2], f1[p2], f2[p2], f3[p2] = s1 + v1 * u + 0.5 * a * u**2, v1 + a * u, a, 0.0
        u = x[p3] - (ta - tj)
        f[p3] = s2 + v2 * u + 0.5 * a * u**2 - j * u**3 / 6
        f1[p3], f2[p3], f3[p3] = v2 + a * u - 0.5 * j * u**2, a - j * u, -j
        u = x[p4] - ta
        f[p4], f1[p4], f2[p4], f3[p4] = s3 + v * u, v, 0.0, 0.0
        return f, f1, f2, f3


def _symmetric(tau, half):
    """Evaluate a profile symmetric about τ = 1/2 from its first half: s(τ) = 1 − s(1 − τ)."""
    tau = np.asarray(tau, dtype=float)
    first = tau <= 0.5
    x = np.where(first, tau, 1.0 - tau)
    f, f1, f2, f3 = half(x)
    f = np.where(first, f, 1.0 - f)
    f2 = np.where(first, f2, -f2)
    return f, f1, f2, f3


Shape = QuinticShape | TrapezoidShape | DoubleSShape


@dataclass(frozen=True)
class Profile:
    """A shape played over ``duration`` seconds: s(t) from 0 to 1 with ṡ, s̈, s⃛ in physical time."""

    shape: Shape
    duration: float

    def evaluate(self, t):
        T = self.duration
        t = np.asarray(t, dtype=float)
        if T <= 0:
            one = np.ones_like(t)
            return one, 0 * one, 0 * one, 0 * one
        f, f1, f2, f3 = self.shape.evaluate(np.clip(t / T, 0.0, 1.0))
        return f, f1 / T, f2 / T**2, f3 / T**3

    def required_duration(
        self, distance: float, velocity: float, acceleration: float, jerk: float | None = None
    ) -> float:
        """Shortest duration of this shape covering ``distance`` within the bounds."""
        return _shape_time(self.shape, abs(distance), velocity, acceleration, jerk)


def _shape_time(shape, d, v, a, j):
    if d == 0:
        return 0.0
    pv, pa, pj = shape.peaks
    T = max(d * pv / v, math.sqrt(d * pa / a))
    if j is not None and math.isfinite(pj):
        T = max(T, (d * pj / j) ** (1.0 / 3.0))
    return T


def optimal_profile(
    law: TimeLaw, distance: float, velocity: float, acceleration: float, jerk: float | None = None
) -> Profile:
    """The shortest profile of ``law`` (QUINTIC, TRAPEZOID or SCURVE) moving |distance| within the bounds."""
    d = abs(float(distance))
    if law is TimeLaw.QUINTIC:
        shape = QuinticShape()
        return Profile(shape, _shape_time(shape, d, velocity, acceleration, jerk))
    if law is TimeLaw.TRAPEZOID:
        if d == 0:
            return Profile(TrapezoidShape(0.5), 0.0)
        if d >= velocity**2 / acceleration:
            ta = velocity / acceleration
            T = d / velocity + ta
        else:
            ta = math.sqrt(d / acceleration)
            T = 2 * ta
        return Profile(TrapezoidShape(min(0.5, ta / T)), T)
    if law is TimeLaw.SCURVE:
        if jerk is None:
            raise ValueError("the S-curve time law needs a jerk limit")
        if d == 0:
            return Profile(DoubleSShape(0.25, 0.5), 0.0)
        v, a, j = velocity, acceleration, jerk
        # time to reach v from rest under a, j
        if v * j >= a * a:
            tj, ta = a / j, a / j + v / a
        else:
            tj = math.sqrt(v / j)
            ta = 2 * tj
        tv = d / v - ta
        if tv < 0:  # v is not reached
            tv = 0.0
            if d >= 2 * a**3 / j**2:
                tj = a / j
                ta = 0.5 * tj + math.sqrt(0.25 * tj * tj + d / a)
            else:
                tj = (d / (2 * j)) ** (1.0 / 3.0)
                ta = 2 * tj
        T = 2 * ta + tv
        return Profile(DoubleSShape(min(tj / T, 0.5 * ta / T), min(ta / T, 0.5)), T)
    raise ValueError(f"law = {law!r}: optimal_profile handles QUINTIC, TRAPEZOID and SCURVE")


def shape_for(law: TimeLaw):
    """A default shape of ``law`` (used when only a duration is given)."""
    return {
        TimeLaw.QUINTIC: QuinticShape(),
        TimeLaw.TRAPEZOID: TrapezoidShape(0.25),
        TimeLaw.SCURVE: DoubleSShape(0.125, 0.25),
    }[law]


@dataclass(frozen=True)
class SpeedSet:
    """Bounds a planner moves within: per-axis |q̇|, |q̈|, |q⃛| (4 each, SI) and the blade's straight-line bounds.

    ``linear_*`` bound the path speed, acceleration and jerk of radial (Cartesian) moves [m/s, m/s², m/s³].
    Use :meth:`from_robot` for a fraction of a robot's joint limits; loaded moves use a gentler set.
    """

    velocity: tuple[float, float, float, float]
    acceleration: tuple[float, float, float, float]
    jerk: tuple[float, float, float, float]
    linear_velocity: float = 1.0
    linear_acceleration: float = 5.0
    linear_jerk: float = 200.0
    name: str = "unloaded"

    def __post_init__(self):
        for field_name in ("velocity", "acceleration", "jerk"):
            vals = tuple(float(x) for x in getattr(self, field_name))
            if len(vals) != 4:
                raise ValueError(f"SpeedSet.{field_name}: needs 4 values (one per axis), got {len(vals)}")
            for name, x in zip(JOINT_NAMES, vals):
                if not (x > 0 and math.isfinite(x)):
                    raise ValueError(f"SpeedSet.{field_name}[{name}] = {x!r}: must be a finite number > 0")
            object.__setattr__(self, field_name, vals)
        for field_name in ("linear_velocity", "linear_acceleration", "linear_jerk"):
            x = getattr(self, field_name)
            if not (x > 0 and math.isfinite(x)):
                raise ValueError(f"SpeedSet.{field_name} = {x!r}: must be a finite number > 0")

    @classmethod
    def from_robot(
        cls,
        robot: Robot,
        *,
        velocity_scale: float = 1.0,
        acceleration_scale: float | None = None,
        jerk_time: float = 0.02,
        linear_velocity: float = 1.0,
        linear_acceleration: float = 5.0,
        linear_jerk: float | None = None,
        name: str = "unloaded",
    ) -> "SpeedSet":
        """A fraction of ``robot``'s joint limits; jerk = acceleration / ``jerk_time`` (the ramp time of q̈)."""
        acceleration_scale = velocity_scale if acceleration_scale is None else acceleration_scale
        lims = robot.limits.as_tuple()
        acc = tuple(acceleration_scale * lim.acceleration for lim in lims)
        return cls(
            velocity=tuple(velocity_scale * lim.velocity for lim in lims),
            acceleration=acc,
            jerk=tuple(a / jerk_time for a in acc),
            linear_velocity=linear_velocity,
            linear_acceleration=linear_acceleration,
            linear_jerk=linear_acceleration / jerk_time if linear_jerk is None else linear_jerk,
            name=name,
        )

    def scaled(self, factor: float) -> "SpeedSet":
        """The same set played ``factor`` times slower (velocity /k, acceleration /k², jerk /k³)."""
        k = float(factor)
        return SpeedSet(
            tuple(v / k for v in self.velocity),
            tuple(a / k**2 for a in self.acceleration),
            tuple(j / k**3 for j in self.jerk),
            self.linear_velocity / k,
            self.linear_acceleration / k**2,
            self.linear_jerk / k**3,
            self.name,
        )
