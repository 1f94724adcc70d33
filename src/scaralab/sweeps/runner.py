"""Running chunks of a sweep: build each sample's scenario, run the chunk in one compiled batch, tabulate.

A chunk's table has one row per sample (see ``docs/sweeps.md`` for the columns): its id and seed, the value of
every parameter, the status (``ok``, ``diverged`` with the time and axis, ``invalid`` with the message), and the
metrics of :func:`scaralab.analysis.run_metrics` named ``<field>.<axis>`` plus ``tool_peak_error_um`` and
``tool_rms_error_um``. With a baseline the same metrics of the baseline run follow as ``baseline.<name>``, and
``decoupling_ratio.<axis>`` = baseline peak error / sample peak error. With drive safety functions in the scenario
(``[safety]``), ``safety_events`` counts a run's safety events and ``first_event``, ``first_event_time_s`` and
``first_event_axis`` name the first (empty without safety functions or without events).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.metrics import AXIS_METRIC_FIELDS, encoder_quanta, link_lengths
from ..errors import ScaralabError
from ..model.records import JOINT_NAMES
from ..sim import engine
from ..sim.safety import safety_events
from ..sim.simulate import divergence_message, prepare_run, reference_arrays
from .apply import ScenarioFactory
from .kernel import BatchArrays
from .spec import Design, SweepSpec

__all__ = [
    "metric_columns",
    "table_schema",
    "PreparedChunk",
    "prepare_chunk",
    "execute_chunk",
    "run_chunk",
    "STATUS_OK",
    "STATUS_DIVERGED",
    "STATUS_INVALID",
]

STATUS_OK = "ok"
STATUS_DIVERGED = "diverged"
STATUS_INVALID = "invalid"
_SAMPLE_ERRORS = (ScaralabError, ValueError, ArithmeticError)


def metric_columns(prefix: str = "") -> list[str]:
    """``<field>.<axis>`` for every AxisMetrics field and axis, then the two tool columns."""
    cols = [f"{prefix}{f}.{a}" for f in AXIS_METRIC_FIELDS for a in JOINT_NAMES]
    return cols + [f"{prefix}tool_peak_error_um", f"{prefix}tool_rms_error_um"]


def _status_columns(prefix: str = "") -> list[str]:
    return [f"{prefix}status", f"{prefix}message", f"{prefix}diverged_time_s", f"{prefix}diverged_axis"]


def event_columns(prefix: str = "") -> list[str]:
    """The safety-event columns: count, and the first event's name, time and axis."""
    names = ("safety_events", "first_event", "first_event_time_s", "first_event_axis")
    return [f"{prefix}{n}" for n in names]


def _value_type(values: Sequence[Any]) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int64"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return "double"
    return "string"


def table_schema(spec: SweepSpec):
    """The pyarrow schema of a sweep's table (the same for every chunk)."""
    import pyarrow as pa

    types = {"bool": pa.bool_(), "int64": pa.int64(), "double": pa.float64(), "string": pa.string()}
    fields = [pa.field("sample", pa.int64()), pa.field("seed", pa.int64())]
    for p in spec.parameters:
        kind = _value_type(p.values) if (p.is_grid or p.distribution == "choice") else "double"
        fields.append(pa.field(p.path, types[kind]))

    def block(prefix: str):
        out = [pa.field(f"{prefix}status", pa.string()), pa.field(f"{prefix}message", pa.string())]
        out += [pa.field(f"{prefix}diverged_time_s", pa.float64()), pa.field(f"{prefix}diverged_axis", pa.string())]
        n_ev, first, t_first, ax_first = event_columns(prefix)
        out += [pa.field(n_ev, pa.int64()), pa.field(first, pa.string())]
        out += [pa.field(t_first, pa.float64()), pa.field(ax_first, pa.string())]
        return out + [pa.field(c, pa.float64()) for c in metric_columns(prefix)]

    fields += block("")
    if spec.baseline:
        fields += block("baseline.")
        fields += [pa.field(f"decoupling_ratio.{a}", pa.float64()) for a in JOINT_NAMES]
    return pa.schema(fields)


@dataclass
class _Slot:
    """Where one run of the chunk (sample or baseline) sits: its batch and row, or why it could not run."""

    batch: BatchArrays | None = None
    row: int = -1
    invalid: str = ""
    runaway: np.ndarray | None = None
    h: float = 0.0


@dataclass
class PreparedChunk:
    """A chunk ready to run: its sample ids, their values, and the runs grouped by plant model."""

    ids: list[int]
    seeds: list[int]
    values: dict[str, list]
    slots: list[list[_Slot]]  # per sample: [main] or [main, baseline]
    batches: dict[tuple[int, str], BatchArrays] = field(default_factory=dict)
    settle: tuple[float, float, float] = (20.0, 0.05, 0.05)


