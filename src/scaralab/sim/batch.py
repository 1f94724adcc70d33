"""Many runs at once: ``simulate_many`` runs a list of scenarios across the cores.

The compiled loop releases the GIL, so the runs go to a pool of threads, one per core; each run is exactly the
run ``simulate`` gives (the same code, the same arrays), returned in input order. A run that diverges comes back as
its :class:`SimulationDiverged` (with the partial result attached) instead of stopping the others.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor

from .result import SimulationResult
from .simulate import Engine, Scenario, SimulationDiverged, simulate

__all__ = ["simulate_many", "iter_simulate", "default_workers"]


def default_workers() -> int:
    """The cores this process may use."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, n)


def _one(scenario: Scenario, engine_kind: Engine) -> SimulationResult | SimulationDiverged:
    try:
        return simulate(scenario, engine_kind=engine_kind)
    except SimulationDiverged as exc:
        return exc


def iter_simulate(
    scenarios: Sequence[Scenario],
    *,
    workers: int | None = None,
    engine_kind: Engine = Engine.COMPILED,
    progress: Callable[[int, int], None] | None = None,
) -> Iterator[SimulationResult | SimulationDiverged]:
    """Results of ``scenarios`` in input order, as they complete in order (so a caller can write them in chunks)."""
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers = {workers!r}: must be an integer >= 1")
    total = len(scenarios)
    with ThreadPoolExecutor(max_workers=n) as pool:
        for k, res in enumerate(pool.map(lambda s: _one(s, engine_kind), scenarios)):
            if progress is not None:
                progress(k + 1, total)
            yield res


def simulate_many(
    scenarios: Sequence[Scenario],
    *,
    workers: int | None = None,
    engine_kind: Engine = Engine.COMPILED,
    progress: Callable[[int, int], None] | None = None,
) -> list[SimulationResult | SimulationDiverged]:
    """Run every scenario (``workers`` threads, default one per core); results in input order."""
    return list(iter_simulate(scenarios, workers=workers, engine_kind=engine_kind, progress=progress))
