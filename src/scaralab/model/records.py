"""Frozen, validated parameter records of the 4-DOF wafer-handling SCARA robot.

All quantities are SI (m, kg, kg·m², rad, s, N·m, N). Each record validates itself at construction; a broken rule
raises :class:`scaralab.errors.ParameterError` naming the field path, the value and the rule, e.g.::

    links.elbow.mass = -1.0: must be > 0

The records describe the robot only (Drake's "System"): they hold no state and never change after construction.
Use ``record.model_copy(update={...})`` (re-validated through :func:`replace`) to derive a variant.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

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

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        """Build the record from plain nested dicts (as read from a config file)."""
        if not isinstance(data, dict):
            raise ParameterError([("", f"{cls.__name__} needs a table of keys, got {type(data).__name__}")])
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (tuples as lists, ``None`` values dropped) that :meth:`from_dict` reads back exactly."""
        return _strip_none(self.model_dump(mode="python"))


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
        if not (0.0 <= self.com <= self.length):
            raise ValueError(
                f"com = {self.com!r} m lies outside the link: must satisfy 0 <= com <= length = {self.length!r} m"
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
            raise ParameterError([("payload.diameter", f"= {diameter!r}: must be a finite number > 0")])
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
            raise ValueError(f"position = [{lo!r}, {hi!r}]: lower limit must be < upper limit")
        return self


class Limits(Record):
    """Joint limits of the four axes."""

    shoulder: JointLimit
    elbow: JointLimit
    wrist: JointLimit
    z: JointLimit

    def as_tuple(self) -> tuple[JointLimit, JointLimit, JointLimit, JointLimit]:
        return (self.shoulder, self.elbow, self.wrist, self.z)


class Robot(Record):
    """The whole 4-DOF robot: links, Z axis, limits, payload and environment.

    ``rated_payload`` [kg] is the largest payload the maker allows; ``gravity`` [m/s²] acts along −z.
    """

    name: str = Field(min_length=1)
    links: Links
    z_axis: ZAxis
    limits: Limits
    payload: Payload = Payload()
    rated_payload: float | None = Field(default=None, gt=0.0)
    gravity: float = Field(default=STANDARD_GRAVITY, ge=0.0)

    @field_validator("name")
    @classmethod
    def _name_plain(cls, v: str) -> str:
        if v.strip() != v or "\n" in v:
            raise ValueError(f"name = {v!r}: must not start or end with white space or hold a line break")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        problems = []
        wrist = self.links.wrist
        p = self.payload
        if p.offset > wrist.length:
            problems.append(
                f"payload.offset = {p.offset!r} m puts the payload centroid beyond the blade: "
                f"must be <= links.wrist.length = {wrist.length!r} m"
            )
        if self.rated_payload is not None and p.mass > self.rated_payload:
            problems.append(
                f"payload.mass = {p.mass!r} kg exceeds rated_payload = {self.rated_payload!r} kg"
            )
        arm = sum(link.mass for link in self.links.as_tuple())
        if self.z_axis.moving_mass < arm:
            problems.append(
                f"z_axis.moving_mass = {self.z_axis.moving_mass!r} kg is less than the arm it lifts "
                f"(links' masses sum to {arm!r} kg): it must include carriage and arm"
            )
        zlo, zhi = self.limits.z.position
        if zlo < 0.0 or zhi > self.z_axis.stroke:
            problems.append(
                f"limits.z.position = [{zlo!r}, {zhi!r}] m must lie within the stroke [0, {self.z_axis.stroke!r}] m"
            )
        for name in ROTARY_NAMES:
            lo, hi = getattr(self.limits, name).position
            if hi - lo > 4 * math.pi:
                problems.append(
                    f"limits.{name}.position = [{lo!r}, {hi!r}] rad spans more than two turns; "
                    "are the limits in degrees? (SI radians expected)"
                )
        if problems:
            raise ValueError("; ".join(problems))
        return self

    # ---- derived quantities -------------------------------------------------------------------------------
    @property
    def reach(self) -> float:
        """Distance of the tool point from the shoulder axis with the arm fully extended [m]."""
        return sum(link.length for link in self.links.as_tuple())

    @property
    def total_moving_mass(self) -> float:
        """Mass the Z drive lifts, payload included [kg]."""
        return self.z_axis.moving_mass + self.payload.mass

    def with_payload(self, payload: Payload | None) -> "Robot":
        """The same robot carrying ``payload`` (``None`` for an empty blade)."""
        return replace(self, payload=(payload or Payload()).model_dump())
