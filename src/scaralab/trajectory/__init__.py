"""Trajectories: time laws, synchronised joint moves, radial Cartesian moves, wafer-transfer sequences.

A trajectory is an immutable value with ``duration``, ``sample(t)`` (scalar or array t, clamped outside
[0, duration]), ``sample_grid(dt)``, ``extrema()`` and labelled ``segments``.
"""

from .base import (
    Concatenation,
    Extrema,
    Hold,
    Segment,
    TimeScaled,
    Trajectory,
    TrajectorySample,
    concatenate,
    grid_times,
    time_scaled,
)
from .cartesian import (
    DEFAULT_FOLD_MARGIN,
    DEFAULT_SINGULARITY_MARGIN,
    RadialMove,
    check_radial_path,
    extended_pose,
    folded_pose,
    folded_radius,
    radial_move,
    radial_pose,
)
from .fourier import FourierTrajectory
from .joint import JointMove, PlanningError, RuckigMove, joint_move
from .laws import DoubleSShape, Profile, QuinticShape, SpeedSet, TimeLaw, TrapezoidShape, optimal_profile, shape_for
from .limits import (
    QUANTITIES,
    LimitReport,
    LimitViolation,
    WaferGrip,
    blade_acceleration,
    check_limits,
    stretch_to_limits,
)
from .stations import (
    Station,
    StationKind,
    StationMap,
    TransferOptions,
    TransferPlan,
    TransferStep,
    UnreachableStationError,
    parse_sequence,
    plan_transfer,
)

__all__ = [
    "Concatenation",
    "Extrema",
    "Hold",
    "Segment",
    "TimeScaled",
    "Trajectory",
    "TrajectorySample",
    "concatenate",
    "grid_times",
    "time_scaled",
    "DEFAULT_FOLD_MARGIN",
    "DEFAULT_SINGULARITY_MARGIN",
    "RadialMove",
    "check_radial_path",
    "extended_pose",
    "folded_pose",
    "folded_radius",
    "radial_move",
    "radial_pose",
    "FourierTrajectory",
    "JointMove",
    "PlanningError",
    "RuckigMove",
    "joint_move",
    "DoubleSShape",
    "Profile",
    "QuinticShape",
    "SpeedSet",
    "TimeLaw",
    "TrapezoidShape",
    "optimal_profile",
    "shape_for",
    "QUANTITIES",
    "LimitReport",
    "LimitViolation",
    "WaferGrip",
    "blade_acceleration",
    "check_limits",
    "stretch_to_limits",
    "Station",
    "StationKind",
    "StationMap",
    "TransferOptions",
    "TransferPlan",
    "TransferStep",
    "UnreachableStationError",
    "parse_sequence",
    "plan_transfer",
]
