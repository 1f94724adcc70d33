"""scaralab: model, simulate, tune and verify the decoupling servo control of a direct-drive wafer-handling SCARA.

One import gives the robot model::

    import scaralab
    robot = scaralab.paper_robot()            # or scaralab.load_robot("my_robot.toml")
    M = scaralab.mass_matrix(robot, q)        # q = (θS, θE, θW[, z]) with any leading batch axes

and the rest of the toolkit: ``scaralab.trajectory`` (moves, stations, limits), ``scaralab.control`` (servo
laws), ``scaralab.synthesis`` (gains from specs), ``scaralab.simulate`` with ``scaralab.load_scenario`` (the
simulator), ``scaralab.analysis`` (metrics), ``scaralab.experiments`` (the paper's experiments),
``scaralab.report`` (the reproduction's report), ``scaralab.sweep`` with ``scaralab.sweeps`` (Monte-Carlo and
grid sweeps), ``scaralab.tune`` with ``scaralab.tuning`` (gains tuned to a specification at every pose and payload),
``scaralab.throughput`` with ``scaralab.cycle`` (wafers per hour: the fastest transfer that settles in closed loop)
and ``scaralab.viz`` (figures).
"""

from . import analysis, control, trajectory  # subpackages, for scaralab.<name> access
from ._version import __version__
from .errors import ConfigFileError, ParameterError, ScaralabError, UnreachableError
from .io import load_robot, load_scenario, save_mjcf, save_robot, save_urdf, to_mjcf, to_urdf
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
    "to_urdf",
    "to_mjcf",
    "save_urdf",
    "save_mjcf",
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


# Subpackages loaded on first use (``scaralab.experiments`` …): they bring matplotlib and python-control, which a
# plain ``import scaralab`` (and the CLI's start) need not pay for.
_LAZY = ("cycle", "experiments", "report", "synthesis", "sweeps", "tuning", "viz")


#: Functions of the lazy subpackages reachable as ``scaralab.<name>``.
_LAZY_FUNCTIONS = {
    "loop_analysis": "analysis",
    "measure_frf": "analysis",
    "design_hinf": "synthesis",
    "sweep": "sweeps",
    "tune": "tuning",
    "throughput": "cycle",
}


def __getattr__(name: str):
    import importlib

    if name in _LAZY:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _LAZY_FUNCTIONS:
        return getattr(importlib.import_module(f"{__name__}.{_LAZY_FUNCTIONS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
