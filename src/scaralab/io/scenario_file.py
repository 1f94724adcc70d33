"""Scenario files (TOML/YAML): robot + controller + trajectory + conditions + duration + seed.

See the "Scenario files" section of ``docs/simulation.md`` for the format. Paths inside a scenario (a robot file)
are relative to the scenario file's folder.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..control.laws import LAWS
from ..control.servo import AxisOuterLoop, AxisPD, OuterLoops, ServoConfig
from ..errors import ConfigFileError, ParameterError, ScaralabError
from ..model.presets import paper_robot
from ..model.records import JOINT_NAMES, Payload, Robot
from ..sim.conditions import Conditions, Mismatch, nominal_robot
from ..sim.safety import Safety, check_safety
from ..sim.sequence import InPosition, SequenceScenario
from ..sim.simulate import Scenario
from ..trajectory import PlanningError, TimeLaw, WaferGrip, joint_move, plan_transfer, radial_move
from ..trajectory.joint import MAX_MOVE_TIME
from .robot_file import load_robot, read_table, require_drives
from .stations_file import load_stations

__all__ = [
    "load_scenario",
    "scenario_from_dict",
    "robot_of",
    "payload_of",
    "safety_of",
    "load_safety",
    "servo_table",
]

_TOP_KEYS = {
    "name",
    "duration",
    "seed",
    "robot",
    "payload",
    "trajectory",
    "servo",
    "conditions",
    "mismatch",
    "safety",
}
_SAFETY_KEYS = {"stop_all", "sto_time", "sto_axes", "quick_stop_time", *JOINT_NAMES}
_PRESETS = {"paper": paper_robot}


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    if not isinstance(table, dict):
        raise ParameterError([(where or "scenario", f"= {table!r}: must be a table of keys")])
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
    _check_keys(spec, {"preset", "file", "record"}, "robot")
    given = [k for k in ("preset", "file", "record") if k in spec]
    if len(given) != 1:
        raise ParameterError(
            [("robot", "give exactly one of 'preset' (e.g. \"paper\"), 'file' or 'record' (the robot's tables inline)")]
        )
    if "preset" in spec:
        name = spec["preset"]
        if not isinstance(name, str) or name not in _PRESETS:
            raise ParameterError([("robot.preset", f"= {name!r}: unknown preset (known: {', '.join(_PRESETS)})")])
        return _PRESETS[name]()
    if "record" in spec:
        try:
            return Robot.from_dict(spec["record"])
        except ParameterError as exc:
            raise ParameterError([(f"robot.record.{p}" if p else "robot.record", m) for p, m in exc.problems]) from None
    if not isinstance(spec["file"], str):
        raise ParameterError([("robot.file", f"= {spec['file']!r}: must be a file path")])
    return require_drives(load_robot(base / spec["file"]), base / spec["file"])


def payload_of(spec: dict[str, Any]) -> Payload:
    """The payload a scenario's ``[payload]`` table describes (wafer = diameter in mm, or mass/offset/inertia)."""
    if not isinstance(spec, dict):
        raise ParameterError([("payload", "must be a table (wafer, offset, mass, inertia)")])
    try:
        return _payload(spec)
    except ParameterError as exc:
        problems = [(p if p.startswith("payload") else f"payload.{p}" if p else "payload", m) for p, m in exc.problems]
        raise ParameterError(problems) from None


def robot_of(data: dict[str, Any], *, base: str | os.PathLike = ".") -> Robot:
    """The robot a scenario's ``[robot]`` table names (before the scenario's ``[payload]`` is applied)."""
    if "robot" not in data:
        raise ParameterError([("robot", "is required but missing")])
    return _robot(data["robot"], Path(base))


def _payload(spec: dict) -> Payload:
    _check_keys(spec, {"wafer", "offset", "mass", "inertia"}, "payload")
    if "wafer" in spec:
        if "inertia" in spec:
            raise ParameterError([("payload.inertia", "cannot be given with 'wafer' (a wafer's inertia is ½mr²)")])
        diameter = _finite(spec["wafer"], "payload.wafer")
        if not 0 < diameter <= 1000:  # beyond a metre the wafer's mass (∝ d²) overflows long before it means anything
            raise ParameterError([("payload.wafer", f"= {diameter!r} mm: must be a wafer diameter in (0, 1000] mm")])
        offset = _finite(spec.get("offset", 0.0), "payload.offset")
        mass = spec.get("mass")
        return Payload.wafer(
            diameter / 1000.0, offset=offset, mass=None if mass is None else _finite(mass, "payload.mass")
        )
    return Payload(**spec)


