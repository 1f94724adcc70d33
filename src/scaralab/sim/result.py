"""The result of one simulation run: time series at the servo rate, events and metadata; saved in one call."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write_text, atomic_write_with
from ..model.records import JOINT_NAMES

__all__ = ["SimulationResult", "Event", "load_result", "SERIES", "SAFETY_SERIES"]

_SERIES = (
    "t",
    "q_ref",
    "qd_ref",
    "qdd_ref",
    "q",
    "qd",
    "q_meas",
    "qd_est",
    "current_cmd",
    "torque_cmd",
    "current",
    "voltage",
    "torque_ff",
    "disturbance",
)
_PARQUET_META_KEY = b"scaralab"
#: the series a run with drive safety functions adds (None otherwise)
_SAFETY_SERIES = ("q_cmd", "qd_cmd", "drive_state")
SERIES = _SERIES
SAFETY_SERIES = _SAFETY_SERIES


@dataclass(frozen=True)
class Event:
    """Something that happened during a run: ``kind`` (e.g. "current_limit", "diverged"), time, axis, value."""

    kind: str
    time: float
    axis: str
    value: float
    detail: str = ""


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Signals sampled at every servo tick, shape (T,) for ``t`` and (T, 4) otherwise (axes θS, θE, θW, z).

    q_ref, qd_ref, qdd_ref : reference; q, qd : true plant state; q_meas : encoder reading; qd_est : the
    controller's velocity estimate; current_cmd [A] and torque_cmd = K_t·current_cmd : the active servo output;
    current : winding current; voltage : current-loop output; torque_ff : decoupling feedforward or computed
    torque; disturbance : injected torque.

    With drive safety functions (``Scenario.safety``) also: q_cmd, qd_cmd : the reference each axis actually
    followed (the trajectory while enabled, its quick-stop ramp after a stop); drive_state : the drive-state code
    per sample (:func:`scaralab.sim.safety.drive_state_name` gives its CiA 402 name). Without them these are None.
    """

    t: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    qd_est: np.ndarray
    current_cmd: np.ndarray
    torque_cmd: np.ndarray
    current: np.ndarray
    voltage: np.ndarray
    torque_ff: np.ndarray
    disturbance: np.ndarray
    events: tuple[Event, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)
    q_cmd: np.ndarray | None = None
    qd_cmd: np.ndarray | None = None
    drive_state: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """Tracking error q_ref − q of the true position, (T, 4)."""
        return self.q_ref - self.q

    @property
    def measured_error(self) -> np.ndarray:
        """Following error as the drive sees it, q_ref − q_meas, (T, 4)."""
        return self.q_ref - self.q_meas

    @property
    def completed(self) -> bool:
        return not any(e.kind == "diverged" for e in self.events)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the run to ``path`` (.npz); atomic, so a failed write leaves an older file intact."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
        arrays = {name: getattr(self, name) for name in _SERIES}
        arrays.update({name: getattr(self, name) for name in _SAFETY_SERIES if getattr(self, name) is not None})
        meta = {"events": [e.__dict__ for e in self.events], "metadata": self.metadata}
        arrays["_meta"] = np.array(json.dumps(meta, default=str))
        return atomic_write_with(path, lambda fh: np.savez_compressed(fh, **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SimulationResult":
        return load_result(path)

    def columns(self) -> dict[str, np.ndarray]:
        """The time series as flat columns, SI units: ``t``, then ``<series>.<axis>`` for every (T, 4) series
        (``q_ref.shoulder`` … ``disturbance.z``, and ``q_cmd.*``, ``qd_cmd.*``, ``drive_state.*`` with safety
        functions)."""
        cols = {"t": np.asarray(self.t, float)}
        names = list(_SERIES[1:]) + [n for n in _SAFETY_SERIES if getattr(self, n) is not None]
        for name in names:
            arr = np.asarray(getattr(self, name), float)
            for j, axis in enumerate(JOINT_NAMES):
                cols[f"{name}.{axis}"] = arr[:, j]
        return cols

    def to_parquet(self, path: str | os.PathLike) -> Path:
        """Write the run to ``path`` as Parquet: the :meth:`columns`, with the events and metadata as JSON in the
        file's key-value metadata (key ``scaralab``); :func:`load_result` reads it back exactly. Atomic."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = self.columns()
        table = pa.table({k: pa.array(v, type=pa.float64()) for k, v in cols.items()})
        meta = json.dumps({"events": [e.__dict__ for e in self.events], "metadata": self.metadata}, default=str)
        table = table.replace_schema_metadata({_PARQUET_META_KEY: meta.encode("utf-8")})
        return atomic_write_with(Path(path), lambda fh: pq.write_table(table, fh))

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the :meth:`columns` to ``path`` as CSV (a header row, then one row per servo sample, every number
        with 17 significant digits so it reads back to the same double). Events and metadata are not in a CSV:
        keep the .npz or .parquet for them. Atomic."""
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[n] for n in names])
        lines = [",".join(names)] + [",".join(f"{v:.17g}" for v in row) for row in data]
        return atomic_write_text(Path(path), "\n".join(lines) + "\n")

    def slice(self, n: int) -> "SimulationResult":
        """The first ``n`` samples."""
        kw = {f.name: getattr(self, f.name)[:n] for f in fields(self) if f.name in _SERIES}
        kw.update({k: getattr(self, k)[:n] for k in _SAFETY_SERIES if getattr(self, k) is not None})
        return SimulationResult(**kw, events=self.events, metadata=self.metadata)


def load_result(path: str | os.PathLike) -> SimulationResult:
    """Read a run written by :meth:`SimulationResult.save` (.npz) or :meth:`SimulationResult.to_parquet`."""
    if Path(path).suffix.lower() == ".parquet":
        return _load_parquet(Path(path))
    with np.load(Path(path), allow_pickle=False) as data:
        kw = {name: data[name] for name in _SERIES}
        kw.update({name: data[name] for name in _SAFETY_SERIES if name in data.files})
        meta = json.loads(str(data["_meta"]))
    events = tuple(Event(**e) for e in meta["events"])
    return SimulationResult(**kw, events=events, metadata=meta["metadata"])


def _load_parquet(path: Path) -> SimulationResult:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(_PARQUET_META_KEY)
    if raw is None:
        raise ValueError(f"{path}: not a result written by SimulationResult.to_parquet (no 'scaralab' metadata)")
    meta = json.loads(raw.decode("utf-8"))
    names = set(table.column_names)

    def series(name):
        return np.column_stack([table.column(f"{name}.{a}").to_numpy() for a in JOINT_NAMES])

    kw = {"t": table.column("t").to_numpy()}
    kw.update({name: series(name) for name in _SERIES[1:]})
    kw.update({name: series(name) for name in _SAFETY_SERIES if f"{name}.shoulder" in names})
    events = tuple(Event(**e) for e in meta["events"])
    return SimulationResult(**kw, events=events, metadata=meta["metadata"])
