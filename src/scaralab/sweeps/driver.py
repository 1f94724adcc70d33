"""``sweep``: run every sample of a sweep file, chunk by chunk, locally or on a Dask cluster, resumably.

Locally, chunk k runs in one compiled batch across the cores while the main thread builds chunk k + 1 (scenarios,
engine arrays); with a scheduler each chunk is one Dask task. Either way each finished chunk is written to the
output folder atomically before the next result is taken, and ``resume=True`` runs only the chunks still missing.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import store
from .apply import ScenarioFactory
from .runner import STATUS_OK, execute_chunk, prepare_chunk, table_schema
from .spec import SweepSpec, design, load_sweep

__all__ = ["sweep", "SweepResult", "Progress"]

#: progress(done samples, total samples, samples run in this call, seconds since this call started)
Progress = Callable[[int, int, int, float], None]


@dataclass
class SweepResult:
    """The table of a sweep (a pyarrow Table, one row per sample in id order) and where it was written."""

    spec: SweepSpec
    table: Any
    folder: Path | None = None
    files: dict[str, Path] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    ran: int = 0  # samples run by this call (a resume skips finished chunks)
    wall_s: float = 0.0

    @property
    def runs_per_s(self) -> float:
        """Samples per second of this call (baseline runs, if any, not counted separately)."""
        return self.ran / self.wall_s if self.wall_s > 0 else float("nan")

    def column(self, name: str) -> np.ndarray:
        if name not in self.table.column_names:
            raise KeyError(f"column {name!r} is not in the sweep table (columns: {', '.join(self.table.column_names)})")
        return self.table.column(name).to_numpy(zero_copy_only=False)

    def ok(self) -> np.ndarray:
        """Boolean mask of the rows whose run finished (status ``ok``)."""
        return self.column("status") == STATUS_OK


def _resolve(spec: SweepSpec | str | os.PathLike) -> SweepSpec:
    return spec if isinstance(spec, SweepSpec) else load_sweep(spec)


def sweep(
    spec: SweepSpec | str | os.PathLike,
    out: str | os.PathLike | None = None,
    *,
    resume: bool = False,
    workers: int | None = None,
    scheduler: Any = None,
    progress: Progress | None = None,
    csv: bool = False,
    figures: bool = True,
) -> SweepResult:
    """Run the sweep ``spec`` (a :class:`SweepSpec` or a sweep file path).

    ``out``: folder for the chunks, the table, the summary and the figures (None: keep everything in memory).
    ``resume``: continue a sweep in ``out`` from its finished chunks (refused if the sweep file or its scenario
    changed). ``workers``: threads of the compiled batch (default: every core numba may use). ``scheduler``: a Dask
    scheduler address or ``distributed.Client`` (default: the file's ``scheduler``, else run here).
    """
    spec = _resolve(spec)
    started = time.perf_counter()
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers = {workers!r}: must be an integer >= 1")
    if resume and out is None:
        raise ValueError("resume = True needs an output folder (out) to resume from")
    folder = None if out is None else Path(out)
    factory = ScenarioFactory(spec)  # checks every path before anything is written or run
    if folder is not None:
        store.open_folder(folder, spec, resume=resume)
    n_chunks = store.n_chunks(spec)
    done = store.completed_chunks(folder, spec) if folder is not None else set()
    pending = [i for i in range(n_chunks) if i not in done]
    tables: dict[int, Any] = {}
    finished = sum(len(store.chunk_ids(spec, i)) for i in done)
    ran = 0

    def take(index: int, table) -> None:
        nonlocal finished, ran
        if folder is not None:
            store.write_chunk(folder, index, table)
        else:
            tables[index] = table
        finished += table.num_rows
        ran += table.num_rows
        if progress is not None:
            progress(finished, spec.total, ran, time.perf_counter() - started)

    if progress is not None:
        progress(finished, spec.total, 0, 0.0)
    address = scheduler if scheduler is not None else spec.scheduler
    if pending and address is not None:
        from .distributed import run_on_dask

        run_on_dask(spec, pending, address, take)
    elif pending:
        _run_local(spec, factory, pending, take, workers)

    if folder is not None:
        table = store.read_chunks(folder, spec)
    else:
        import pyarrow as pa

        table = pa.concat_tables([tables[i] for i in range(n_chunks)]) if tables else table_schema(spec).empty_table()
    wall = time.perf_counter() - started
    result = SweepResult(spec=spec, table=table, folder=folder, ran=ran, wall_s=wall)
    from .summary import summarize, write_outputs

    result.summary = summarize(result)
    if folder is not None:
        result.files = write_outputs(result, csv=csv, figures=figures)
    return result


def _run_local(spec: SweepSpec, factory: ScenarioFactory, pending: list[int], take, workers: int | None) -> None:
    """Chunk k runs compiled (GIL released) in a helper thread while this thread prepares chunk k + 1."""
    plan = design(spec)
    with ThreadPoolExecutor(max_workers=1) as pool:
        running = None  # (index, future)
        for index in pending:
            try:
                prepared = prepare_chunk(spec, factory, plan, store.chunk_ids(spec, index))
            finally:  # a finished chunk is kept even if preparing the next one fails
                if running is not None:
                    take(running[0], running[1].result())
            running = (index, pool.submit(execute_chunk, spec, prepared, workers=workers))
        if running is not None:
            take(running[0], running[1].result())
