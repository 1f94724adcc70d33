"""Drive logs from files: CSV, Parquet, or a saved scaralab run (``docs/identification.md``).

A CSV or Parquet log has one row per sample and the columns

- ``t`` [s], uniformly sampled;
- ``q_shoulder``, ``q_elbow``, ``q_wrist`` [rad] and ``q_z`` [m];
- per axis either ``tau_<axis>`` [N·m; N on z] or ``current_<axis>`` [A] (converted to torque with the nominal
  robot's torque constant; a ``tau_`` column wins when both are there).

Other columns are ignored, numbers or not. A saved scaralab run (``result.npz``, or its Parquet export) gives the
encoder reading ``q_meas`` and the measured winding current ``current`` (converted with the nominal torque
constants) — what a drive would log.

Every refusal is a :class:`~scaralab.errors.ConfigFileError` naming the file once, then the line or sample, the
column as the file spells it, the value with its unit and the rule.
"""

from __future__ import annotations

import os
import warnings
import zipfile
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
    if path.is_dir():
        raise ConfigFileError(str(path), "is a folder, not a drive log (.csv, .parquet or a scaralab .npz)")
    if not path.is_file():
        raise ConfigFileError(str(path), "no such file")
    if suffix not in (".csv", ".parquet", ".npz"):
        raise ConfigFileError(
            str(path), f"unknown log type {suffix or '(none)'}: use .csv, .parquet or a scaralab .npz"
        )
    if suffix == ".npz" or (suffix == ".parquet" and _is_result_parquet(path)):
        res = _load_result(path)
        log = _named(lambda: log_from_result(res, nominal, name=str(path)), path)
        period = _excitation_period(res.metadata)
        if period is not None:
            log.info["period"] = period
        return log
    header = _csv_header(path) if suffix == ".csv" else _parquet_header(path)
    missing = [c for c in LOG_COLUMNS if c not in header]
    if missing:
        raise ConfigFileError(str(path), f"missing column(s) {', '.join(missing)} (a log has {', '.join(LOG_COLUMNS)})")
    wanted = list(LOG_COLUMNS)
    source = []
    for a in JOINT_NAMES:
        if f"tau_{a}" in header:
            wanted.append(f"tau_{a}")
            source.append("tau")
        elif f"current_{a}" in header:
            wanted.append(f"current_{a}")
            source.append("current")
        else:
            raise ConfigFileError(str(path), f"axis {a}: needs a column tau_{a} [N·m or N] or current_{a} [A]")
    cols = _read_csv(path, header, wanted) if suffix == ".csv" else _read_parquet(path, wanted)
    q = np.column_stack([cols[f"q_{a}"] for a in JOINT_NAMES])
    tau = np.empty_like(q)
    kt = _kt(nominal, path) if "current" in source else None
    for j, a in enumerate(JOINT_NAMES):
        tau[:, j] = cols[f"tau_{a}"] if source[j] == "tau" else cols[f"current_{a}"] * kt[j]
    return _named(lambda: DriveLog(cols["t"], q, tau, tuple(source), str(path)), path)


def _load_result(path: Path):
    from ..sim.result import load_result

    what = "not a scaralab result (the result.npz, or its Parquet export, that scaralab simulate writes)"
    if path.suffix.lower() == ".npz" and not zipfile.is_zipfile(path):
        raise ConfigFileError(str(path), f"{what}: not a NumPy .npz archive")
    try:
        return load_result(path)
    except KeyError as exc:
        key = exc.args[0] if exc.args else ""
        raise ConfigFileError(str(path), f"{what}: it lacks {str(key).split(' ')[0]}") from None
    except (ValueError, OSError, TypeError, EOFError, zipfile.BadZipFile, UnicodeDecodeError):
        raise ConfigFileError(str(path), what) from None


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
    """``build()``, its :class:`ParameterError` as a :class:`ConfigFileError` of the file (named once)."""
    try:
        return build()
    except ParameterError as exc:
        prefix = f"{path}: "
        problems = [("" if p == str(path) else p.removeprefix(prefix), m) for p, m in exc.problems]
        raise ConfigFileError(str(path), str(ParameterError(problems))) from None