def _finite(v: Any, path: str, *, seconds: bool = False) -> float:
    """``v`` as a float, or a ParameterError naming ``path``: a finite number (not a string, not a boolean); with
    ``seconds``, a duration > 0."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (seconds and v <= 0):
        rule = "a finite number of seconds > 0" if seconds else "a finite number"
        raise ParameterError([(path, f"= {v!r}: must be {rule}")])
    return float(v)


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
    return _finite(spec.get(key), f"trajectory.{key}")


def _move_time(spec: dict) -> float | None:
    """``trajectory.move_time`` [s]: absent (the planner chooses) or a finite number > 0."""
    v = spec.get("move_time")
    return None if v is None else _finite(v, "trajectory.move_time", seconds=True)


#: the planners' names of their arguments → the keys of a scenario's [trajectory] table
_PLANNER_KEYS = {
    "r_start": "trajectory.r_start",
    "r_end": "trajectory.r_end",
    "z": "trajectory.z",
    "q_start": "trajectory.start",
    "q_end": "trajectory.end",
    "duration": "trajectory.move_time",
}
_PLANNER_NAME = re.compile(r"^(?:radial move: )?(\w+)(?=[ :])")
_PLANNER_ELEMENT = re.compile(r"^(q_start|q_end): (shoulder|elbow|wrist|z)(?= = )")


def _trajectory(spec: dict, robot: Robot):
    """The planned trajectory of a ``[trajectory]`` table; a planner's refusal names the table's key
    (``trajectory.r_start = -1.0 m: must be > 0``, not the planner's argument ``r_start``)."""
    try:
        return _plan(spec, robot)
    except PlanningError as exc:
        text = str(exc)
        element = _PLANNER_ELEMENT.match(text)  # "q_end: z = 2.5 m lies outside …" → "trajectory.end.3 = 2.5 m …"
        if element:
            key, axis = element.groups()
            text = f"{_PLANNER_KEYS[key]}.{JOINT_NAMES.index(axis)}{text[element.end() :]}"
        m = _PLANNER_NAME.match(text)
        if m and m.group(1) in _PLANNER_KEYS:
            text = _PLANNER_KEYS[m.group(1)] + text[m.end() :]
        raise ParameterError([("", text)]) from None


def _plan(spec: dict, robot: Robot):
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
            duration=_move_time(spec),
        )
    if kind == "fourier":  # an excitation for identification (docs/identification.md)
        from .excitation_file import fourier_of

        return fourier_of(spec, robot)
    if kind != "joint":
        kinds = '"joint", "radial", "sequence" or "fourier"'
        raise ParameterError([("trajectory.kind", f"= {kind!r}: must be {kinds}")])
    _check_keys(spec, {"kind", "start", "end", "angle_unit", "law", "move_time"}, "trajectory")
    unit = spec.get("angle_unit", "rad")
    if unit not in ("rad", "deg"):
        raise ParameterError([("trajectory.angle_unit", f'= {unit!r}: must be "rad" or "deg"')])
    scale = math.pi / 180.0 if unit == "deg" else 1.0

    def vec(key):
        v = spec.get(key)
        if not isinstance(v, list) or len(v) != 4:
            raise ParameterError([(f"trajectory.{key}", f"= {v!r}: must be a list of 4 numbers (θS, θE, θW, z)")])
        x = [_finite(e, f"trajectory.{key}.{i}") for i, e in enumerate(v)]
        return [x[0] * scale, x[1] * scale, x[2] * scale, x[3]]

    return joint_move(robot, vec("start"), vec("end"), law=_law(spec), duration=_move_time(spec))


_SEQUENCE_KEYS = {"kind", "stations", "sequence", "wafer", "mu", "vacuum_kpa", "pad_area_mm2", "stretch", "in_position"}


