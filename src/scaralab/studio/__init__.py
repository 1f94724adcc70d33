"""``scaralab studio``: the tuning workbench in the browser (docs/studio.md).

Layers: :mod:`.model` (the session, the tuning, the fields and their parsing, the scenario file written),
:mod:`.engine` (the loops at the pose, the simulated move, its Monte-Carlo envelope and the disturbance steps),
:mod:`.views` (JSON and Plotly figures), :mod:`.app` (the requests, apart from HTTP), :mod:`.server` (the standard
library's HTTP server on 127.0.0.1). The page (``static/``) draws with the Plotly.js that the ``plotly`` package
bundles: nothing is fetched from the network.
"""

from .app import Studio
from .engine import DisturbanceView, EnvelopeView, LoopView, MoveView, Workbench
from .model import (
    DEFAULT_SCENARIO,
    Session,
    Tuning,
    apply_inputs,
    default_session,
    fields_of,
    initial_tuning,
    save_tuning,
    scenario_data,
    scenario_of,
    session_from_file,
)
from .server import HOST, StudioServer, start

__all__ = [
    "Studio",
    "StudioServer",
    "start",
    "HOST",
    "Workbench",
    "LoopView",
    "MoveView",
    "EnvelopeView",
    "DisturbanceView",
    "DEFAULT_SCENARIO",
    "Session",
    "Tuning",
    "apply_inputs",
    "default_session",
    "fields_of",
    "initial_tuning",
    "save_tuning",
    "scenario_data",
    "scenario_of",
    "session_from_file",
]
