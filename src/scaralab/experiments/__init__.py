"""The paper's experiments, run on a robot: decoupled against non-decoupled servo control, fairly compared.

``reproduce(robot)`` runs them and returns a :class:`Reproduction` (data only); ``scaralab.report`` writes it to disk.
"""

from .paper import (
    CONDITION_NAMES,
    CONTROLLERS,
    LAW_CONTROLLERS,
    PAPER_REPORTED,
    ROBUST_DISTURBANCES,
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

__all__ = [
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
    "ideal_conditions",
    "paper_moves",
    "realistic_conditions",
    "reproduce",
]
