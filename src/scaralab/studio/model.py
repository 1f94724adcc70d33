"""The studio's state, apart from any server or page: a session (the scenario being tuned), the tuning (the law's
parameters, the pose and the payload), the fields the page shows, and the parsing of what is typed into them.

A :class:`Session` is the scenario file's data as read (``Scenario.spec``) with its folder; a :class:`Tuning` is what
the page changes. :func:`scenario_data` joins the two into the data of a scenario file — the file
:func:`save_tuning` writes and :func:`scaralab.io.load_scenario` reads back — and :func:`scenario_of` builds the
:class:`~scaralab.sim.Scenario` from that same data, so what the page analyses and simulates is what the saved file
runs (``tests/test_studio.py``).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._files import atomic_write_text
from ..control.servo import ServoConfig
from ..errors import ParameterError, ScaralabError
from ..io.robot_file import read_table
from ..io.scenario_file import scenario_from_dict, servo_table
from ..model.records import JOINT_NAMES, Payload
from ..sim.simulate import Scenario

__all__ = [
    "DEFAULT_SCENARIO",
    "Field",
    "Session",
    "Tuning",
    "Applied",
    "session_from_file",
    "default_session",
    "initial_tuning",
    "fields_of",
    "apply_inputs",
    "scenario_data",
    "scenario_of",
    "save_tuning",
    "POSE_KEYS",
]

#: The scenario the studio opens without a file: the paper's experiment (Section V, Fig. 15), the shoulder 0 → 180°
#: in 1.5 s with elbow and wrist held, the independent cascade at Table 2's gains with velocity feedforward
#: (examples/scenarios/shoulder_180_independent.toml).
DEFAULT_SCENARIO: Mapping[str, Any] = {
    "name": "shoulder-180-independent",
    "duration": 3.0,
    "seed": 1,
    "robot": {"preset": "paper"},
    "trajectory": {
        "kind": "joint",
        "start": [0.0, 0.0, 0.0, 0.1],
        "end": [180.0, 0.0, 0.0, 0.1],
        "angle_unit": "deg",
        "law": "quintic",
        "move_time": 1.5,
    },
    "servo": {
        "law": "independent",
        "cascade": {axis: {"velocity_feedforward": 1.0} for axis in JOINT_NAMES},
    },
    "conditions": {"friction": True, "ideal_sensors": False, "delay_samples": 0},
}

#: Units of the law parameters the page shows, per table and field (the rotary axes'; Z reads m for rad and kg
#: for kg·m²). The gains' units are those of ``scaralab.control.servo`` (its module docstring's table).
UNITS: Mapping[str, Mapping[str, str]] = {
    "cascade": {
        "position_p": "1/s",
        "position_i": "1/s²",
        "position_d": "s",
        "derivative_filter": "s",
        "speed_p": "A·s/rad",
        "speed_i": "A/rad",
        "current_p": "V/A",
        "current_i": "V/(A·s)",
        "velocity_feedforward": "–",
        "acceleration_feedforward": "A·s²/rad",
        "speed_schedule_inertia": "kg·m²",
    },
    "computed_torque": {"natural_frequency": "rad/s", "damping": "–", "integral": "1/s³"},
    "dob": {"nominal_inertia": "kg·m²", "cutoff_hz": "Hz", "order": "–"},
}

#: The fields of a law that reads only the current-loop gains of the cascade table (computed torque).
_CURRENT_ONLY = ("current_p", "current_i")

#: The keys of the pose and payload fields.
POSE_KEYS = ("pose.elbow_deg", "pose.wrist_deg", "payload.mass", "payload.offset")

#: Inertia per kg of a payload given by mass alone: the 300 mm wafer's thin disc, ½·m·(0.15 m)² (the tuner's rule).
_DISC_INERTIA_PER_KG = 0.5 * 0.150**2


@dataclasses.dataclass(frozen=True)
class Session:
    """The scenario being tuned: its file data as read (``data``), the folder its relative paths start from, and
    the path it came from (None: the built-in :data:`DEFAULT_SCENARIO`)."""

    data: Mapping[str, Any]
    base: Path
    source: Path | None = None

    @property
    def name(self) -> str:
        return str(self.data.get("name", "scenario"))


@dataclasses.dataclass(frozen=True)
class Tuning:
    """What the page changes: the servo configuration, the pose of the loop analysis (elbow, wrist [deg]) and the
    payload (mass [kg], offset from the wrist axis [m], inertia [kg·m²])."""

    servo: ServoConfig
    elbow_deg: float
    wrist_deg: float
    payload_mass: float
    payload_offset: float
    payload_inertia: float

    @property
    def payload(self) -> Payload:
        return Payload(mass=self.payload_mass, offset=self.payload_offset, inertia=self.payload_inertia)


@dataclasses.dataclass(frozen=True)
class Field:
    """One field of the page: ``key`` (``table.axis.name``, or one of :data:`POSE_KEYS`), its label and unit, its
    value (None: unset, where the field may be left empty) and the axis it belongs to (None: pose and payload)."""

    key: str
    label: str
    unit: str
    value: float | None
    axis: str | None
    optional: bool = False
    integer: bool = False

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Applied:
    """The result of :func:`apply_inputs`: the new tuning (every field that parsed and validated applied, every
    other left as it was) and the reason per refused field key."""

    tuning: Tuning
    errors: Mapping[str, str]


def session_from_file(path: str | os.PathLike) -> Session:
    """A session on the scenario file ``path`` (validated by building its scenario once)."""
    path = Path(path)
    data = read_table(path)
    session = Session(data=data, base=path.resolve().parent, source=path.resolve())
    scenario_from_dict(copy.deepcopy(dict(data)), base=session.base)  # refuse a bad file now, naming the key
    return session


def default_session() -> Session:
    """A session on :data:`DEFAULT_SCENARIO`."""
    return Session(data=copy.deepcopy(dict(DEFAULT_SCENARIO)), base=Path.cwd())


def initial_tuning(session: Session) -> Tuning:
    """The tuning the session's scenario starts with: its servo, its payload, and the pose of the move's start."""
    sc = scenario_from_dict(copy.deepcopy(dict(session.data)), base=session.base)
    q0 = sc.trajectory.sample([0.0]).q[0]
    p = sc.robot.payload
    return Tuning(
        servo=sc.servo,
        elbow_deg=round(math.degrees(float(q0[1])), 9),
        wrist_deg=round(math.degrees(float(q0[2])), 9),
        payload_mass=p.mass,
        payload_offset=p.offset,
        payload_inertia=p.inertia,
    )


def _tables(config: ServoConfig) -> list[tuple[str, Any]]:
    """(table key, per-axis record holder) of the tables the selected law reads, in the page's order."""
    law = config.control_law
    out: list[tuple[str, Any]] = [("cascade", config.cascade)]
    if "computed_torque" in law.tables:
        out.append(("computed_torque", config.computed_torque))
    if law.params_key:
        out.append((law.params_key, config.params if config.params is not None else law.params_type()))
    return out


