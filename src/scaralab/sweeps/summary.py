"""What a sweep says: statistics per metric, the worst samples (each re-runnable by id), the status counts, plots.

Statistics are over the rows whose run finished (status ``ok``); a metric that is NaN in a finished run (a
settling time that never came) is counted in ``nan`` and left out of the statistics. "Worst" is the largest value
(the largest magnitude for the signed ``end_error_rad``; the smallest for a ``decoupling_ratio``, the least gain).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_write_bytes
from ..model.records import JOINT_NAMES
from .runner import STATUS_DIVERGED, STATUS_INVALID, STATUS_OK, metric_columns

__all__ = ["summarize", "write_outputs", "WORST_COLUMN", "PERCENTILES"]

PERCENTILES = (5, 50, 95, 99)
#: the column the worst cases are ranked by
WORST_COLUMN = "tool_peak_error_um"
N_WORST = 10
_LISTED = 20  # ids listed per failure status


def _stats(values: np.ndarray, ids: np.ndarray, worst: str) -> dict[str, Any]:
    """``worst``: "max" (errors, times, torques), "abs" (signed errors) or "min" (decoupling ratios: the smallest
    gain is the worst case)."""
    finite = np.isfinite(values)
    v, i = values[finite], ids[finite]
    out: dict[str, Any] = {"n": int(v.size), "nan": int((~finite).sum())}
    if v.size == 0:
        return out
    key = {"max": v, "abs": np.abs(v), "min": -v}[worst]
    w = int(np.argmax(key))
    out.update(
        mean=float(np.mean(v)),
        std=float(np.std(v, ddof=1)) if v.size > 1 else 0.0,
        min=float(np.min(v)),
        max=float(np.max(v)),
        **{f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES},
        worst=float(v[w]),
        worst_sample=int(i[w]),
    )
    return out


def summarize(result) -> dict:
    """Status counts, statistics of every metric column, the worst samples by :data:`WORST_COLUMN`."""
    spec, table = result.spec, result.table
    ids = table.column("sample").to_numpy()
    status = np.asarray(table.column("status").to_pylist(), dtype=object)
    ok = status == STATUS_OK
    counts = {s: int((status == s).sum()) for s in (STATUS_OK, STATUS_DIVERGED, STATUS_INVALID)}
    failures = {s: [int(x) for x in ids[status == s][:_LISTED]] for s in (STATUS_DIVERGED, STATUS_INVALID) if counts[s]}
    columns = metric_columns()
    if spec.baseline:
        columns += metric_columns("baseline.") + [f"decoupling_ratio.{a}" for a in JOINT_NAMES]
    stats = {}
    for c in columns:
        values = table.column(c).to_numpy(zero_copy_only=False)[ok]
        kind = "min" if c.startswith("decoupling_ratio") else ("abs" if "end_error" in c else "max")
        stats[c] = _stats(values, ids[ok], kind)
    worst = []
    if ok.any():
        key = table.column(WORST_COLUMN).to_numpy(zero_copy_only=False)
        order = [i for i in np.argsort(-np.where(ok & np.isfinite(key), key, -np.inf)) if ok[i]][:N_WORST]
        params = [p.path for p in spec.parameters]
        for i in order:
            row = {"sample": int(ids[i]), "seed": int(table.column("seed")[i].as_py()), WORST_COLUMN: float(key[i])}
            row.update({p: table.column(p)[i].as_py() for p in params})
            row.update({f"peak_error_um.{a}": table.column(f"peak_error_um.{a}")[i].as_py() for a in JOINT_NAMES})
            worst.append(row)
    return {
        "name": spec.name,
        "samples": spec.total,
        "rows": int(table.num_rows),
        "status": counts,
        "failed_samples": failures,
        "parameters": [p.path for p in spec.parameters],
        "baseline": dict(spec.baseline),
        "statistics": stats,
        "worst_by": WORST_COLUMN,
        "worst": worst,
        "ran_in_this_call": result.ran,
        "wall_s": result.wall_s,
        "hash": spec.hash,
    }


def _fmt(x: Any) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return "—" if not math.isfinite(x) else f"{x:.4g}"
    return str(x)


def _markdown(summary: dict, figures: list[Path], folder: Path) -> str:
    s = summary["status"]
    lines = [
        f"# Sweep {summary['name']}",
        "",
        f"{summary['samples']} samples: {s['ok']} ok, {s['diverged']} diverged, {s['invalid']} invalid.",
        f"Parameters: {', '.join(summary['parameters']) or '(none: replicates with their own seeds)'}.",
    ]
    if summary["baseline"]:
        lines.append(f"Baseline: {', '.join(f'{k} = {v!r}' for k, v in summary['baseline'].items())}.")
    for st, ids in summary["failed_samples"].items():
        lines.append(f"{st.capitalize()} samples (first {len(ids)}): {', '.join(map(str, ids))}.")
    lines += ["", "## Statistics of the finished runs", ""]
    head = ["metric", "n", "mean", "std", *(f"p{p}" for p in PERCENTILES), "worst", "worst sample"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, st in summary["statistics"].items():
        if not name.startswith(("peak_error", "rms_error_um", "tool_", "settling", "decoupling", "peak_current")):
            continue
        cells = [name, st["n"], st.get("mean"), st.get("std"), *(st.get(f"p{p}") for p in PERCENTILES)]
        cells += [st.get("worst"), st.get("worst_sample")]
        lines.append("| " + " | ".join(_fmt(c) for c in cells) + " |")
    lines += ["", "Every metric column is in `summary.json` and `samples.parquet`.", ""]
    lines += [f"## Worst samples by {summary['worst_by']}", ""]
    if summary["worst"]:
        keys = list(summary["worst"][0])
        lines += ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
        for row in summary["worst"]:
            lines.append("| " + " | ".join(_fmt(row[k]) for k in keys) + " |")
        lines += ["", "Re-run one with `scaralab sweep rerun DIR ID` (writes its scenario file and `result.npz`).", ""]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{f.stem}]({f.relative_to(folder).as_posix()})" for f in figures]
    return "\n".join(lines) + "\n"


def write_outputs(result, *, csv: bool = False, figures: bool = True) -> dict[str, Path]:
    """samples.parquet, summary.json, summary.md, figures/*.png (and samples.csv) in the result's folder."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder = Path(result.folder)
    files: dict[str, Path] = {}
    sink = pa.BufferOutputStream()
    pq.write_table(result.table, sink)
    files["samples"] = atomic_write_bytes(folder / "samples.parquet", sink.getvalue().to_pybytes())
    if csv:
        import pyarrow.csv as pacsv

        sink = pa.BufferOutputStream()
        pacsv.write_csv(result.table, sink)
        files["csv"] = atomic_write_bytes(folder / "samples.csv", sink.getvalue().to_pybytes())
    made: list[Path] = []
    if figures:
        made = _figures(result, folder / "figures")
    files["summary_json"] = atomic_write_bytes(
        folder / "summary.json", json.dumps(_jsonable(result.summary), indent=2, allow_nan=False).encode()
    )
    files["summary_md"] = atomic_write_bytes(folder / "summary.md", _markdown(result.summary, made, folder).encode())
    for f in made:
        files[f"figure:{f.stem}"] = f
    return files


def _figures(result, folder: Path) -> list[Path]:
    """Histograms of the peak tool-point error per axis, the tool error against each numeric parameter, and (with
    a baseline) the decoupling ratio's distribution, as PNG files."""
    from ..viz.plots import figure_png_bytes
    from ..viz.sweep_plots import plot_histograms, plot_metric_vs_parameters, plot_ratio_distribution

    table, spec = result.table, result.spec
    ok = np.asarray(table.column("status").to_pylist(), dtype=object) == STATUS_OK

    def col(name: str) -> np.ndarray:
        return table.column(name).to_numpy(zero_copy_only=False)[ok]

    n_ok = int(ok.sum())
    figs = {
        "peak_error_um": plot_histograms(
            {a: col(f"peak_error_um.{a}") for a in JOINT_NAMES},
            xlabel="peak error at the tool [µm]",
            title=f"{spec.name}: peak following error per axis, {n_ok} finished runs",
        )
    }
    numeric = {}
    for p in spec.parameters:
        values = table.column(p.path).to_pylist()
        if len(set(values)) > 1 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            numeric[p.path] = np.asarray(values, dtype=float)[ok]
    if numeric:
        figs["tool_error_vs_parameters"] = plot_metric_vs_parameters(
            col(WORST_COLUMN), numeric, ylabel="peak XY tool error [µm]", title=f"{spec.name}: tool error vs parameter"
        )
    if spec.baseline:
        overrides = ", ".join(f"{k} = {v}" for k, v in spec.baseline.items())
        figs["decoupling_ratio"] = plot_ratio_distribution(
            {a: col(f"decoupling_ratio.{a}") for a in JOINT_NAMES},
            title=f"{spec.name}: decoupling ratio (baseline: {overrides})",
        )
    out = []
    for stem, fig in figs.items():
        out.append(atomic_write_bytes(folder / f"{stem}.png", figure_png_bytes(fig)))
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
