"""``scaralab compare``: servo metrics of saved runs side by side, and a plot of their tracking errors."""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from ..analysis.compare import Comparison, compare_runs
from ..errors import ScaralabError
from ..model.records import JOINT_NAMES
from ._common import fail


def _unit(axis: str) -> tuple[str, float, str]:
    """Error unit, factor from SI, effort unit."""
    return ("µm", 1e6, "N") if axis == "z" else ("mrad", 1e3, "N·m")


def _settling(v: float) -> str:
    return "not settled" if math.isnan(v) else f"{v * 1e3:.1f} ms"


def _ratio(v: float) -> str:
    if math.isnan(v):
        return "–"
    return "∞" if math.isinf(v) else f"{v:.3g}×"


def metrics_table(cmp: Comparison) -> Table:
    """One row per run and axis: the figures of :class:`scaralab.analysis.AxisMetrics` a drive engineer reads."""
    m0 = cmp.metrics[0]
    band = f"±{m0.settle_counts:g} counts, hold {m0.settle_hold_s * 1e3:g} ms"
    t = Table(
        "run",
        "axis",
        "peak |e|",
        "rms e",
        "peak |e| counts",
        "rms e counts",
        escape("peak at tool [µm]"),
        escape("rms at tool [µm]"),
        "end e",
        escape(f"settling [{band}]"),
        "peak |τ|",
        title="tracking error, q_ref − q (end e: mean over the last "
        f"{m0.end_window_s * 1e3:g} ms; settling from the move end)",
    )
    for k, (label, m) in enumerate(zip(cmp.labels, cmp.metrics)):
        for j, axis in enumerate(JOINT_NAMES):
            a = m.axes[axis]
            u, f, eff = _unit(axis)
            t.add_row(
                escape(label) if j == 0 else "",
                axis,
                f"{a.peak_error_rad * f:.4g} {u}",
                f"{a.rms_error_rad * f:.4g} {u}",
                f"{a.peak_error_counts:.4g}",
                f"{a.rms_error_counts:.4g}",
                f"{a.peak_error_um:.4g}",
                f"{a.rms_error_um:.4g}",
                f"{a.end_error_rad * f:.3g} {u}",
                _settling(a.settling_time_s),
                f"{a.peak_torque_nm:.4g} {eff}",
                end_section=(j == len(JOINT_NAMES) - 1 and k < len(cmp.labels) - 1),
            )
    return t


def ratio_table(cmp: Comparison) -> Table:
    """Peak and RMS error of the first run divided by each other run's, per axis."""
    base = cmp.labels[0]
    t = Table("run", *JOINT_NAMES, title=f"error ratio {escape(base)} / run (peak, rms): > 1 = run is better")
    peak, rms = cmp.ratios("peak_error_rad"), cmp.ratios("rms_error_rad")
    for label in cmp.labels[1:]:
        t.add_row(escape(label), *[f"{_ratio(peak[label][a])}, {_ratio(rms[label][a])}" for a in JOINT_NAMES])
    return t


def compare(
    runs: list[Path] = typer.Argument(..., help="Saved results (.npz, from `scaralab simulate --out`)."),
    plot: Path = typer.Option(Path("compare.png"), "--plot", "-p", help="Error plot (.png; an .svg is written too)."),
    no_plot: bool = typer.Option(False, "--no-plot", help="Do not write the error plot."),
    log: bool = typer.Option(False, "--log", help="Plot |e| on a log scale."),
    settle_counts: float = typer.Option(20.0, "--settle-counts", help="Settling band: ± this many encoder counts."),
    settle_hold: float = typer.Option(0.05, "--settle-hold", help="Time the error must stay in the band [s]."),
) -> None:
    """Compare saved runs: per axis peak/RMS error (SI, encoder counts, µm at the tool), end error, settling time,
    peak torque; writes a plot of the tracking errors."""
    for name, value in (("--settle-counts", settle_counts), ("--settle-hold", settle_hold)):
        if not (math.isfinite(value) and value > 0):
            fail(ValueError(f"{name} = {value:g}: must be finite and > 0"))
    try:
        cmp = compare_runs(runs, settle_counts=settle_counts, settle_hold=settle_hold)
    except (ScaralabError, ValueError) as exc:
        fail(exc)
    con = Console()
    con.print(metrics_table(cmp))
    for label, m in zip(cmp.labels, cmp.metrics):
        con.print(
            f"{label}: tool XY error peak {m.tool_peak_error_um:.4g} µm, rms {m.tool_rms_error_um:.4g} µm "
            f"(move end {m.move_end_s:.4g} s)",
            markup=False,
            highlight=False,
        )
    if len(cmp) > 1:
        con.print(ratio_table(cmp))
    if not no_plot:
        from ..viz import plot_errors, save_figure

        title = "tracking error q_ref − q" + (" (|e|, log scale)" if log else "")
        try:
            fig = plot_errors(dict(zip(cmp.labels, cmp.results)), title=title, log=log)
            png, svg = save_figure(fig, plot)
        except (OSError, ValueError) as exc:
            fail(ScaralabError(f"{plot}: cannot write the plot: {exc}"))
        con.print(f"saved the error plot to {png} and {svg}", markup=False, highlight=False)
