"""Frozen, validated parameter records of the 4-DOF wafer-handling SCARA robot.

All quantities are SI (m, kg, kg·m², rad, s, N·m, N). Each record validates itself at construction; a broken rule
raises :class:`scaralab.errors.ParameterError` naming the field path, the value and the rule, e.g.::

    links.elbow.mass = -1.0: must be > 0

The records describe the robot only (Drake's "System"): they hold no state and never change after construction.
Use :func:`replace` (or :meth:`Robot.with_payload`) to derive a validated variant; pydantic's ``model_copy``
does not re-validate.
"""

from __future__ import annotations

import math
import types
import typing
from enum import Enum
from functools import cached_property, lru_cache
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_serializer, field_validator, model_validator

from ..errors import ParameterError

__all__ = [
    "Record",
    "Link",
    "Links",
    "Payload",
    "ZAxis",
    "JointLimit",
    "Limits",
    "Robot",
    "Motor",
    "Encoder",
    "Friction",
    "FrictionModel",
    "Drive",
    "Drives",
    "JOINT_NAMES",
    "ROTARY_NAMES",
    "replace",
]

#: Names of the joints in the order of the generalised coordinates q = (θS, θE, θW, z).
JOINT_NAMES: tuple[str, ...] = ("shoulder", "elbow", "wrist", "z")
ROTARY_NAMES: tuple[str, ...] = ("shoulder", "elbow", "wrist")

# Standard gravity [m/s²] (CGPM 1901, exact by definition).
STANDARD_GRAVITY = 9.80665


def _format_validation_error(err: ValidationError, prefix: str = "") -> list[tuple[str, str]]:
    problems = []
    for item in err.errors(include_url=False):
        loc = ".".join(str(p) for p in item["loc"])
        path = ".".join(p for p in (prefix, loc) if p)
        msg = str(item["msg"])
        inner = (item.get("ctx") or {}).get("error")
        if isinstance(inner, ParameterError):
            # A nested record (validated through its own __init__) already reported its problems: keep their
            # field paths instead of folding them into one message under the parent's name.
            problems.extend((".".join(p for p in (path, sub) if p), m) for sub, m in inner.problems)
            continue
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
            problems.append((path, msg))
            continue
        inp = item.get("input")
        if item["type"] in ("missing",):
            problems.append((path, "is required but missing"))
        elif item["type"] == "extra_forbidden":
            problems.append((path, "is not a known key"))
        elif isinstance(inp, (int, float, str, bool)) or inp is None:
            problems.append((path, f"= {inp!r}: {_plain(msg)}"))
        else:
            problems.append((path, _plain(msg)))
    return problems


def _plain(msg: str) -> str:
    """Pydantic messages in the project's wording ("must be > 0")."""
    replacements = {
        "Input should be greater than or equal to ": "must be >= ",
        "Input should be greater than ": "must be > ",
        "Input should be less than or equal to ": "must be <= ",
        "Input should be less than ": "must be < ",
        "Input should be a finite number": "must be a finite number (not NaN or Inf)",
        "Input should be a valid number": "must be a number",
        "Input should be '": "must be '",  # an enumerated mode (friction.model): "must be 'smoothed' or 'lugre'"
        "Input should be a valid integer, got a number with a fractional part": "must be a whole number",
        "Unable to parse input string as an integer, exceeded maximum size": "must be a whole number (this one is "
        "too large to be one)",
        "Input should be a valid integer": "must be a whole number",
        "Input should be a valid string": "must be a string",
        "Input should be a valid boolean": "must be true or false",
        "Input should be a valid dictionary": "must be a table",
        "Input should be a valid list": "must be a list",
        "Input should be a valid tuple": "must be a list",
    }
    for old, new in replacements.items():
        if msg.startswith(old):
            return new + msg[len(old) :]
    return msg


