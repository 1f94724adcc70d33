"""Runtime controllers with explicit state: the control laws (:mod:`scaralab.control.laws`: the cascade, the
decoupled cascade, computed torque, the disturbance observer), their shared blocks and the one-tick controller."""

from .laws import LAWS, ControlLaw, LawCapabilityMissing, get_law, law_names
from .laws.dob import AxisDob, DobGains
from .servo import (
    AxisCascadeGains,
    AxisOuterLoop,
    AxisPD,
    CascadeGains,
    Command,
    ComputedTorqueGains,
    ControllerState,
    Measurement,
    OuterLoops,
    Reference,
    ServoConfig,
    ServoController,
    Table2Reading,
    low_pass_alpha,
    table2_gains,
)

__all__ = [
    "LAWS",
    "ControlLaw",
    "LawCapabilityMissing",
    "get_law",
    "law_names",
    "AxisDob",
    "DobGains",
    "AxisCascadeGains",
    "AxisOuterLoop",
    "AxisPD",
    "CascadeGains",
    "Command",
    "ComputedTorqueGains",
    "ControllerState",
    "Measurement",
    "OuterLoops",
    "Reference",
    "ServoConfig",
    "ServoController",
    "Table2Reading",
    "low_pass_alpha",
    "table2_gains",
]
