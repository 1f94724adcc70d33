"""The studies of the reproduction, one module each behind one interface (:class:`Study`, :mod:`.base`).

:func:`default_studies` is the list the reproduction runs unless given another, in report order. A new study is a
module with a :class:`Study` subclass and an entry in that list — or an object passed to
``scaralab.experiments.reproduce(robot, studies=(*default_studies(), MyStudy()))``.
"""

from .base import Comparison, Spread, Study, StudyJob, comparison_entry
from .conditions import CONDITION_NAMES, ConditionsResult, ConditionsStudy
from .cycle_time import CycleTimeResult, CycleTimeStudy
from .filter import FilterResult, FilterStudy
from .model_error import ModelErrorResult, ModelErrorStudy
from .robustness import ROBUST_DISTURBANCES, RobustnessResult, RobustnessStudy
from .units import UnitsResult, UnitsStudy

__all__ = [
    "CONDITION_NAMES",
    "ROBUST_DISTURBANCES",
    "Comparison",
    "ConditionsResult",
    "ConditionsStudy",
    "CycleTimeResult",
    "CycleTimeStudy",
    "FilterResult",
    "FilterStudy",
    "ModelErrorResult",
    "ModelErrorStudy",
    "RobustnessResult",
    "RobustnessStudy",
    "Spread",
    "Study",
    "StudyJob",
    "UnitsResult",
    "UnitsStudy",
    "comparison_entry",
    "default_studies",
]


def default_studies() -> tuple[Study, ...]:
    """The shipped studies, in report order: model error, the feedforward filter, one condition at a time, the
    robustness of the H∞ outer loop, the controllers in cycle time, and (in the appendix) the units of Table 2."""
    return (ModelErrorStudy(), FilterStudy(), ConditionsStudy(), RobustnessStudy(), CycleTimeStudy(), UnitsStudy())