class Record(BaseModel):
    """Base of all parameter records: frozen, unknown keys forbidden, NaN/Inf rejected, readable errors."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False, validate_default=True)

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as err:
            raise ParameterError(_format_validation_error(err)) from None

    @field_validator("*", mode="before")
    @classmethod
    def _no_coercion(cls, value: Any, info) -> Any:
        """Strict scalars: a number field takes a number (not "0.25", not true), a boolean field a boolean (not 1,
        not "yes"), element by element in tuples; pydantic's lax mode would convert them silently."""
        kind = _field_kind(cls, info.field_name)
        if kind is not None:
            _check_scalar(value, kind)
        return value

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        """Build the record from plain nested dicts (as read from a config file)."""
        if not isinstance(data, dict):
            raise ParameterError([("", f"{cls.__name__} needs a table of keys, got {type(data).__name__}")])
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists, ``None`` values dropped) that :meth:`from_dict` reads back exactly."""
        return _strip_none(self.model_dump(mode="python"))


@lru_cache(maxsize=None)
def _field_kind(cls: type, name: str) -> Any:
    """:func:`_scalar_kind` of field ``name`` of record class ``cls`` (memoised per class and field)."""
    return _scalar_kind(cls.model_fields[name].annotation)


@lru_cache(maxsize=None)
def _scalar_kind(annotation: Any) -> Any:
    """The kind of scalar a field type holds without coercion: "number", "bool", ("tuple", kind); None for the
    others. Memoised: it runs for every field of every record built, and a sweep builds thousands."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        kinds = {_scalar_kind(a) for a in typing.get_args(annotation) if a is not type(None)}
        return kinds.pop() if len(kinds) == 1 else None
    if origin is tuple:
        inner = {_scalar_kind(a) for a in typing.get_args(annotation) if a is not Ellipsis}
        return ("tuple", inner.pop()) if len(inner) == 1 and None not in inner else None
    if annotation is bool:
        return "bool"
    if annotation in (float, int):
        return "number"
    return None


def _check_scalar(value: Any, kind: Any) -> None:
    if value is None:
        return
    if isinstance(kind, tuple):
        if isinstance(value, (list, tuple)):
            for v in value:
                _check_scalar(v, kind[1])
        return
    if kind == "number" and isinstance(value, (bool, str)):
        what = "boolean" if isinstance(value, bool) else "string"
        raise ValueError(f"= {value!r}: must be a number, not a {what}")
    if kind == "bool" and not isinstance(value, bool):
        import numpy as np

        if not isinstance(value, np.bool_):
            raise ValueError(f"= {value!r}: must be true or false")


