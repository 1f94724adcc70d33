"""Runtime controllers with explicit state: the cascade, decoupling feedforward, computed torque."""

from .layout import ControllerKind
from .servo import (
    AxisCascadeGains,
    AxisPD,
    CascadeGains,
    Command,
    ComputedTorqueGains,
    ControllerState,
    Measurement,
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
    "AxisPD",
    "CascadeGains",
    "Command",
    "ComputedTorqueGains",
    "ControllerState",
    "Measurement",
    "Reference",
    "ServoConfig",
    "ServoController",
    "Table2Reading",
    "low_pass_alpha",
    "table2_gains",
]