def _sequence(data: dict, robot: Robot, base: Path) -> dict:
    """``[trajectory] kind = "sequence"``: the stations file (relative to the scenario file) and the sequence, planned
    as ``scaralab plan`` plans it (same options and defaults); ``[trajectory.in_position]`` the waits' rule. Returns
    the :class:`SequenceScenario` fields ``plan`` and ``in_position``."""
    spec = data["trajectory"]
    if "nominal_knows_payload" in spec:
        raise ParameterError(
            [
                (
                    "trajectory.nominal_knows_payload",
                    "is not a known key: whether the controller's model knows the wafer is [mismatch] payload_known "
                    "(default true)",
                )
            ]
        )
    _check_keys(spec, _SEQUENCE_KEYS, "trajectory")
    if "payload" in data:
        msg = "cannot be given with a transfer sequence: the blade starts empty and picks [trajectory] wafer (mm)"
        raise ParameterError([("payload", msg)])
    for key in ("stations", "sequence"):
        if not isinstance(spec.get(key), str) or not spec[key].strip():
            what = "a stations file path (relative to this file)" if key == "stations" else 'steps, e.g. "pick foup1:5"'
            raise ParameterError([(f"trajectory.{key}", f"= {spec.get(key)!r}: must be {what}")])
    diameter = _finite(spec.get("wafer", 300.0), "trajectory.wafer")
    mu = _finite(spec.get("mu", 0.25), "trajectory.mu")
    vacuum = _finite(spec.get("vacuum_kpa", 0.0), "trajectory.vacuum_kpa")
    pad = _finite(spec.get("pad_area_mm2", 0.0), "trajectory.pad_area_mm2")
    if mu <= 0:
        raise ParameterError([("trajectory.mu", f"= {mu!r}: must be a friction coefficient > 0")])
    for key, value, what in (
        ("wafer", diameter, "a diameter in mm >= 0 (0: no wafer)"),
        ("vacuum_kpa", vacuum, ">= 0"),
        ("pad_area_mm2", pad, ">= 0"),
    ):
        if value < 0:
            raise ParameterError([(f"trajectory.{key}", f"= {value!r}: must be {what}")])
    stretch = spec.get("stretch", True)
    if not isinstance(stretch, bool):
        raise ParameterError([("trajectory.stretch", f"= {stretch!r}: must be true or false")])
    grip = (
        WaferGrip(diameter=diameter * 1e-3, friction=mu, vacuum_pressure=vacuum * 1e3, pad_area=pad * 1e-6)
        if diameter > 0
        else None
    )
    stations, options = load_stations(base / spec["stations"])
    try:
        plan = plan_transfer(robot, stations, spec["sequence"], wafer=grip, options=options, stretch=stretch)
    except PlanningError as exc:
        raise ParameterError([("trajectory.sequence", f"= {spec['sequence']!r}: {exc}")]) from None
    rule = _section(InPosition, spec.get("in_position", {}), "trajectory.in_position")
    return {"plan": plan, "in_position": rule}


_OUTER_KEYS = {
    "pd": {"kind", "natural_frequency", "damping", "integral"},
    "block": {"kind", "a", "b", "c", "d", "label"},
    "statespace": {"kind", "file", "a", "b", "c", "d", "dt", "inputs", "method", "prewarp_hz"},
    "hinf": {
        "kind",
        "bandwidth_hz",
        "peak_sensitivity",
        "roll_off_hz",
        "pose",
        "delay_samples",
        "method",
        "prewarp_hz",
        "weight_order",
        "complementary",
        "max_gamma",
    },
}


