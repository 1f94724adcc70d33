"""The tuning specification: what every loop must hold, on which plants, and what the tuner maximises.

A :class:`TuningSpec` has, per axis (:class:`AxisSpec`), the margins every loop must keep at every plant of the set
(gain margin, phase margin, delay margin, peak sensitivity M_s; defaults GM ≥ 8 dB, PM ≥ 45°, M_s ≤ 1.6, the
figures a drive's auto-tuner aims at), optionally the current-loop bandwidth and a ceiling on the speed-loop gain
(noise: the encoder's quantisation is amplified by it); the plant set (:class:`PlantSet`): a grid of elbow and wrist
angles (the two angles M(q) depends on; the shoulder angle and z do not change it) × payloads (no wafer, a wafer, a
heavier end effector) × inertia errors of the true robot against the controller's nominal model; and the objective:
``"rejection"`` (the smallest worst-case peak of the compliance |q_j/τ_j|, rad per N·m: the position error a torque
disturbance at the axis causes) or ``"bandwidth"`` (the largest worst-case −3 dB bandwidth of the position loop).

Files: ``[tuning]`` with ``objective`` and the plant set's keys, ``[tuning.axes.<axis>]`` (or ``[tuning.all]`` for
every axis) with the axis keys; every value is checked (:class:`scaralab.model.records.Record`).
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, model_validator

from ..errors import ParameterError
from ..model.records import JOINT_NAMES, Record

__all__ = ["AxisSpec", "PlantSet", "TuningSpec", "load_spec", "spec_from_dict"]


class AxisSpec(Record):
    """What one axis' loop must hold at every plant of the set.

    min_gain_margin_db : smallest distance of |L| from 1 at any phase crossover [dB] (both directions: a
        conditionally stable loop's lower margin counts too)
    min_phase_margin_deg : smallest 180° + ∠L at any gain crossover [°]
    min_delay_margin_s : smallest phase margin / crossover frequency [s] (0: no requirement beyond the phase margin)
    max_peak_sensitivity : largest max|1/(1 + L)| [-]
    current_bandwidth_hz : the current loop's closed-loop bandwidth the current PI is tuned to [Hz] (None: a tenth
        of the current-loop rate)
    max_speed_gain : ceiling on the speed-loop proportional gain [A·s/rad, N for z: A per m/s] (None: no ceiling)
    """

    min_gain_margin_db: float = Field(default=8.0, ge=0.0, le=40.0)
    min_phase_margin_deg: float = Field(default=45.0, ge=0.0, lt=90.0)
    min_delay_margin_s: float = Field(default=0.0, ge=0.0)
    max_peak_sensitivity: float = Field(default=1.6, gt=1.0)
    current_bandwidth_hz: float | None = Field(default=None, gt=0.0)
    max_speed_gain: float | None = Field(default=None, gt=0.0)


class PlantSet(Record):
    """The plants every loop must hold on: elbow × wrist angles × payloads × inertia errors.

    elbow_deg, wrist_deg : the pose grid [°] (0° elbow: the arm extended, ±180°: folded; the shoulder angle and z
        do not change M(q))
    payloads_kg : payload masses on the blade, at the wafer's offset (0: no wafer) [kg]
    payload_offset : the payload centroid's distance from the wrist axis along the blade [m]
    inertia_errors : relative errors of the true robot's link masses and inertias against the controller's nominal
        model (0: exact; 0.1: the true arm 10 % heavier) [-]
    """

    elbow_deg: tuple[float, ...] = (0.0, 30.0, 60.0, 90.0, 120.0, 150.0)
    wrist_deg: tuple[float, ...] = (-90.0, 0.0, 90.0, 180.0)
    payloads_kg: tuple[float, ...] = (0.0, 0.128, 1.0)
    payload_offset: float = Field(default=0.15, ge=0.0)
    inertia_errors: tuple[float, ...] = (0.0,)

    @model_validator(mode="after")
    def _check(self) -> "PlantSet":
        errors = []
        for key in ("elbow_deg", "wrist_deg", "payloads_kg", "inertia_errors"):
            values = getattr(self, key)
            if not values:
                errors.append((f"plants.{key}", "= (): needs at least one value"))
            if len(set(values)) != len(values):
                errors.append((f"plants.{key}", f"= {values}: repeated values"))
        for v in self.elbow_deg:
            if not -180.0 <= v <= 180.0:
                errors.append(("plants.elbow_deg", f"contains {v!r}: must lie in [-180, 180]"))
        for v in self.payloads_kg:
            if v < 0.0:
                errors.append(("plants.payloads_kg", f"contains {v!r}: a mass must be >= 0"))
        for v in self.inertia_errors:
            if not -0.9 < v < 10.0:
                errors.append(("plants.inertia_errors", f"contains {v!r}: must lie in (-0.9, 10)"))
        if errors:
            raise ParameterError(errors)
        return self

    @property
    def size(self) -> int:
        return len(self.elbow_deg) * len(self.wrist_deg) * len(self.payloads_kg) * len(self.inertia_errors)


class TuningSpec(Record):
    """Per-axis requirements, the plant set and the objective (module docstring)."""

    shoulder: AxisSpec = AxisSpec()
    elbow: AxisSpec = AxisSpec()
    wrist: AxisSpec = AxisSpec()
    z: AxisSpec = AxisSpec()
    plants: PlantSet = PlantSet()
    objective: Literal["rejection", "bandwidth"] = "rejection"
    delay_samples: int | None = Field(
        default=None, ge=0, le=8, description="computation delay [servo samples]; None: the scenario's"
    )

    def axis(self, j: int) -> AxisSpec:
        return getattr(self, JOINT_NAMES[j])

    def as_tuple(self) -> tuple[AxisSpec, AxisSpec, AxisSpec, AxisSpec]:
        return (self.shoulder, self.elbow, self.wrist, self.z)

    def describe(self) -> str:
        a = self.shoulder
        same = all(s == a for s in self.as_tuple())
        head = (
            f"GM >= {a.min_gain_margin_db:g} dB, PM >= {a.min_phase_margin_deg:g} deg, "
            f"M_s <= {a.max_peak_sensitivity:g}"
            if same
            else "per-axis margins"
        )
        p = self.plants
        return (
            f"{head}; {len(p.elbow_deg)} elbow x {len(p.wrist_deg)} wrist angles x {len(p.payloads_kg)} payloads x "
            f"{len(p.inertia_errors)} inertia errors ({p.size} plants); objective: {self.objective}"
        )


_TOP_KEYS = {"objective", "delay_samples", "plants", "axes", "all"}


def spec_from_dict(data: dict[str, Any]) -> TuningSpec:
    """A :class:`TuningSpec` from a file's tables: ``[tuning]`` (objective, delay_samples), ``[tuning.plants]``,
    ``[tuning.all]`` (axis keys for every axis) and ``[tuning.axes.<axis>]`` (one axis, over ``all``)."""
    if not isinstance(data, dict):
        raise ParameterError([("tuning", f"must be a table, got {type(data).__name__}")])
    table = data.get("tuning", data)
    if not isinstance(table, dict):
        raise ParameterError([("tuning", f"must be a table, got {type(table).__name__}")])
    unknown = sorted(set(table) - _TOP_KEYS)
    if unknown:
        raise ParameterError(
            [(f"tuning.{k}", f"unknown key; allowed: {', '.join(sorted(_TOP_KEYS))}") for k in unknown]
        )
    common = table.get("all", {})
    axes = table.get("axes", {})
    if not isinstance(common, dict) or not isinstance(axes, dict):
        raise ParameterError([("tuning.all / tuning.axes", "must be tables")])
    bad = sorted(set(axes) - set(JOINT_NAMES))
    if bad:
        raise ParameterError(
            [(f"tuning.axes.{k}", f"unknown axis; the axes are {', '.join(JOINT_NAMES)}") for k in bad]
        )
    fields: dict[str, Any] = {name: {**common, **axes.get(name, {})} for name in JOINT_NAMES}
    for key in ("objective", "delay_samples", "plants"):
        if key in table:
            fields[key] = table[key]
    return TuningSpec.from_dict(fields)


def load_spec(path: str | os.PathLike) -> TuningSpec:
    """Read a tuning specification file (TOML; module docstring); errors name the file and the key."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ParameterError([("spec", f"{p}: no such file")]) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ParameterError([("spec", f"{p}: not a TOML file ({err})")]) from None
    try:
        return spec_from_dict(data)
    except ParameterError as err:
        raise ParameterError([(f"{p.name}: {k}" if k else p.name, m) for k, m in err.problems]) from None
