"""Side-by-side servo metrics of several runs (saved ``.npz`` results or results in memory)."""

from __future__ import annotations

import os
import zipfile
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ScaralabError
from ..sim.result import SERIES, SimulationResult, load_result
from .metrics import RunMetrics, _check_positive, ratios, run_metrics

__all__ = ["Comparison", "ResultFileError", "compare_runs", "load_result_file"]

# the arrays SimulationResult.save always writes: every time series, and the events and metadata as JSON in "_meta"
# (a run with safety functions adds its safety series)
_RESULT_ARRAYS = SERIES + ("_meta",)


class ResultFileError(ScaralabError, ValueError):
    """A saved result could not be read: missing, not an ``.npz``, or not written by ``SimulationResult.save``."""

    def __init__(self, path: str | os.PathLike, message: str):
        self.path = str(path)
        super().__init__(f"{self.path}: {message}")


@dataclass(frozen=True, eq=False)
class Comparison:
    """Several runs under unique labels: ``metrics[i]`` are the :class:`RunMetrics` of ``results[i]``, read from
    ``sources[i]`` (None for a result passed in memory)."""

    labels: tuple[str, ...]
    metrics: tuple[RunMetrics, ...]
    results: tuple[SimulationResult, ...]
    sources: tuple[Path | None, ...]

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, label: str) -> RunMetrics:
        try:
            return self.metrics[self.labels.index(label)]
        except ValueError:
            raise KeyError(f"no run labelled {label!r}; runs: {', '.join(self.labels)}") from None

    def result(self, label: str) -> SimulationResult:
        """The run labelled ``label``."""
        self[label]  # KeyError with the known labels
        return self.results[self.labels.index(label)]

    def as_dict(self) -> dict:
        """``{label: RunMetrics.as_dict()}`` (JSON-safe: NaN as None)."""
        return {label: m.as_dict() for label, m in zip(self.labels, self.metrics)}

    def ratios(self, field: str = "peak_error_rad", baseline: str | None = None) -> dict[str, dict[str, float]]:
        """Per run and axis, ``baseline / run`` of one :class:`AxisMetrics` field (baseline: the first run)."""
        base = self[self.labels[0] if baseline is None else baseline]
        return {label: ratios(base, m, field) for label, m in zip(self.labels, self.metrics)}


def load_result_file(path: str | os.PathLike) -> SimulationResult:
    """:func:`scaralab.load_result` with one clear :class:`ResultFileError` for a missing, foreign or unreadable
    file (a result is an ``.npz`` or a ``.parquet``)."""
    path = Path(path)
    if not path.exists():
        raise ResultFileError(path, "no such file")
    if path.is_dir():
        raise ResultFileError(path, "is a folder, not a result file")
    if path.suffix.lower() == ".parquet":
        try:
            return load_result(path)
        except (KeyError, ValueError, OSError, TypeError) as exc:
            raise ResultFileError(path, f"not a readable scaralab result ({type(exc).__name__}: {exc})") from None
    if path.suffix.lower() != ".npz":
        raise ResultFileError(
            path, f"not an .npz or .parquet file (suffix {path.suffix or 'none'!r}); results are saved as either"
        )
    try:
        with np.load(path, allow_pickle=False) as data:
            names = set(data.files)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise ResultFileError(
            path, f"not a NumPy .npz archive, so not a scaralab result ({type(exc).__name__})"
        ) from None
    if not names:
        raise ResultFileError(path, "an empty .npz archive, not a scaralab result")
    missing = [n for n in _RESULT_ARRAYS if n not in names]
    if missing:
        raise ResultFileError(path, f"not a scaralab result: the arrays {', '.join(missing)} are missing")
    try:
        return load_result(path)
    except (KeyError, ValueError, OSError, TypeError) as exc:
        raise ResultFileError(path, f"not a readable scaralab result ({type(exc).__name__}: {exc})") from None


def _unique_labels(names: list[str], stems: list[str | None]) -> list[str]:
    counts = Counter(names)
    labels = [f"{n} ({s})" if counts[n] > 1 and s else n for n, s in zip(names, stems)]
    seen: Counter[str] = Counter()
    out = []
    totals = Counter(labels)
    for lab in labels:  # still equal (same stem in two folders, or results in memory): number them
        seen[lab] += 1
        out.append(f"{lab} #{seen[lab]}" if totals[lab] > 1 else lab)
    return out


def compare_runs(
    runs: Iterable[str | os.PathLike | SimulationResult],
    *,
    settle_counts: float = 20.0,
    settle_hold: float = 0.05,
    end_window: float = 0.05,
) -> Comparison:
    """Load each run (a path to a saved ``.npz`` or a :class:`SimulationResult`) and compute its
    :func:`run_metrics` with the given settling band [counts], hold [s] and end window [s].

    Labels are the runs' ``metadata["scenario"]`` names (the file stem, or ``run<i>``, without one); where names
    collide the file stem is appended, ``"name (stem)"``, and any labels still equal are numbered ``#1``, ``#2``.
    Raises :class:`ResultFileError` for an unreadable file or one whose contents are not a usable result.
    """
    settle_counts = _check_positive("settle_counts", settle_counts)
    settle_hold = _check_positive("settle_hold", settle_hold)
    end_window = _check_positive("end_window", end_window)
    results: list[SimulationResult] = []
    sources: list[Path | None] = []
    for item in runs:
        if isinstance(item, SimulationResult):
            results.append(item)
            sources.append(None)
        elif isinstance(item, (str, os.PathLike)):
            results.append(load_result_file(item))
            sources.append(Path(item))
        else:
            raise ValueError(f"runs item {item!r}: must be a path or a SimulationResult")
    if not results:
        raise ValueError("runs is empty: give at least one result")
    names = []
    for i, (res, src) in enumerate(zip(results, sources)):
        name = res.metadata.get("scenario") if isinstance(res.metadata, dict) else None
        names.append(str(name) if name else (src.stem if src is not None else f"run{i + 1}"))
    labels = _unique_labels(names, [None if s is None else s.stem for s in sources])
    metrics = []
    for res, src in zip(results, sources):
        try:
            metrics.append(
                run_metrics(res, settle_counts=settle_counts, settle_hold=settle_hold, end_window=end_window)
            )
        except ValueError as exc:
            if src is None:
                raise
            raise ResultFileError(src, f"not a usable scaralab result: {exc}") from None
    return Comparison(tuple(labels), tuple(metrics), tuple(results), tuple(sources))