def _servo(spec: dict, *, nominal: Robot, base: Path, start, delay_samples: int) -> ServoConfig:
    """``[servo]``: ``law = "…"`` selects a registered control law; the tables it reads (``[servo.cascade.*]``,
    ``[servo.computed_torque.*]``, ``[servo.outer.*]``, or its own, e.g. ``[servo.dob.*]``) follow. A table for a
    law that is not selected is refused, as is the old key ``kind`` (named with its new form)."""
    spec = dict(spec)
    if "kind" in spec:
        raise ParameterError(
            [
                (
                    "servo.kind",
                    f"= {spec['kind']!r} is the old key of the control law: write law = {str(spec['kind']).lower()!r} "
                    f"(the laws: {', '.join(LAWS)})",
                )
            ]
        )
    name = spec.get("law", "independent")
    if not isinstance(name, str) or name not in LAWS:
        raise ParameterError([("servo.law", f"= {name!r}: no such control law (the laws: {', '.join(LAWS)})")])
    law = LAWS[name]
    own = {lw.params_key: lw for lw in LAWS.values() if lw.params_key}
    for table in ("computed_torque", "outer", *own):
        if table in spec and table not in law.tables:
            readers = [lw.name for lw in LAWS.values() if table in lw.tables]
            raise ParameterError(
                [
                    (
                        f"servo.{table}",
                        f"is a table of the law(s) {', '.join(readers)}, but law = {name!r} is selected (it reads "
                        f"{', '.join(law.tables)}; the laws: {', '.join(LAWS)})",
                    )
                ]
            )
    params = None
    if law.params_key and law.params_key in spec:
        params = _section(law.params_type, spec.pop(law.params_key), f"servo.{law.params_key}")
    outer = spec.pop("outer", None)
    config = _section(ServoConfig, spec, "servo")
    if params is not None:
        config = config.model_copy(update={"params": params})
    if outer is None:
        return config
    if not isinstance(outer, dict):
        raise ParameterError([("servo.outer", "must be a table of axes (shoulder, elbow, wrist, z)")])
    _check_keys(outer, {"shoulder", "elbow", "wrist", "z"}, "servo.outer")
    loops = {
        axis: _outer(
            axis,
            table,
            nominal=nominal,
            base=base,
            dt=config.servo_period,
            start=start,
            delay_samples=delay_samples,
            current_p=getattr(config.cascade, axis).current_p,
        )  # fmt: skip
        for axis, table in outer.items()
    }
    return config.model_copy(update={"outer": OuterLoops(**loops)})


def _outer(axis: str, t: dict, *, nominal: Robot, base: Path, dt: float, start, delay_samples: int,
           current_p: float | None = None):  # fmt: skip
    """One ``[servo.outer.<axis>]`` table → the compiled block (kind = "pd", "statespace", "hinf", or "block": the
    compiled block's own matrices at the servo period, taken as written — what :func:`servo_table` writes). An
    H∞ loop is designed on ``nominal``, the robot the controller holds (the true robot under the scenario's
    mismatch, drawn as :func:`scaralab.simulate` draws it), not on the true robot, with the current loop's lag of
    the scenario's current PI (``current_p``: τ_i = L/K_p)."""
    where = f"servo.outer.{axis}"
    if not isinstance(t, dict):
        raise ParameterError([(where, "must be a table with a 'kind'")])
    kind = t.get("kind")
    if kind not in _OUTER_KEYS:
        raise ParameterError([(f"{where}.kind", f"= {kind!r}: must be one of {', '.join(_OUTER_KEYS)}")])
    _check_keys(t, _OUTER_KEYS[kind], where)
    from ..synthesis import OuterLoopError, outer_loop, pd_outer_loop

    opts = {k: t[k] for k in ("method", "prewarp_hz") if k in t}
    try:
        if kind == "pd":
            pd = _section(AxisPD, {k: v for k, v in t.items() if k != "kind"}, where)
            return pd_outer_loop(pd, dt)
        if kind == "block":
            fields = {k: (tuple(tuple(r) for r in v) if k in ("a", "b") else tuple(v)) for k, v in t.items()
                      if k in ("a", "b", "c", "d")}  # fmt: skip
            return _section(AxisOuterLoop, {**fields, "dt": dt, "label": t.get("label", "statespace")}, where)
        if kind == "statespace":
            return outer_loop(
                _statespace(t, base, where), dt, inputs=t.get("inputs", "position"), label="statespace", **opts
            )
        from ..synthesis import design_hinf

        pose = t.get("pose", "start")
        q = start if pose == "start" else pose
        design = design_hinf(
            nominal,
            axis,
            bandwidth_hz=t.get("bandwidth_hz"),
            peak_sensitivity=t.get("peak_sensitivity", 2.0),
            roll_off_hz=t.get("roll_off_hz"),
            pose=q,
            dt=dt,
            delay_samples=t.get("delay_samples", delay_samples),
            weight_order=t.get("weight_order"),
            complementary=t.get("complementary", True),
            current_p=current_p,
            max_gamma=t.get("max_gamma"),
            analyse=False,
        )
        return outer_loop(design.controller, dt, label="hinf", **opts)
    except ParameterError as exc:
        raise ParameterError([(p if p.startswith(where) else f"{where}.{p}", m) for p, m in exc.problems]) from None
    except (OuterLoopError, ValueError, TypeError) as exc:
        text = str(exc)
        key = re.match(r"^(\w+) (?== )", text)  # "bandwidth_hz = -3.0 Hz: …" → servo.outer.<axis>.bandwidth_hz = …
        if key and key.group(1) in _OUTER_KEYS[kind]:
            raise ParameterError([(f"{where}.{key.group(1)}", text[key.end() :])]) from None
        raise ParameterError([(where, text)]) from None


