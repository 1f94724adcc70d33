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
    low_pass_alpha,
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
    "low_pass_alpha",
]
