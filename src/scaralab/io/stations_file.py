"""Station files (.toml/.yaml) ↔ :class:`scaralab.trajectory.StationMap` and :class:`TransferOptions`.

Format (angles in degrees at the edge, lengths in metres)::

    [transfer]                 # optional
    lift = 0.008               # m, Z travel to take / set down a wafer
    retract_radius = 0.30      # m, optional (default: the folded pose)
    dwell = 0.0                # s
    law = "scurve"             # quintic | trapezoid | scurve | ruckig

    [stations.foup1]
    kind = "foup"              # foup | load_lock | aligner | chamber
    angle_deg = 90.0
    radius = 0.60              # m, wafer centre with the blade in
    slot1_height = 0.050       # m, FOUP only (others: height = ...)
    slot_pitch = 0.010         # m, FOUP only
    slots = 25                 # FOUP only

Unknown keys are errors naming their path (``stations.foup1.pitch: is not a known key``).
"""

from __future__ import annotations

import math
import os
from typing import Any

from ..errors import ConfigFileError
from ..field_units import unit_of
from ..trajectory.laws import TimeLaw
from ..trajectory.stations import Station, StationKind, StationMap, TransferOptions
from .robot_file import read_table

__all__ = ["load_stations", "stations_from_dict"]

_COMMON = {"kind", "angle_deg", "radius"}
_FOUP = _COMMON | {"slot1_height", "slot_pitch", "slots"}
_OTHER = _COMMON | {"height"}
_TRANSFER = {"lift", "retract_radius", "dwell", "law"}


def _number(path, value, *, positive=False, nonneg=False):
    """``value`` as a float in the key's unit (``scaralab.field_units``); refused naming the key, the value with its
    unit and the rule."""
    unit = unit_of(path)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{path} = {value!r}: must be a finite number (in {unit})")
    if positive and value <= 0:
        raise ValueError(f"{path} = {value:g} {unit}: must be > 0 {unit}")
    if nonneg and value < 0:
        raise ValueError(f"{path} = {value:g} {unit}: must be >= 0 {unit}")
    return float(value)


def _require(path, table, keys):
    missing = [k for k in keys if k not in table]
    if missing:
        raise ValueError(f"{path}.{missing[0]}: is required but missing")


def _unknown(path, table, allowed):
    extra = sorted(set(table) - allowed)
    if extra:
        raise ValueError(f"{path}.{extra[0]}: is not a known key (known: {', '.join(sorted(allowed))})")


def stations_from_dict(data: dict[str, Any]) -> tuple[StationMap, TransferOptions]:
    """Build the station map and transfer options from plain dicts; ``ValueError`` names the offending key path."""
    extra = sorted(set(data) - {"stations", "transfer"})
    if extra:
        raise ValueError(f"{extra[0]}: is not a known key (known: stations, transfer)")
    tables = data.get("stations")
    if not isinstance(tables, dict) or not tables:
        raise ValueError("stations: needs at least one [stations.NAME] table")
    stations = []
    for name, t in tables.items():
        path = f"stations.{name}"
        if not isinstance(t, dict):
            raise ValueError(f"{path}: must be a table, not {type(t).__name__}")
        kind_text = t.get("kind")
        kinds = {k.value: k for k in StationKind}
        if not isinstance(kind_text, str) or kind_text not in kinds:
            raise ValueError(f"{path}.kind: {kind_text!r} is not one of {', '.join(kinds)}")
        kind = kinds[kind_text]
        if kind is StationKind.FOUP:
            _unknown(path, t, _FOUP)
            _require(path, t, ("angle_deg", "radius", "slot1_height", "slot_pitch", "slots"))
            slots = t["slots"]
            if isinstance(slots, bool) or not isinstance(slots, int) or slots < 1:
                raise ValueError(f"{path}.slots: {slots!r} is not a whole number of slots >= 1")
            height = _number(f"{path}.slot1_height", t["slot1_height"])
            pitch = _number(f"{path}.slot_pitch", t["slot_pitch"], positive=True)
        else:
            _unknown(path, t, _OTHER)
            _require(path, t, ("angle_deg", "radius", "height"))
            height, pitch, slots = _number(f"{path}.height", t["height"]), 0.0, 1
        angle = math.radians(_number(f"{path}.angle_deg", t["angle_deg"]))
        radius = _number(f"{path}.radius", t["radius"], positive=True)
        try:
            stations.append(Station(str(name), kind, angle, radius, height, slots, pitch))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None
    opts = {}
    tr = data.get("transfer", {})
    if not isinstance(tr, dict):
        raise ValueError("transfer: must be a table")
    _unknown("transfer", tr, _TRANSFER)
    if "lift" in tr:
        opts["lift"] = _number("transfer.lift", tr["lift"], positive=True)
    if "retract_radius" in tr:
        opts["retract_radius"] = _number("transfer.retract_radius", tr["retract_radius"], positive=True)
    if "dwell" in tr:
        opts["dwell"] = _number("transfer.dwell", tr["dwell"], nonneg=True)
    if "law" in tr:
        laws = {m.value: m for m in TimeLaw}
        if not isinstance(tr["law"], str) or tr["law"] not in laws:
            raise ValueError(f"transfer.law: {tr['law']!r} is not one of {', '.join(laws)}")
        opts["law"] = laws[tr["law"]]
    return StationMap(tuple(stations)), TransferOptions(**opts)


def load_stations(path: str | os.PathLike) -> tuple[StationMap, TransferOptions]:
    """Read a station file; any problem raises :class:`ConfigFileError` with the file and the key path."""
    data = read_table(path)
    try:
        return stations_from_dict(data)
    except ValueError as exc:
        raise ConfigFileError(str(path), str(exc)) from None
