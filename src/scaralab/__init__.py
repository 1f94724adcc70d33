"""scaralab: model, simulate, tune and verify the decoupling servo control of a direct-drive wafer-handling SCARA.

One import gives the robot model::

    import scaralab
    robot = scaralab.paper_robot()            # or scaralab.load_robot("my_robot.toml")
    M = scaralab.mass_matrix(robot, q)        # q = (θS, θE, θW[, z]) with any leading batch axes

and the rest of the toolkit: ``scaralab.trajectory`` (moves, stations, limits), ``scaralab.control`` (servo
laws), ``scaralab.simulate`` with ``scaralab.load_scenario`` (the simulator), ``scaralab.analysis`` (metrics).
"""

from . import analysis, control, trajectory  # subpackages, for scaralab.<name> access
from ._version import __version__
from .errors import ConfigFileError, ParameterError, ScaralabError, UnreachableError
from .io import load_robot, load_scenario, save_robot
from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all
from .sim import Scenario, SimulationResult, load_result, simulate

__all__ = [
    "__version__",
    "ConfigFileError",
    "ParameterError",
    "ScaralabError",
    "UnreachableError",
    "load_robot",
    "save_robot",
    "load_scenario",
    "Scenario",
    "SimulationResult",
    "load_result",
    "simulate",
    "analysis",
    "control",
    "trajectory",
    *_model_all,
]