def _numeric(annotation) -> tuple[bool, bool, bool]:
    """(a number, optional, an integer) for a field annotation."""
    text = str(annotation)
    integer = annotation is int
    numeric = annotation in (float, int) or text in ("float | None", "int | None", "typing.Optional[float]")
    return numeric, "None" in text, integer


def _unit(table: str, name: str, axis: str) -> str:
    u = UNITS.get(table, {}).get(name, "")
    if axis == "z":
        u = u.replace("kg·m²", "kg").replace("rad", "m")
    return u


def fields_of(tuning: Tuning) -> list[Field]:
    """The page's fields for ``tuning``: per axis the numeric parameters of the tables its law reads (computed
    torque reads only the current-loop gains of the cascade table), then the pose and the payload."""
    law = tuning.servo.control_law
    out: list[Field] = []
    for table, holder in _tables(tuning.servo):
        for axis, record in zip(JOINT_NAMES, holder.as_tuple()):
            for name, info in type(record).model_fields.items():
                numeric, optional, integer = _numeric(info.annotation)
                current_only = table == "cascade" and "computed_torque" in law.tables
                if not numeric or (current_only and name not in _CURRENT_ONLY):
                    continue
                value = getattr(record, name)
                out.append(
                    Field(
                        key=f"{table}.{axis}.{name}",
                        label=name.replace("_", " "),
                        unit=_unit(table, name, axis),
                        value=None if value is None else float(value),
                        axis=axis,
                        optional=optional,
                        integer=integer,
                    )
                )
    out += [
        Field("pose.elbow_deg", "elbow", "deg", tuning.elbow_deg, None),
        Field("pose.wrist_deg", "wrist", "deg", tuning.wrist_deg, None),
        Field("payload.mass", "payload mass", "kg", tuning.payload_mass, None),
        Field("payload.offset", "payload offset", "m", tuning.payload_offset, None),
    ]
    return out


