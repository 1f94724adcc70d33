"""The paper's experiments, run on a robot: decoupled against non-decoupled servo control, fairly compared.

``reproduce(robot)`` runs them and returns a :class:`Reproduction` (data only); ``scaralab.report`` writes it to disk.
"""

from .paper import (
    CASCADES,
    CONTROLLERS,
    LAW_CONTROLLERS,
    PAPER_REPORTED,
    Feedforward,
    Move,
    Reproduction,
    ReproductionSpec,
    Run,
    ideal_conditions,
    paper_moves,
    realistic_conditions,
    reproduce,
)
from .studies import CONDITION_NAMES, ROBUST_DISTURBANCES, Study, StudyJob, default_studies

__all__ = [
    "CASCADES",
    "CONDITION_NAMES",
    "CONTROLLERS",
    "LAW_CONTROLLERS",
    "PAPER_REPORTED",
    "ROBUST_DISTURBANCES",
    "Feedforward",
    "Move",
    "Reproduction",
    "ReproductionSpec",
    "Run",
    "Study",
    "StudyJob",
    "default_studies",
    "ideal_conditions",
    "paper_moves",
    "realistic_conditions",
    "reproduce",
]