def servo_table(config: ServoConfig) -> dict[str, Any]:
    """The ``[servo]`` table of ``config`` as plain data that :func:`load_scenario` reads back to an equal
    ServoConfig: ``law``, the scalar settings, and the tables the law reads (its own parameters under its key; the
    outer loops as ``kind = "block"`` tables of the compiled matrices). A setting that a file cannot express (a
    filter switched off, None, where the default has one) is refused by name."""
    law = config.control_law
    data = config.to_dict()
    data.pop("params", None)
    data.pop("outer", None)
    for name, field in ServoConfig.model_fields.items():
        if getattr(config, name) is None and field.default is not None:
            raise ValueError(
                f"servo.{name} = None cannot be written in a scenario file (its default is {field.default!r})"
            )
    for table in ("computed_torque",):
        if table not in law.tables:
            data.pop(table, None)
    if law.params_key and config.params is not None:
        data[law.params_key] = config.params.to_dict()
    if "outer" in law.tables:
        loops = {}
        for axis, loop in zip(JOINT_NAMES, config.outer.as_tuple()):
            if loop is not None:
                loops[axis] = {"kind": "block", "a": [list(r) for r in loop.a], "b": [list(r) for r in loop.b],
                               "c": list(loop.c), "d": list(loop.d), "label": loop.label}  # fmt: skip
        if loops:
            data["outer"] = loops
    return data


def _statespace(t: dict, base: Path, where: str):
    """A python-control system from a design file (``file``) or inline matrices ``a``, ``b``, ``c``, ``d``
    (continuous, or discrete with ``dt``)."""
    import control as ct

    if "file" in t:
        if any(k in t for k in ("a", "b", "c", "d", "dt")):
            raise ParameterError([(where, "give either 'file' or the matrices a, b, c, d, not both")])
        from .design_file import load_design

        return load_design(base / t["file"]).controller
    missing = [k for k in ("a", "b", "c", "d") if k not in t]
    if missing:
        raise ParameterError([(where, f"needs 'file' or the matrices a, b, c, d (missing: {', '.join(missing)})")])
    try:
        mats = [np.atleast_2d(np.asarray(t[k], dtype=float)) for k in ("a", "b", "c", "d")]
    except (TypeError, ValueError):
        raise ParameterError([(where, "a, b, c, d must be lists of numbers (rows of lists for matrices)")]) from None
    if "dt" in t:
        return ct.ss(*mats, float(t["dt"]))
    return ct.ss(*mats)


def _safety(spec: dict, robot: Robot) -> Safety:
    """The ``[safety]`` table: global keys and one ``[safety.<axis>]`` table per axis, where ``position_limits`` and
    ``velocity_limit`` may say "robot" (the robot file's joint limits)."""
    _check_keys(spec, _SAFETY_KEYS, "safety")
    data = dict(spec)
    for axis in JOINT_NAMES:
        if axis not in data:
            continue
        table = data[axis]
        if not isinstance(table, dict):
            raise ParameterError([(f"safety.{axis}", f"= {table!r}: must be a table of keys ([safety.{axis}])")])
        table = dict(table)
        limit = getattr(robot.limits, axis)
        for key, value in (("position_limits", list(limit.position)), ("velocity_limit", limit.velocity)):
            if isinstance(table.get(key), str):
                if table[key] != "robot":
                    raise ParameterError(
                        [(f"safety.{axis}.{key}", f'= {table[key]!r}: must be a number or "robot" (the joint limit)')]
                    )
                table[key] = value
        data[axis] = table
    safety = _section(Safety, data, "safety")
    check_safety(safety, robot)  # what needs the robot: its joint limits and motors
    return safety


