"""Runtime controllers with explicit state: the cascade, decoupling feedforward, computed torque."""

from .layout import ControllerKind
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
    "ControllerKind",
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