def prepare_chunk(spec: SweepSpec, factory: ScenarioFactory, plan: Design, ids: Sequence[int]) -> PreparedChunk:
    """Build the scenarios and engine arrays of samples ``ids`` (Python work; the compiled part is
    :func:`execute_chunk`). An invalid sample is recorded with its message, never raised."""
    refs: dict[str, tuple] = {}
    rows = [plan.row(int(i)) for i in ids]
    values = {p.path: [r[p.path] for r in rows] for p in spec.parameters}
    seeds = [plan.seed(int(i)) for i in ids]
    chunk = PreparedChunk(
        ids=[int(i) for i in ids],
        seeds=seeds,
        values=values,
        slots=[],
        settle=(spec.settle_counts, spec.settle_hold, spec.end_window),
    )
    variants = [{}] + ([dict(spec.baseline)] if spec.baseline else [])
    for k, row in enumerate(rows):
        slots = []
        for extra in variants:
            slot = _Slot()
            try:
                sc, key = factory.build({**row, **extra}, seed=seeds[k])
                if key not in refs:
                    refs[key] = reference_arrays(sc)
                run = prepare_run(sc, reference=refs[key])
                batch = chunk.batches.get((run.model, run.law))
                if batch is None:
                    batch = chunk.batches[run.model, run.law] = BatchArrays(run.model, run.law)
                slot.row = batch.add(
                    run,
                    ref_key=key,
                    quanta=encoder_quanta(sc.robot),
                    lengths=link_lengths(sc.robot),
                    move_end=float(sc.trajectory.duration),
                )
                slot.batch, slot.runaway, slot.h = batch, run.runaway, run.h
            except _SAMPLE_ERRORS as exc:
                slot.invalid = str(exc) or type(exc).__name__
            slots.append(slot)
        chunk.slots.append(slots)
    return chunk


def execute_chunk(spec: SweepSpec, chunk: PreparedChunk, *, workers: int | None = None):
    """Run a prepared chunk (one compiled call per plant model) and return its rows as a pyarrow Table."""
    import pyarrow as pa

    results = {id(b): b.execute(chunk.settle, workers=workers) for b in chunk.batches.values() if len(b)}
    cols: dict[str, list] = {"sample": chunk.ids, "seed": chunk.seeds}
    cols.update(chunk.values)
    prefixes = [""] + (["baseline."] if spec.baseline else [])
    n_metrics = len(AXIS_METRIC_FIELDS) * 4
    for v, prefix in enumerate(prefixes):
        status, message, t_div, ax_div = [], [], [], []
        n_ev, ev_kind, ev_time, ev_axis = [], [], [], []
        metrics = np.full((len(chunk.ids), n_metrics + 2), np.nan)
        for k, slots in enumerate(chunk.slots):
            slot = slots[v]
            events = []
            if slot.batch is not None:
                out, tool, fail, _, safety = results[id(slot.batch)]
                if safety is not None:
                    events = safety_events(safety[slot.row], slot.h)
            n_ev.append(len(events))
            ev_kind.append(events[0].kind if events else "")
            ev_time.append(events[0].time if events else math.nan)
            ev_axis.append(events[0].axis if events else "")
            if slot.batch is None:
                status.append(STATUS_INVALID)
                message.append(slot.invalid)
                t_div.append(math.nan)
                ax_div.append("")
                continue
            st = int(fail[slot.row, 0])
            if st == engine.STATUS_OK:
                status.append(STATUS_OK)
                message.append("")
                t_div.append(math.nan)
                ax_div.append("")
                # out[r] is (4 axes, fields): columns run field-major, axis-minor
                metrics[k, :n_metrics] = out[slot.row].T.ravel()
                metrics[k, n_metrics:] = tool[slot.row]
            else:
                tick, axis, value = int(fail[slot.row, 1]), int(fail[slot.row, 2]), float(fail[slot.row, 3])
                t_fail = tick * slot.h
                status.append(STATUS_DIVERGED)
                message.append(divergence_message(st, axis, value, t_fail, slot.runaway))
                t_div.append(t_fail)
                ax_div.append(JOINT_NAMES[axis])
        cols[f"{prefix}status"] = status
        cols[f"{prefix}message"] = message
        cols[f"{prefix}diverged_time_s"] = t_div
        cols[f"{prefix}diverged_axis"] = ax_div
        for name, col in zip(event_columns(prefix), (n_ev, ev_kind, ev_time, ev_axis)):
            cols[name] = col
        for c, name in enumerate(metric_columns(prefix)):
            cols[name] = metrics[:, c]
    if spec.baseline:
        for a in JOINT_NAMES:
            base = np.asarray(cols[f"baseline.peak_error_rad.{a}"])
            main = np.asarray(cols[f"peak_error_rad.{a}"])
            with np.errstate(divide="ignore", invalid="ignore"):
                cols[f"decoupling_ratio.{a}"] = base / main
    schema = table_schema(spec)
    return pa.table({f.name: pa.array(cols[f.name], type=f.type) for f in schema}, schema=schema)


def run_chunk(spec: SweepSpec, ids: Sequence[int], *, workers: int | None = None, plan: Design | None = None):
    """Prepare and execute samples ``ids`` of ``spec`` in this process (what a Dask task runs); ``plan`` defaults
    to the design of just these ids."""
    from .spec import design

    plan = design(spec, ids) if plan is None else plan
    factory = ScenarioFactory(spec)
    return execute_chunk(spec, prepare_chunk(spec, factory, plan, ids), workers=workers)