def safety_of(spec: dict[str, Any], robot: Robot) -> Safety:
    """The :class:`~scaralab.sim.safety.Safety` a ``[safety]`` table describes, for ``robot`` (whose joint limits a
    "robot" value stands for)."""
    if not isinstance(spec, dict):
        raise ParameterError([("safety", f"= {spec!r}: must be a table of keys ([safety])")])
    return _safety(spec, robot)


def load_safety(path: str | os.PathLike, robot: Robot) -> Safety:
    """The ``[safety]`` table of a file (a scenario file, or a file with only that table), for ``robot``."""
    path = Path(path)
    data = read_table(path)
    if "safety" not in data:
        raise ConfigFileError(str(path), "safety: is required but missing (a [safety] table, see docs/safety.md)")
    try:
        return safety_of(data["safety"], robot)
    except ScaralabError as exc:
        raise ConfigFileError(str(path), str(exc)) from None


def _section(cls, spec: dict, name: str):
    if not isinstance(spec, dict):
        raise ParameterError([(name, f"= {spec!r}: must be a table of keys")])
    try:
        return cls(**spec)
    except ParameterError as exc:
        raise ParameterError([(f"{name}.{p}" if p else name, m) for p, m in exc.problems]) from None


def scenario_from_dict(data: dict[str, Any], *, base: str | os.PathLike = ".", robot: Robot | None = None) -> Scenario:
    """Build a :class:`~scaralab.sim.Scenario` from a plain dict (as read from a scenario file).

    ``robot``: the robot that ``data``'s ``[robot]`` and ``[payload]`` tables make, already built by a caller that
    builds many scenarios of one robot (the studio, on every gain change); None: built from the tables."""
    base = Path(base)
    _check_keys(data, _TOP_KEYS, "")
    for key in ("robot", "payload", "trajectory", "servo", "conditions", "mismatch", "safety"):
        if key in data and not isinstance(data[key], dict):
            raise ParameterError([(key, f"= {data[key]!r}: must be a table of keys ([{key}])")])
    for key in ("robot", "trajectory"):
        if key not in data:
            raise ParameterError([(key, "is required but missing")])
    if robot is None:
        robot = _robot(data["robot"], base)
        if "payload" in data:
            robot = robot.with_payload(payload_of(data["payload"]))  # its refusals name payload.<key>
    seq = _sequence(data, robot, base) if data["trajectory"].get("kind") == "sequence" else None
    traj = _trajectory(data["trajectory"], robot) if seq is None else seq["plan"].trajectory
    duration = data.get("duration")
    if duration is not None:
        duration = _finite(duration, "duration", seconds=True)
        if duration > MAX_MOVE_TIME:  # a run beyond a day: as the planners refuse a move beyond it
            raise ParameterError([("duration", f"= {duration!r}: must be <= {MAX_MOVE_TIME:g} s (a day)")])
    conditions = _section(Conditions, data.get("conditions", {}), "conditions")
    start = np.asarray(traj.sample(np.array([0.0])).q[0], float)
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError([("seed", f"= {seed!r}: must be an integer >= 0")])
    mismatch = _section(Mismatch, data.get("mismatch", {}), "mismatch")
    # the robot the controller holds, drawn as simulate() draws it (the seed's first draws): what an H∞ outer
    # loop of kind = "hinf" is designed on
    nominal = nominal_robot(robot, mismatch, np.random.default_rng(seed))
    servo = _servo(data.get("servo", {}), nominal=nominal, base=base, start=start,
                   delay_samples=conditions.delay_samples)  # fmt: skip
    return (Scenario if seq is None else SequenceScenario)(
        **({} if seq is None else seq),
        robot=robot,
        trajectory=traj,
        servo=servo,
        conditions=conditions,
        mismatch=mismatch,
        duration=None if duration is None else float(duration),
        seed=seed,
        name=str(data.get("name", "scenario")),
        spec=data,
        safety=_safety(data["safety"], robot) if "safety" in data else None,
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
