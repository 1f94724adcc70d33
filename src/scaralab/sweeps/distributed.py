"""Sweeps on a Dask distributed cluster: one task per chunk, results streamed back and written as they come.

Each task rebuilds the design from the sweep (a pure function of the file) and runs its chunk with the batched
compiled engine on as many threads as the worker has (``dask worker --nthreads N``). The compiled kernels come
from numba's on-disk cache of the installed package: a worker process loads them with its first task (about a
second) and keeps them for the rest; only a machine that never ran scaralab compiles them once. A task whose worker
is lost is run again (``retries``) by the scheduler.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from .spec import SweepSpec

__all__ = ["run_on_dask", "chunk_task", "RETRIES"]

RETRIES = 3


def chunk_task(spec: SweepSpec, index: int):
    """What one Dask task runs: chunk ``index`` of ``spec``, on the worker's threads; returns its table."""
    from .runner import run_chunk
    from .store import chunk_ids

    threads = None
    try:
        from distributed import get_worker

        threads = int(get_worker().state.nthreads)
    except (ImportError, ValueError, AttributeError):
        threads = None
    return run_chunk(spec, chunk_ids(spec, index), workers=threads)


def run_on_dask(spec: SweepSpec, pending: Sequence[int], scheduler: Any, take: Callable[[int, Any], None]) -> None:
    """Submit every pending chunk to ``scheduler`` (an address such as ``tcp://host:8786`` or a
    ``distributed.Client``) and hand each finished table to ``take(index, table)`` as it arrives."""
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - distributed is a dependency
        raise RuntimeError("running on a Dask cluster needs the 'distributed' package") from exc
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout="20s") if own else scheduler
    except OSError as exc:
        raise ConnectionError(f"scheduler = {scheduler!r}: cannot connect to the Dask scheduler: {exc}") from None
    try:
        prefix = f"scaralab-sweep-{spec.hash[:16]}"
        futures = {
            client.submit(chunk_task, spec, i, key=f"{prefix}-{i}", retries=RETRIES, pure=False): i for i in pending
        }
        for fut in as_completed(futures):
            take(futures[fut], fut.result())
    finally:
        if own:
            client.close()
