"""Robot files in TOML or YAML (see ``docs/robot-file.md``).

A file holds one robot as nested tables::

    name = "my-robot"
    [links.shoulder]      # also [links.elbow], [links.wrist]
    length = 0.25         # m
    com = 0.073           # m, centroid from the proximal joint
    inertia = 0.065       # kg·m², centroidal, about the vertical axis
    mass = 6.32           # kg
    [z_axis]
    moving_mass = 25.0
    stroke = 0.35
    [limits.shoulder]     # also elbow, wrist, z
    position = [-3.3, 3.3]
    velocity = 6.0
    acceleration = 30.0
    effort = 60.0
    [payload]             # optional
    mass = 0.128
    offset = 0.25
    inertia = 0.00144

Unknown keys are errors; every value is SI. Drives are the ``[drives.<axis>]`` tables, or the top-level line
``drives = "sized"``: :func:`load_robot` then sizes them from the limits and inertias
(:func:`scaralab.model.size_drives`, ``docs/robot-file.md`` "Drive sizing").
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import tomli_w
import yaml

from .._files import atomic_write_text
from ..errors import ConfigFileError, ParameterError
from ..model.records import Robot
from ..model.sizing import size_drives

__all__ = ["load_robot", "save_robot", "read_table", "write_table", "require_drives", "SIZED"]

#: The value of a robot file's top-level ``drives`` key that asks for sized drives instead of ``[drives.<axis>]``.
SIZED = "sized"

_TOML = (".toml",)
_YAML = (".yaml", ".yml")


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (as TOML does), instead of keeping the last."""


def _unique_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            line = key_node.start_mark.line + 1
            raise yaml.constructor.ConstructorError(
                None, None, f"key {key!r} is given twice in one table (line {seen[key]} and line {line})",
                key_node.start_mark,
            )  # fmt: skip
        seen[key] = key_node.start_mark.line + 1
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)


def read_table(path: str | os.PathLike) -> dict[str, Any]:
    """Read a TOML or YAML file (by its extension) into a plain dict, with clear errors."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _TOML + _YAML:
        raise ConfigFileError(str(path), f"unknown file type {suffix!r}: use .toml, .yaml or .yml")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigFileError(str(path), "no such file") from None
    except IsADirectoryError:
        raise ConfigFileError(str(path), "cannot be read: it is a folder, not a file") from None
    except UnicodeDecodeError as exc:
        raise ConfigFileError(
            str(path), f"is not a text file: byte {exc.start} is not UTF-8 (a TOML or YAML file is UTF-8 text)"
        ) from None
    except OSError as exc:
        raise ConfigFileError(str(path), f"cannot be read: {exc.strerror}") from None
    if "\x00" in text:
        raise ConfigFileError(str(path), "is not a text file: it holds NUL bytes")
    try:
        data = tomllib.loads(text) if suffix in _TOML else yaml.load(text, Loader=_UniqueKeyLoader)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(str(path), f"invalid TOML: {exc}") from None
    except yaml.MarkedYAMLError as exc:
        where = f" at line {exc.problem_mark.line + 1}" if exc.problem_mark is not None else ""
        raise ConfigFileError(str(path), f"invalid YAML{where}: {exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigFileError(str(path), f"invalid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigFileError(str(path), f"must hold a table of keys at the top, not {type(data).__name__}")
    return data


def write_table(path: str | os.PathLike, data: dict[str, Any]) -> Path:
    """Write ``data`` as TOML or YAML (by extension), atomically: a failed write leaves any old file intact."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in _TOML:
        text = tomli_w.dumps(data)
    elif suffix in _YAML:
        text = yaml.safe_dump(data, sort_keys=False)
    else:
        raise ConfigFileError(str(path), f"unknown file type {suffix!r}: use .toml, .yaml or .yml")
    return atomic_write_text(path, text)


def load_robot(path: str | os.PathLike) -> Robot:
    """Read and validate a robot file (.toml, .yaml or .yml); with a top-level ``drives = "sized"`` the drives are
    sized from the robot's limits and inertias (:func:`scaralab.model.size_drives`, default rules)."""
    data = read_table(path)
    sized = isinstance(data.get("drives"), str)
    if sized:
        if data["drives"] != SIZED:
            raise ConfigFileError(
                str(path),
                f"drives = {data['drives']!r}: must be {SIZED!r} (sized from the limits) or the [drives.shoulder], "
                "[drives.elbow], [drives.wrist], [drives.z] tables",
            )
        data = {k: v for k, v in data.items() if k != "drives"}
    try:
        robot = Robot.from_dict(data)
        return size_drives(robot) if sized else robot
    except ParameterError as exc:
        raise ConfigFileError(str(path), str(exc)) from None


def require_drives(robot: Robot, path: str | os.PathLike) -> Robot:
    """``robot`` (read from the robot file ``path``) if it has drives, else a ParameterError (``robot.drives``)
    naming the file and the three ways to give it drives; a simulation needs them."""
    if robot.drives is None:
        raise ParameterError(
            [
                (
                    "robot.drives",
                    f"robot {robot.name!r} in {path} has no drives: a simulation needs each axis's motor, encoder and "
                    "friction. Add the [drives.shoulder], [drives.elbow], [drives.wrist], [drives.z] tables to "
                    f'{path}, or the top-level line drives = "{SIZED}" to size them from its limits, or write a copy '
                    f"with sized drives: scaralab size-drives {path} --out FILE",
                )
            ]
        )
    return robot


def save_robot(robot: Robot, path: str | os.PathLike) -> Path:
    """Write ``robot`` to ``path``; :func:`load_robot` reads back an equal record."""
    return write_table(path, robot.to_dict())
