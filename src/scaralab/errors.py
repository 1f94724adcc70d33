"""Exception types shared by every layer of scaralab.

Each error names the quantity, the offending value and the rule or limit it broke, so a user never has to read a
traceback from deep inside NumPy or numba to learn what was wrong.
"""

from __future__ import annotations

from .field_units import with_units

__all__ = [
    "ScaralabError",
    "ParameterError",
    "ConfigFileError",
    "UnreachableError",
    "PoorlyExcitedError",
    "ThroughputError",
    "InfeasibleToleranceError",
    "ScheduleError",
]


class ScaralabError(Exception):
    """Base class of every error raised on purpose by scaralab."""


class ParameterError(ScaralabError, ValueError):
    """A parameter record (robot, link, limit, payload, ...) failed validation.

    ``problems`` holds one ``(path, message)`` pair per broken rule, e.g. ``("links.elbow.mass", "...")``.
    """

    def __init__(self, problems: list[tuple[str, str]]):
        self.problems = list(problems)
        lines = [_line(path, msg) for path, msg in self.problems]
        if len(lines) == 1:
            text = lines[0]
        else:
            text = f"{len(lines)} problems:\n  " + "\n  ".join(lines)
        super().__init__(text)


def _line(path: str, msg: str) -> str:
    """``links.elbow.mass = -1.0 kg: must be > 0`` (value messages, each value with its unit from
    :data:`scaralab.field_units.FIELD_UNITS`) or ``z_axis: is required but missing``."""
    msg = with_units(path, msg)
    if not path:
        return msg
    return f"{path} {msg}" if msg.startswith("= ") else f"{path}: {msg}"


class ConfigFileError(ScaralabError, ValueError):
    """A configuration file could not be read: bad syntax, unknown keys, wrong types or invalid values."""

    def __init__(self, path: str, message: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {with_units('', message)}")


class PoorlyExcitedError(ParameterError):
    """An identification whose log determines some parameters too poorly to trust them.

    ``relative_std`` maps each such parameter's name to its relative standard deviation; ``threshold`` is the
    largest one accepted.
    """

    def __init__(self, problems: list[tuple[str, str]], relative_std: dict[str, float], threshold: float):
        self.relative_std = dict(relative_std)
        self.threshold = float(threshold)
        super().__init__(problems)


class UnreachableError(ScaralabError, ValueError):
    """An inverse-kinematics target lies outside the workspace annulus of the arm.

    Attributes
    ----------
    distance : float
        Distance of the wrist centre from the shoulder axis demanded by the target [m].
    reach_min, reach_max : float
        Inner and outer radius of the annulus the wrist centre can reach [m].
    index : tuple[int, ...]
        Batch index of the first unreachable target (``()`` for a single target).
    """

    def __init__(self, distance: float, reach_min: float, reach_max: float, index: tuple[int, ...] = ()):
        self.distance = float(distance)
        self.reach_min = float(reach_min)
        self.reach_max = float(reach_max)
        self.index = tuple(index)
        where = f" (target at batch index {self.index})" if self.index else ""
        side = "beyond the outer reach" if distance > reach_max else "inside the inner dead zone"
        super().__init__(
            f"target unreachable{where}: wrist centre would be {self.distance:.6g} m from the shoulder axis, "
            f"{side}; reachable annulus is [{self.reach_min:.6g}, {self.reach_max:.6g}] m"
        )


class ThroughputError(ScaralabError, ValueError):
    """A throughput study (``scaralab.throughput``) could not find a move that meets its specification."""


class InfeasibleToleranceError(ThroughputError):
    """No duration of a move brings the wafer centre within the handoff tolerance: even the slowest move tried
    holds a larger error (``floor`` [m], in the ``direction`` "plane" or "z"; ``axis`` the joint with the largest
    following error there)."""

    def __init__(self, message: str, *, move: str, direction: str, axis: str, floor: float, tolerance: float):
        self.move, self.direction, self.axis = move, direction, axis
        self.floor, self.tolerance = float(floor), float(tolerance)
        super().__init__(message)


class ScheduleError(ScaralabError, ValueError):
    """A transfer schedule that cannot be carried out: a station it names is missing, no path joins two of its
    stations, or the wafer's route runs in a cycle."""
