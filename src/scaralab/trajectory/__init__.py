"""Trajectories: time laws, synchronised joint moves, radial Cartesian moves, wafer-transfer sequences.

A trajectory is an immutable value with ``duration``, ``sample(t)`` (scalar or array t, clamped outside
[0, duration]), ``sample_grid(dt)``, ``extrema()`` and labelled ``segments``.
"""

from .base import (Concatenation, Extrema, Hold, Segment, TimeScaled, Trajectory, TrajectorySample, concatenate,
                   grid_times, time_scaled)
from .joint import JointMove, PlanningError, RuckigMove, joint_move
from .laws import (DoubleSShape, Profile, QuinticShape, SpeedSet, TimeLaw, TrapezoidShape, optimal_profile,
                   shape_for)

__all__ = [
    "Concatenation", "Extrema", "Hold", "Segment", "TimeScaled", "Trajectory", "TrajectorySample", "concatenate",
    "grid_times", "time_scaled",
    "JointMove", "PlanningError", "RuckigMove", "joint_move",
    "DoubleSShape", "Profile", "QuinticShape", "SpeedSet", "TimeLaw", "TrapezoidShape", "optimal_profile",
    "shape_for",
]