def _strip_none(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip_none(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_strip_none(v) for v in obj]
    return obj


def replace(record: Record, **changes: Any) -> Record:
    """Return a copy of ``record`` with ``changes`` applied, validated like a new record."""
    data = record.model_dump(mode="python")
    data.update(changes)
    return type(record)(**data)


class Link(Record):
    """One rotary link of the planar arm (shoulder, elbow or wrist/blade).

    length : distance between this joint's axis and the next one (R_i in the paper) [m]
    com : distance of the link's centroid from its proximal joint, along the link line (L_i) [m]
    inertia : centroidal moment of inertia about the vertical axis (I_i) [kg·m²]
    mass : link mass (m_i) [kg]
    """

    length: float = Field(gt=0.0)
    com: float
    inertia: float = Field(ge=0.0)
    mass: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _centroid_on_link(self):
        if not (0.0 <= self.com <= self.length):  # the dotted path: links.<name>.com = … (a ParameterError)
            raise ParameterError(
                [("com", f"= {self.com!r} lies outside the link: must satisfy 0 <= com <= length = {self.length!r}")]
            )
        return self

    @property
    def inertia_about_joint(self) -> float:
        """Moment of inertia about the proximal joint axis, I + m·L² [kg·m²]."""
        return self.inertia + self.mass * self.com**2


class Links(Record):
    """The three rotary links, proximal to distal."""

    shoulder: Link
    elbow: Link
    wrist: Link

    def as_tuple(self) -> tuple[Link, Link, Link]:
        return (self.shoulder, self.elbow, self.wrist)


class Payload(Record):
    """A rigid payload on the blade (a wafer, an end effector add-on).

    mass : payload mass [kg]
    offset : distance of the payload centroid from the wrist axis, along the blade line [m]
    inertia : centroidal moment of inertia of the payload about the vertical axis [kg·m²]
    """

    mass: float = Field(default=0.0, ge=0.0)
    offset: float = Field(default=0.0, ge=0.0)
    inertia: float = Field(default=0.0, ge=0.0)

    @classmethod
    def wafer(cls, diameter: float = 0.300, *, offset: float, mass: float | None = None) -> "Payload":
        """A silicon wafer as a thin disc centred ``offset`` from the wrist axis.

        Masses default to the nominal 300 mm ≈ 128 g and 200 mm ≈ 53 g (SEMI M1 thicknesses 775 µm / 725 µm,
        density of silicon 2329 kg/m³); other diameters scale with the area at 775 µm thickness.
        """
        if not (math.isfinite(diameter) and diameter > 0):
            raise ParameterError([("payload.diameter", f"= {diameter!r}: must be a finite number > 0 m")])
        if mass is None:
            if abs(diameter - 0.300) < 1e-9:
                mass = 0.128
            elif abs(diameter - 0.200) < 1e-9:
                mass = 0.053
            else:
                mass = 2329.0 * 775e-6 * math.pi * (diameter / 2) ** 2
        radius = diameter / 2
        return cls(mass=mass, offset=offset, inertia=0.5 * mass * radius**2)

    @property
    def is_empty(self) -> bool:
        return self.mass == 0.0 and self.inertia == 0.0


class ZAxis(Record):
    """The vertical prismatic axis.

    moving_mass : everything the Z drive lifts except the payload (carriage plus the whole arm) [kg]
    stroke : travel from the lowest position z = 0 to the highest [m]
    """

    moving_mass: float = Field(gt=0.0)
    stroke: float = Field(gt=0.0)


class JointLimit(Record):
    """Limits of one joint: position (lower, upper) [rad or m], |velocity|, |acceleration|, |effort| [N·m or N]."""

    position: tuple[float, float]
    velocity: float = Field(gt=0.0)
    acceleration: float = Field(gt=0.0)
    effort: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _ordered(self):
        lo, hi = self.position
        if not lo < hi:
            raise ParameterError([("position", f"= [{lo!r}, {hi!r}]: lower limit must be < upper limit")])
        return self


class Limits(Record):
    """Joint limits of the four axes."""

    shoulder: JointLimit
    elbow: JointLimit
    wrist: JointLimit
    z: JointLimit

    def as_tuple(self) -> tuple[JointLimit, JointLimit, JointLimit, JointLimit]:
        return (self.shoulder, self.elbow, self.wrist, self.z)


class Motor(Record):
    """A direct-drive motor (rotary for the arm joints, linear for Z), in its DC-equivalent model.

    torque_constant : N·m/A (rotary) or N/A (linear)
    back_emf : V·s/rad (rotary) or V·s/m (linear); equals torque_constant in consistent SI units
    resistance : winding resistance [Ω];  inductance : winding inductance [H]
    rotor_inertia : rotor inertia about the joint axis [kg·m²] (rotary), or forcer mass [kg] (linear), added to
        the joint on top of the link's own inertia
    peak_current, continuous_current : [A];  bus_voltage : DC bus voltage the drive can apply [V]
    """

    torque_constant: float = Field(gt=0.0)
    back_emf: float = Field(ge=0.0)
    resistance: float = Field(gt=0.0)
    inductance: float = Field(gt=0.0)
    rotor_inertia: float = Field(default=0.0, ge=0.0)
    peak_current: float = Field(gt=0.0)
    continuous_current: float = Field(gt=0.0)
    bus_voltage: float = Field(gt=0.0)

    @model_validator(mode="after")
    def _currents(self):
        if self.continuous_current > self.peak_current:
            raise ParameterError(
                [("continuous_current", f"= {self.continuous_current!r} exceeds peak_current = {self.peak_current!r}")]
            )
        return self

    @property
    def peak_torque(self) -> float:
        return self.torque_constant * self.peak_current


class Encoder(Record):
    """Incremental position encoder: ``counts`` per revolution (rotary joints) or per metre (Z axis)."""

    counts: float = Field(gt=0.0)

    def quantum(self, rotary: bool) -> float:
        """One count in SI units: rad (rotary) or m (linear)."""
        return (2.0 * math.pi / self.counts) if rotary else (1.0 / self.counts)


class FrictionModel(str, Enum):
    """How the friction behaves near zero velocity (``Friction.model``; docs/simulation.md, "Friction models").

    SMOOTHED: the static map (coulomb + stribeck·exp(−(q̇/stribeck_velocity)²))·tanh(q̇/smoothing_velocity); at rest
    it acts as a viscous damper of (coulomb + stribeck)/smoothing_velocity.
    LUGRE: the LuGre bristle model (Canudas de Wit et al. 1995) with the same sliding curve; at rest it acts as a
    spring of bristle_stiffness with the damping bristle_damping (plus viscous).
    """

    SMOOTHED = "smoothed"
    LUGRE = "lugre"


class Friction(Record):
    """Joint friction: viscous·q̇ plus a Coulomb/Stribeck part of the chosen ``model``.

    ``model = "smoothed"`` (the default): τ_f = viscous·q̇ + (coulomb + stribeck·exp(−(q̇/stribeck_velocity)²))·
    tanh(q̇/smoothing_velocity); the tanh keeps the plant integrable and acts at rest as a damper of
    (coulomb + stribeck)/smoothing_velocity.

    ``model = "lugre"``: τ_f = σ0·z + σ1(q̇)·ż + viscous·q̇ with the bristle deflection z, ż = q̇ − σ0·|q̇|·z/g(q̇),
    g(q̇) = coulomb + stribeck·exp(−(q̇/stribeck_velocity)²) (steady sliding: the same curve, without the tanh),
    σ0 = ``bristle_stiffness`` and the micro-damping σ1(q̇) = ``bristle_damping``·exp(−(q̇/stribeck_velocity)²)
    (it fades with speed, which keeps the model dissipative: a LuGre element dissipates whenever
    σ1(q̇)·|q̇| ≤ 4·g(q̇), which holds at every speed when bristle_damping·stribeck_velocity/√(2e) ≤ 4·coulomb,
    checked here: docs/simulation.md). ``smoothing_velocity`` is not used by this model.

    viscous [N·m·s/rad or N·s/m], coulomb and stribeck (extra breakaway) [N·m or N], velocities [rad/s or m/s],
    bristle_stiffness [N·m/rad or N/m], bristle_damping [N·m·s/rad or N·s/m].
    """

    viscous: float = Field(default=0.0, ge=0.0)
    coulomb: float = Field(default=0.0, ge=0.0)
    stribeck: float = Field(default=0.0, ge=0.0)
    stribeck_velocity: float = Field(default=0.01, gt=0.0)
    smoothing_velocity: float = Field(default=1e-3, gt=0.0)
    model: FrictionModel = FrictionModel.SMOOTHED
    bristle_stiffness: float | None = Field(default=None, gt=0.0)
    bristle_damping: float | None = Field(default=None, ge=0.0)

    @field_serializer("model")
    def _model_name(self, value: FrictionModel) -> str:
        return value.value

    @model_validator(mode="after")
    def _lugre(self):
        if self.model is not FrictionModel.LUGRE:
            return self
        if self.bristle_stiffness is None:
            raise ParameterError([("bristle_stiffness", 'is required by model = "lugre" (σ0 > 0) [N·m/rad; N/m on z]')])
        if self.bristle_damping is None:
            raise ParameterError(
                [("bristle_damping", 'is required by model = "lugre" (σ1 >= 0) [N·m·s/rad; N·s/m on z]')]
            )
        if self.coulomb <= 0.0:
            raise ParameterError(
                [
                    (
                        "coulomb",
                        f'= {self.coulomb!r}: model = "lugre" needs a Coulomb level > 0 (the bristles slip at it)',
                    )
                ]
            )
        limit = 4.0 * self.coulomb * math.sqrt(2.0 * math.e) / self.stribeck_velocity
        if self.bristle_damping > limit:
            raise ParameterError(
                [("bristle_damping", f"= {self.bristle_damping!r} exceeds 4·coulomb·√(2e)/stribeck_velocity = "
                  f"{limit:.6g}: above it the LuGre element creates energy at some speed")]
            )  # fmt: skip
        return self

    def rest_linearisation(self) -> tuple[float, float]:
        """(stiffness, damping) of the Coulomb/Stribeck part linearised at rest (q̇ = 0, z = 0), viscous excluded:
        smoothed, (0, (coulomb + stribeck)/smoothing_velocity); LuGre, (σ0, σ1). [N·m/rad, N·m·s/rad; N/m, N·s/m]"""
        if self.model is FrictionModel.LUGRE:
            return float(self.bristle_stiffness), float(self.bristle_damping)
        return 0.0, (self.coulomb + self.stribeck) / self.smoothing_velocity


class Drive(Record):
    """Motor, encoder and friction of one axis."""

    motor: Motor
    encoder: Encoder
    friction: Friction = Friction()


class Drives(Record):
    """The drives of the four axes."""

    shoulder: Drive
    elbow: Drive
    wrist: Drive
    z: Drive

    def as_tuple(self) -> tuple[Drive, Drive, Drive, Drive]:
        return (self.shoulder, self.elbow, self.wrist, self.z)


class Robot(Record):
    """The whole 4-DOF robot: links, Z axis, limits, payload, environment and (optionally) drives.

    ``rated_payload`` [kg] is the largest payload the maker allows; ``gravity`` [m/s²] acts along −z.
    ``drives`` (motors, encoders, friction) are needed by the servo simulation; their rotor inertias are part of
    the robot's mass matrix.
    """

    name: str = Field(min_length=1)
    links: Links
    z_axis: ZAxis
    limits: Limits
    payload: Payload = Payload()
    rated_payload: float | None = Field(default=None, gt=0.0)
    gravity: float = Field(default=STANDARD_GRAVITY, ge=0.0)
    drives: Drives | None = None

    @field_validator("name")
    @classmethod
    def _name_plain(cls, v: str) -> str:
        if v.strip() != v or "\n" in v:
            raise ValueError(f"name = {v!r}: must not start or end with white space or hold a line break")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        # (path, message) pairs: each message reads <path> = <value> <unit> (units from scaralab.field_units)
        problems = []
        wrist = self.links.wrist
        p = self.payload
        if p.offset > wrist.length:
            problems.append(
                ("payload.offset", f"= {p.offset!r} puts the payload centroid beyond the blade: must be <= "
                 f"links.wrist.length = {wrist.length!r}")
            )  # fmt: skip
        if self.rated_payload is not None and p.mass > self.rated_payload:
            problems.append(("payload.mass", f"= {p.mass!r} exceeds rated_payload = {self.rated_payload!r}"))
        for name, link in zip(ROTARY_NAMES, self.links.as_tuple()):
            if link.inertia_about_joint <= 0.0:
                problems.append(
                    (f"links.{name}.inertia", f"= {link.inertia!r} with com = {link.com!r} gives the link no inertia "
                     "about its joint, so the mass matrix is singular: give it an inertia or a centroid offset > 0")
                )  # fmt: skip
        arm = sum(link.mass for link in self.links.as_tuple())
        if self.z_axis.moving_mass < arm:
            problems.append(
                ("z_axis.moving_mass", f"= {self.z_axis.moving_mass!r} is less than the arm it lifts (the links' "
                 f"masses sum to {arm!r} kg): it must include carriage and arm")
            )  # fmt: skip
        zlo, zhi = self.limits.z.position
        if zlo < 0.0 or zhi > self.z_axis.stroke:
            problems.append(
                ("limits.z.position", f"= [{zlo!r}, {zhi!r}]: must lie within the stroke [0, {self.z_axis.stroke!r}] m")
            )
        for name in ROTARY_NAMES:
            lo, hi = getattr(self.limits, name).position
            if hi - lo > 4 * math.pi:
                problems.append(
                    (f"limits.{name}.position", f"= [{lo!r}, {hi!r}] spans more than two turns; are the limits in "
                     "degrees? (SI radians expected)")
                )  # fmt: skip
        if self.drives is not None:
            for name, lim, drive in zip(JOINT_NAMES, self.limits.as_tuple(), self.drives.as_tuple()):
                peak = drive.motor.peak_torque
                if peak < lim.effort * (1 - 1e-9):
                    unit = "N" if name == "z" else "N·m"
                    problems.append(
                        (f"limits.{name}.effort", f"= {lim.effort!r} exceeds what drives.{name}.motor can give "
                         f"(torque_constant × peak_current = {peak!r} {unit})")
                    )  # fmt: skip
        if problems:
            raise ParameterError(problems)
        return self

    # ---- derived quantities -------------------------------------------------------------------------------
    @property
    def reach(self) -> float:
        """Distance of the tool point from the shoulder axis with the arm fully extended [m]."""
        return sum(link.length for link in self.links.as_tuple())

    @property
    def total_moving_mass(self) -> float:
        """Mass the Z drive lifts, payload included [kg] (the Z forcer mass is added in the dynamics)."""
        return self.z_axis.moving_mass + self.payload.mass

    def rotor_inertias(self) -> tuple[float, float, float, float]:
        """Rotor inertias (kg·m²) of the three arm motors and the Z forcer mass (kg); zeros without drives."""
        if self.drives is None:
            return (0.0, 0.0, 0.0, 0.0)
        return tuple(d.motor.rotor_inertia for d in self.drives.as_tuple())  # type: ignore[return-value]

    def with_payload(self, payload: Payload | None) -> "Robot":
        """The same robot carrying ``payload`` (``None`` for an empty blade)."""
        return replace(self, payload=(payload or Payload()).model_dump())

    # ---- cached kernel parameters -------------------------------------------------------------------------
    @cached_property
    def _packed(self) -> "_Derived":
        """:func:`scaralab.model.params.pack` of this robot, computed once, read-only (see ``params.packed``).

        A record never changes, so the vector cannot go stale; :meth:`model_copy` (which copies ``__dict__``, and
        with ``update`` changes fields without validation) drops it, and :func:`replace` builds a new record.
        """
        from .params import pack

        p = pack(self)
        p.flags.writeable = False
        return _Derived(p)

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> "Robot":
        copied = super().model_copy(update=update, deep=deep)
        copied.__dict__.pop("_packed", None)  # derived from the fields: recomputed for the copy on first use
        return copied

    def __getstate__(self) -> dict[Any, Any]:
        state = super().__getstate__()
        if "_packed" in state["__dict__"]:  # not pickled: recomputed (read-only again) after unpickling
            state = {**state, "__dict__": {k: v for k, v in state["__dict__"].items() if k != "_packed"}}
        return state


class _Derived:
    """A value derived from a record's fields and cached in its ``__dict__``: equal to any other (so pydantic's
    ``__eq__``, which compares ``__dict__``, looks at the fields only) and shared, not duplicated, by copies."""

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value

    def __eq__(self, other: object) -> bool:
        return isinstance(other, _Derived)

    __hash__ = None  # type: ignore[assignment]

    def __copy__(self) -> "_Derived":
        return self

    def __deepcopy__(self, memo: dict) -> "_Derived":
        return self
