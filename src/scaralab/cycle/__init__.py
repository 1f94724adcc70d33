"""Throughput: wafers per hour of a layout's transfer schedule, every move the shortest that still settles in
closed loop (``scaralab.throughput``; ``scaralab throughput``; ``docs/throughput.md``).

* :mod:`.spec`: :class:`ThroughputSpec`, the handoff tolerance, dwell, settle window, wafer and search settings;
* :mod:`.schedule`: the route through the layout's stations, checked;
* :mod:`.search`: one move's search over its time scale, candidates in batches through the compiled engine;
* :mod:`.study`: the cycle (:func:`throughput`), the controllers compared, the robustness over model error and
  payload;
* :mod:`.figures` and :mod:`.report`: the timeline and comparison figures, the report written whole or not at all.
"""

from .schedule import Schedule, default_schedule, parse_transfers, schedule_of
from .search import Candidate, Move, MoveResult, MoveRunner, find_move, find_moves, moves_of
from .spec import ThroughputSpec
from .study import (
    CONTROLLERS,
    ControllerComparison,
    Robustness,
    ThroughputResult,
    compare_controllers,
    controller_servo,
    robustness,
    throughput,
    tuned_controllers,
)

__all__ = [
    "ThroughputSpec",
    "Schedule",
    "schedule_of",
    "parse_transfers",
    "default_schedule",
    "Move",
    "Candidate",
    "MoveResult",
    "MoveRunner",
    "moves_of",
    "find_move",
    "find_moves",
    "ThroughputResult",
    "throughput",
    "CONTROLLERS",
    "controller_servo",
    "tuned_controllers",
    "ControllerComparison",
    "compare_controllers",
    "Robustness",
    "robustness",
]
