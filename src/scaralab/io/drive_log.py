"""Drive logs from files: CSV, Parquet, or a saved scaralab run (``docs/identification.md``).

A CSV or Parquet log has one row per sample and the columns

- ``t`` [s], uniformly sampled;
- ``q_shoulder``, ``q_elbow``, ``q_wrist`` [rad] and ``q_z`` [m];
- per axis either ``tau_<axis>`` [N·m; N on z] or ``current_<axis>`` [A] (converted to torque with the nominal
  robot's torque constant; a ``tau_`` column wins when both are there).

Other columns are ignored. A saved scaralab run (``result.npz``, or its Parquet export) gives the encoder reading
``q_meas`` and the measured winding current ``current`` (converted with the nominal torque constants) — what a
drive would log.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import ConfigFileError, ParameterError
from ..identification.log import DriveLog, log_from_result, torque_constants
from ..model.records import JOINT_NAMES, Robot

__all__ = ["load_drive_log", "log_from_result", "LOG_COLUMNS"]  # log_from_result: from identification.log

LOG_COLUMNS = ("t", *(f"q_{a}" for a in JOINT_NAMES))


def load_drive_log(path: str | os.PathLike, nominal: Robot) -> DriveLog:
    """Read a drive log (see the module): .csv, .parquet, or a scaralab result (.npz, or a .parquet it wrote)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise ConfigFileError(str(path), "no such file")
    if suffix == ".npz" or (suffix == ".parquet" and _is_result_parquet(path)):
        from ..sim.result import load_result

        try:
            res = load_result(path)
        except (KeyError, ValueError, OSError) as exc:
            raise ConfigFileError(str(path), f"not a scaralab result: {exc}") from None
        log = _named(lambda: log_from_result(res, nominal, name=str(path)), path)
        period = _excitation_period(res.metadata)
        if period is not None:
            log.info["period"] = period
        return log
    if suffix == ".csv":
        cols = _read_csv(path)
    elif suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        cols = {name: np.asarray(table.column(name).to_numpy(), float) for name in table.column_names}
    else:
        raise ConfigFileError(str(path), f"unknown log type {suffix!r}: use .csv, .parquet or a scaralab .npz")
    missing = [c for c in LOG_COLUMNS if c not in cols]
    if missing:
        raise ConfigFileError(str(path), f"missing column(s) {', '.join(missing)} (a log has {', '.join(LOG_COLUMNS)})")
    q = np.column_stack([cols[f"q_{a}"] for a in JOINT_NAMES])
    tau = np.empty_like(q)
    source = []
    kt = None
    for j, a in enumerate(JOINT_NAMES):
        if f"tau_{a}" in cols:
            tau[:, j] = cols[f"tau_{a}"]
            source.append("tau")
        elif f"current_{a}" in cols:
            kt = _kt(nominal, path) if kt is None else kt
            tau[:, j] = cols[f"current_{a}"] * kt[j]
            source.append("current")
        else:
            raise ConfigFileError(str(path), f"axis {a}: needs a column tau_{a} [N·m or N] or current_{a} [A]")
    return _named(lambda: DriveLog(cols["t"], q, tau, tuple(source), str(path)), path)


def _kt(nominal: Robot, path) -> np.ndarray:
    try:
        return torque_constants(nominal)
    except ParameterError as exc:
        raise ConfigFileError(str(path), str(exc)) from None


def _excitation_period(metadata: dict) -> float | None:
    """The period [s] of a run's Fourier excitation (``[trajectory] kind = "fourier"``), if it ran one."""
    traj = (metadata.get("spec") or {}).get("trajectory") or {}
    if traj.get("kind") != "fourier" or "base_hz" not in traj:
        return None
    try:
        return 1.0 / float(traj["base_hz"])
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def _named(build, path):
    try:
        return build()
    except ParameterError as exc:
        raise ConfigFileError(str(path), str(exc)) from None


def _is_result_parquet(path: Path) -> bool:
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    return b"scaralab" in meta


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().strip().split(",")
    names = [h.strip() for h in header]
    if len(set(names)) != len(names):
        raise ConfigFileError(str(path), "the header repeats a column name")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ConfigFileError(str(path), f"cannot read the numbers: {exc}") from None
    if data.shape[1] != len(names):
        raise ConfigFileError(str(path), f"{data.shape[1]} values per row, but {len(names)} column names")
    return {n: data[:, k] for k, n in enumerate(names)}