def _parse(text: Any, field: Field) -> float | None:
    """The number typed into ``field`` (ValueError with the reason where it is none)."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
    else:
        s = str(text).strip()
        if not s:
            if field.optional:
                return None
            raise ValueError("is empty: a number is needed")
        try:
            value = float(s)
        except ValueError:
            raise ValueError(f"'{s}' is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"= {value!r}: must be a finite number")
    if field.integer:
        if value != round(value):
            raise ValueError(f"= {value!r}: must be a whole number")
        return int(round(value))
    return value


def _with_field(tuning: Tuning, table: str, axis: str, name: str, value) -> Tuning:
    """``tuning`` with one law parameter changed (ParameterError naming the field where the record refuses it)."""
    cfg = tuning.servo
    if table in ("cascade", "computed_torque"):
        holder = getattr(cfg, table)
    else:
        law = cfg.control_law
        holder = cfg.params if cfg.params is not None else law.params_type()
    record = getattr(holder, axis)
    new_record = type(record)(**{**record.model_dump(), name: value})
    new_holder = type(holder)(**{**{a: getattr(holder, a) for a in JOINT_NAMES}, axis: new_record})
    update = {table: new_holder} if table in ("cascade", "computed_torque") else {"params": new_holder}
    servo = ServoConfig(**{**{k: getattr(cfg, k) for k in type(cfg).model_fields}, **update})
    return dataclasses.replace(tuning, servo=servo)


def _joint_range_deg(robot, axis: str) -> tuple[float, float]:
    lo, hi = getattr(robot.limits, axis).position
    return math.degrees(lo), math.degrees(hi)


def apply_inputs(session: Session, tuning: Tuning, values: Mapping[str, Any]) -> Applied:
    """Apply the page's field texts ``values`` (key → text) to ``tuning``, one field at a time; a field whose text is
    no number, is not finite, is refused by its record (e.g. a negative gain) or puts the pose out of the joint's
    range is left as it was and its reason returned by key. An unknown key is refused by name."""
    known = {f.key: f for f in fields_of(tuning)}
    robot = None
    errors: dict[str, str] = {}
    for key, text in values.items():
        field = known.get(key)
        if field is None:
            errors[key] = f"{key}: not a field of law {tuning.servo.law!r}"
            continue
        try:
            value = _parse(text, field)
        except ValueError as exc:
            errors[key] = f"{field.label} {exc}"
            continue
        if value == field.value or (value is None and field.value is None):
            continue
        if key in POSE_KEYS:
            if key.startswith("pose."):
                if robot is None:
                    robot = scenario_of(session, tuning).robot
                axis = key.split(".")[1].removesuffix("_deg")
                lo, hi = _joint_range_deg(robot, axis)
                if not lo <= value <= hi:
                    errors[key] = (
                        f"{axis} = {value:g}° is out of reach: the {axis}'s joint range is [{lo:.1f}°, {hi:.1f}°]"
                    )
                    continue
                tuning = dataclasses.replace(tuning, **{key.split(".")[1]: value})
                continue
            if key == "payload.mass":
                if value < 0:
                    errors[key] = f"payload mass = {value:g} kg: must be >= 0"
                    continue
                per_kg = tuning.payload_inertia / tuning.payload_mass if tuning.payload_mass > 0 else None
                inertia = value * (_DISC_INERTIA_PER_KG if per_kg is None else per_kg)
                new = dataclasses.replace(tuning, payload_mass=value, payload_inertia=inertia)
            else:
                if value < 0:
                    errors[key] = f"payload offset = {value:g} m: must be >= 0"
                    continue
                new = dataclasses.replace(tuning, payload_offset=value)
            try:  # the robot's own limits on its payload (e.g. its rated payload)
                scenario_of(session, new)
            except ParameterError as exc:
                errors[key] = "; ".join(m if p.endswith(key.split(".")[1]) else f"{p} {m}" for p, m in exc.problems)
                continue
            tuning = new
            continue
        table, axis, name = key.split(".")
        try:
            tuning = _with_field(tuning, table, axis, name, value)
        except ParameterError as exc:
            errors[key] = "; ".join(f"{p.split('.')[-1] or name} {m}" for p, m in exc.problems)
        except ScaralabError as exc:
            errors[key] = str(exc)
    return Applied(tuning=tuning, errors=errors)


def scenario_data(session: Session, tuning: Tuning, *, relative_to: Path | None = None) -> dict[str, Any]:
    """The scenario file's data for ``tuning``: the session's scenario with its ``[servo]`` table written by
    :func:`scaralab.io.scenario_file.servo_table` and its ``[payload]`` as mass, offset and inertia. File paths in it
    (a robot file, a stations file) are made relative to ``relative_to`` (a folder; None: absolute)."""
    data = copy.deepcopy(dict(session.data))
    data["servo"] = servo_table(tuning.servo)
    if tuning.payload_mass > 0:
        data["payload"] = {"mass": tuning.payload_mass, "offset": tuning.payload_offset,
                           "inertia": tuning.payload_inertia}  # fmt: skip
    else:
        data.pop("payload", None)

    def path(p: str) -> str:
        full = (session.base / p).resolve()
        return str(full) if relative_to is None else os.path.relpath(full, relative_to.resolve())

    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("file"), str):
        robot["file"] = path(robot["file"])
    traj = data.get("trajectory")
    if isinstance(traj, dict) and isinstance(traj.get("stations"), str):
        traj["stations"] = path(traj["stations"])
    return data


def scenario_of(session: Session, tuning: Tuning, *, robot=None) -> Scenario:
    """The scenario ``tuning`` makes of the session's: built from :func:`scenario_data`, as a file of it loads.
    ``robot``: the robot with ``tuning``'s payload, where the caller has it (:meth:`Workbench.scenario`)."""
    return scenario_from_dict(scenario_data(session, tuning), base=session.base, robot=robot)


def save_tuning(session: Session, tuning: Tuning, path: str | os.PathLike) -> Path:
    """Write ``tuning`` as a scenario file (TOML) that ``scaralab simulate`` runs; whole or not at all."""
    import tomli_w

    path = Path(path)
    if path.suffix.lower() != ".toml":
        raise ParameterError([("path", f"= {str(path)!r}: a scenario file the studio writes ends in .toml")])
    data = scenario_data(session, tuning, relative_to=path.resolve().parent)
    src = session.source.name if session.source is not None else "the built-in paper scenario"
    header = (
        f"# written by scaralab studio from {src}: law {tuning.servo.law}; the loop analysis' pose on the page was "
        f"elbow {tuning.elbow_deg:g}°, wrist {tuning.wrist_deg:g}°\n"
    )
    return atomic_write_text(path, header + tomli_w.dumps(data))
