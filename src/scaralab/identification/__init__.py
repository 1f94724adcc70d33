"""Identification of the robot's dynamics from drive logs: processing, base parameters, the identified robot.

See ``docs/identification.md``. The model is linear in its base parameters (:mod:`scaralab.model.regressor`).
"""

from .estimate import KEPT_NOMINAL, Identification, Validation, identified_robot, identify, validate
from .log import DriveLog, log_from_result, torque_constants
from .processing import Processed, process_log

__all__ = [
    "DriveLog",
    "log_from_result",
    "torque_constants",
    "Identification",
    "Validation",
    "identify",
    "identified_robot",
    "validate",
    "KEPT_NOMINAL",
    "Processed",
    "process_log",
]
