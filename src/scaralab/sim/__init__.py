"""The multi-rate simulator: scenarios, the engine, results."""

from .batch import iter_simulate, simulate_many
from .conditions import AxisDisturbance, Conditions, Disturbances, Mismatch, nominal_robot
from .outside import EnginePlant, OutsidePlant, PlantInput, PlantState, simulate_with_plant
from .result import Event, SimulationResult, load_result
from .safety import AxisSafety, FaultReaction, QuickStopEnd, Safety, drive_state_name
from .sequence import InPosition, InPositionTimeout, SequenceScenario, simulate_sequence
from .simulate import Engine, Scenario, SimulationDiverged, simulate

__all__ = [
    "AxisDisturbance",
    "Conditions",
    "Disturbances",
    "Mismatch",
    "nominal_robot",
    "Event",
    "SimulationResult",
    "load_result",
    "Engine",
    "Scenario",
    "SimulationDiverged",
    "simulate",
    "simulate_with_plant",
    "OutsidePlant",
    "EnginePlant",
    "PlantInput",
    "PlantState",
    "simulate_many",
    "iter_simulate",
    "AxisSafety",
    "Safety",
    "QuickStopEnd",
    "FaultReaction",
    "drive_state_name",
    "SequenceScenario",
    "InPosition",
    "InPositionTimeout",
    "simulate_sequence",
]
