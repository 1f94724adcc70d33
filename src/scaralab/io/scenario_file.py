"""Scenario files (TOML/YAML): robot + controller + trajectory + conditions + duration + seed.

See the "Scenario files" section of ``docs/simulation.md`` for the format. Paths inside a scenario (a robot file)
are relative to the scenario file's folder.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from ..control.layout import ControllerKind
from ..control.servo import ServoConfig
from ..errors import ConfigFileError, ParameterError, ScaralabError
from ..model.presets import paper_robot
from ..model.records import Payload, Robot
from ..sim.conditions import Conditions, Mismatch
from ..sim.simulate import Scenario
from ..trajectory import TimeLaw, joint_move, radial_move
from .robot_file import load_robot, read_table

__all__ = ["load_scenario", "scenario_from_dict"]

_TOP_KEYS = {"name", "duration", "seed", "robot", "payload", "trajectory", "servo", "conditions", "mismatch"}
_PRESETS = {"paper": paper_robot}


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ParameterError(
            [
                (
                    f"{where}.{unknown[0]}" if where else unknown[0],
                    f"is not a known key (known: {', '.join(sorted(allowed))})",
                )
            ]
        )


def _robot(spec: dict, base: Path) -> Robot:
    _check_keys(spec, {"preset", "file"}, "robot")
    if ("preset" in spec) == ("file" in spec):
        raise ParameterError([("robot", "give exactly one of 'preset' (e.g. \"paper\") or 'file'")])
    if "preset" in spec:
        name = spec["preset"]
        if name not in _PRESETS:
            raise ParameterError([("robot.preset", f"= {name!r}: unknown preset (known: {', '.join(_PRESETS)})")])
        return _PRESETS[name]()
    return load_robot(base / spec["file"])


def _payload(spec: dict) -> Payload:
    _check_keys(spec, {"wafer", "offset", "mass", "inertia"}, "payload")
    if "wafer" in spec:
        if "inertia" in spec:
            raise ParameterError([("payload.inertia", "cannot be given with 'wafer' (a wafer's inertia is ½mr²)")])
        return Payload.wafer(
            float(spec["wafer"]) / 1000.0, offset=float(spec.get("offset", 0.0)), mass=spec.get("mass")
        )
    return Payload(**spec)


def _member(enum_cls, value, path: str):
    """The member of ``enum_cls`` named ``value`` (any letter case), or a ParameterError listing the names."""
    try:
        return enum_cls[str(value).upper()]
    except KeyError:
        names = ", ".join(m.name.lower() for m in enum_cls)
        raise ParameterError([(path, f"= {value!r}: must be one of {names}")]) from None


def _law(spec: dict):
    return _member(TimeLaw, spec.get("law", "quintic"), "trajectory.law")


def _number(spec: dict, key: str) -> float:
    v = spec.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ParameterError([(f"trajectory.{key}", f"= {v!r}: must be a finite number")])
    return float(v)


def _trajectory(spec: dict, robot: Robot):
    kind = spec.get("kind", "joint")
    if kind == "radial":
        _check_keys(spec, {"kind", "angle_deg", "r_start", "r_end", "z", "law", "move_time"}, "trajectory")
        return radial_move(
            robot,
            math.radians(_number(spec, "angle_deg")),
            _number(spec, "r_start"),
            _number(spec, "r_end"),
            z=_number(spec, "z"),
            law=_law(spec),
            duration=spec.get("move_time"),
        )
    if kind != "joint":
        raise ParameterError([("trajectory.kind", f'= {kind!r}: must be "joint" or "radial"')])
    _check_keys(spec, {"kind", "start", "end", "angle_unit", "law", "move_time"}, "trajectory")
    unit = spec.get("angle_unit", "rad")
    if unit not in ("rad", "deg"):
        raise ParameterError([("trajectory.angle_unit", f'= {unit!r}: must be "rad" or "deg"')])
    scale = math.pi / 180.0 if unit == "deg" else 1.0

    def vec(key):
        v = spec.get(key)
        if not isinstance(v, list) or len(v) != 4:
            raise ParameterError([(f"trajectory.{key}", f"= {v!r}: must be a list of 4 numbers (θS, θE, θW, z)")])
        return [float(v[0]) * scale, float(v[1]) * scale, float(v[2]) * scale, float(v[3])]

    return joint_move(robot, vec("start"), vec("end"), law=_law(spec), duration=spec.get("move_time"))


def _servo(spec: dict) -> ServoConfig:
    spec = dict(spec)
    if isinstance(spec.get("kind"), str):
        spec["kind"] = _member(ControllerKind, spec["kind"], "servo.kind")
    return _section(ServoConfig, spec, "servo")


def _section(cls, spec: dict, name: str):
    try:
        return cls(**spec)
    except ParameterError as exc:
        raise ParameterError([(f"{name}.{p}" if p else name, m) for p, m in exc.problems]) from None


def scenario_from_dict(data: dict[str, Any], *, base: str | os.PathLike = ".") -> Scenario:
    """Build a :class:`~scaralab.sim.Scenario` from a plain dict (as read from a scenario file)."""
    base = Path(base)
    _check_keys(data, _TOP_KEYS, "")
    for key in ("robot", "trajectory"):
        if key not in data:
            raise ParameterError([(key, "is required but missing")])
    robot = _robot(data["robot"], base)
    if "payload" in data:
        robot = robot.with_payload(_payload(data["payload"]))
    traj = _trajectory(data["trajectory"], robot)
    duration = data.get("duration")
    if duration is not None and not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ParameterError([("duration", f"= {duration!r}: must be a finite number of seconds > 0")])
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or seed < 0:
        raise ParameterError([("seed", f"= {seed!r}: must be an integer >= 0")])
    return Scenario(
        robot=robot,
        trajectory=traj,
        servo=_servo(data.get("servo", {})),
        conditions=_section(Conditions, data.get("conditions", {}), "conditions"),
        mismatch=_section(Mismatch, data.get("mismatch", {}), "mismatch"),
        duration=None if duration is None else float(duration),
        seed=seed,
        name=str(data.get("name", "scenario")),
        spec=data,
    )


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file (.toml, .yaml or .yml)."""
    path = Path(path)
    data = read_table(path)
    try:
        return scenario_from_dict(data, base=path.parent)
    except ConfigFileError:
        raise
    except ScaralabError as exc:
        raise ConfigFileError(str(path), str(exc)) from None