def _is_result_parquet(path: Path) -> bool:
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, ValueError):
        raise ConfigFileError(str(path), "is not a Parquet table") from None
    return b"scaralab" in meta


def _parquet_header(path: Path) -> list[str]:
    import pyarrow.parquet as pq

    try:
        return list(pq.read_schema(path).names)
    except (OSError, ValueError):
        raise ConfigFileError(str(path), "is not a Parquet table") from None


def _read_parquet(path: Path, wanted: list[str]) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path, columns=wanted)
    except (OSError, ValueError):
        raise ConfigFileError(str(path), "is not a Parquet table") from None
    cols = {}
    for name in wanted:
        column = table.column(name)
        try:
            cols[name] = np.asarray(column.to_numpy(zero_copy_only=False), float)
        except (TypeError, ValueError):
            raise ConfigFileError(str(path), f"column {name}: holds {column.type}, not numbers") from None
        if cols[name].ndim != 1:
            raise ConfigFileError(str(path), f"column {name}: holds {column.type}, not one number per row")
    return cols


def _text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigFileError(str(path), f"is not UTF-8 text (byte {exc.start}): a CSV drive log is text") from None


def _csv_header(path: Path) -> list[str]:
    text = _text(path)
    first = next((line for line in text.splitlines() if line.strip()), None)
    if first is None:
        raise ConfigFileError(str(path), f"is empty: a drive log has a header row ({', '.join(LOG_COLUMNS)}, …)")
    if "," not in first:
        for sep, what in ((";", "semicolons"), ("\t", "tabs"), (" ", "spaces")):
            if sep in first.strip():
                raise ConfigFileError(
                    str(path), f"the header is separated by {what}: a CSV drive log is comma-separated"
                )
    names = [h.strip().strip('"').strip() for h in first.split(",")]
    seen = set()
    for name in names:
        if name in seen:
            raise ConfigFileError(str(path), f"the header repeats the column {name or '(unnamed)'}")
        seen.add(name)
    return names


def _read_csv(path: Path, header: list[str], wanted: list[str]) -> dict[str, np.ndarray]:
    """The ``wanted`` columns of a CSV log with ``header`` (its first non-blank line) as floats."""
    lines = [(k + 1, line) for k, line in enumerate(_text(path).splitlines()) if line.strip()][1:]
    if not lines:
        need = ", ".join(LOG_COLUMNS)
        raise ConfigFileError(str(path), f"has a header but no samples: a log has one row per sample ({need}, …)")
    use = [header.index(name) for name in wanted]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = np.loadtxt([line for _, line in lines], delimiter=",", usecols=use, ndmin=2, encoding=None)
    except ValueError:
        _raise_bad_cell(path, header, lines, use)
        raise  # pragma: no cover - _raise_bad_cell always raises when loadtxt does
    return {name: data[:, k] for k, name in enumerate(wanted)}


def _raise_bad_cell(path: Path, header: list[str], lines, use) -> None:
    """Find the line that NumPy could not read and name it, its column and what is there."""
    for number, line in lines:
        cells = line.split(",")
        if len(cells) != len(header):
            raise ConfigFileError(
                str(path), f"line {number}: {len(cells)} value(s), but the header names {len(header)} columns"
            )
        for k in use:
            cell = cells[k].strip()
            try:
                float(cell)
            except ValueError:
                shown = cell if len(cell) <= 20 else cell[:20] + "…"
                raise ConfigFileError(
                    str(path), f"line {number}, column {header[k]}: '{shown}' is not a number"
                ) from None
    raise ConfigFileError(str(path), "cannot read the numbers: every row must hold one number per column")
