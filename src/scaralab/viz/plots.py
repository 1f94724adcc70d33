"""Figures of runs and metrics. Each function takes data and returns a :class:`matplotlib.figure.Figure`.

The figures are built on ``matplotlib.figure.Figure`` directly (no pyplot, no window, no global state): save them
with :func:`save_figure` or :func:`figure_png_bytes`. Rotary axes are drawn in the unit asked for, the Z axis
always in µm (error) or mm (position).
"""

from __future__ import annotations

import io
import math
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import Formatter

from ..model.records import JOINT_NAMES
from ..sim.result import SimulationResult
from .style import REFERENCE_COLOUR, colours, plot_style

__all__ = [
    "ANGLE_UNITS",
    "plot_errors",
    "plot_response",
    "plot_metric_bars",
    "plot_curves",
    "plot_drive_signals",
    "save_figure",
    "figure_png_bytes",
    "figure_png_svg_bytes",
    "envelope",
    "MAX_LINE_POINTS",
]

#: Factor from rad to each unit accepted for rotary axes.
ANGLE_UNITS: dict[str, float] = {
    "rad": 1.0,
    "mrad": 1e3,
    "µrad": 1e6,
    "urad": 1e6,
    "deg": 180.0 / math.pi,
    "arcsec": 180.0 / math.pi * 3600.0,
}
_Z_ERROR = ("µm", 1e6)
_Z_POSITION = ("mm", 1e3)


def _axis_indices(axes: Sequence[str]) -> list[int]:
    if isinstance(axes, str):
        axes = (axes,)
    if len(axes) == 0:
        raise ValueError("axes is empty: name at least one of " + ", ".join(JOINT_NAMES))
    out = []
    for a in axes:
        if a not in JOINT_NAMES:
            raise ValueError(f"axes entry {a!r}: must be one of {', '.join(JOINT_NAMES)}")
        out.append(JOINT_NAMES.index(a))
    return out


def _angle_unit(unit: str) -> float:
    if unit not in ANGLE_UNITS:
        raise ValueError(f"unit = {unit!r}: must be one of {', '.join(ANGLE_UNITS)}")
    return ANGLE_UNITS[unit]


_REPEATS = ("-", "-.", ":", (0, (5, 1, 1, 1)))  # line styles of runs that share a colour (same controller)


def _styles(cols: dict[str, str]) -> dict[str, object]:
    seen: dict[str, int] = {}
    out = {}
    for label, c in cols.items():
        out[label] = _REPEATS[seen.get(c, 0) % len(_REPEATS)]
        seen[c] = seen.get(c, 0) + 1
    return out


def _runs(results: Mapping[str, SimulationResult]) -> tuple[list[str], list[SimulationResult], dict[str, str]]:
    if not isinstance(results, Mapping) or len(results) == 0:
        raise ValueError("results: must be a non-empty mapping label -> SimulationResult")
    labels = [str(k) for k in results]
    runs = list(results.values())
    for label, r in zip(labels, runs):
        if not isinstance(r, SimulationResult):
            raise ValueError(f"results[{label!r}] is a {type(r).__name__}: must be a SimulationResult")
    hints = [r.metadata.get("controller") if isinstance(r.metadata, dict) else None for r in runs]
    return labels, runs, colours(labels, [str(h) if h else None for h in hints])


#: decades shown below the largest value on a log-scale error axis (errors at numerical zero, 1e-18 rad, would
#: otherwise stretch the axis over twenty decades)
LOG_DECADES = 6


#: the most points a time-series line is drawn with: beyond it, its min/max envelope over as many buckets as half
#: this (at the figures' 8 in and 150 dpi, more than one bucket a pixel: the picture is the same, every peak kept),
#: so that the PNG and SVG of a 4 kHz run of seconds do not carry tens of thousands of vertices
#: (benchmarks/bench_reproduce.py; tests/test_viz.py)
MAX_LINE_POINTS = 3000


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_LINE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to at most ``max_points`` samples: unchanged if it has no more, else for each of at most
    ``max_points // 2`` consecutive buckets of equal length its minimum and its maximum, in time order (the min/max
    envelope of the line; NaN samples ignored within a bucket)."""
    t, y = np.asarray(t), np.asarray(y)
    n = y.shape[0]
    if n <= max_points:
        return t, y
    size = -(-n // (max_points // 2))  # samples a bucket
    buckets = -(-n // size)  # no bucket left empty
    pad = buckets * size - n
    yy = np.concatenate([y, np.full(pad, np.nan)]).reshape(buckets, size)
    finite = np.isfinite(yy)
    if not finite.all():
        lo_src, hi_src = np.where(finite, yy, np.inf), np.where(finite, yy, -np.inf)
    else:
        lo_src, hi_src = yy, yy
    lo, hi = np.argmin(lo_src, axis=1), np.argmax(hi_src, axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    idx = np.stack([first, second], axis=1) + (np.arange(buckets) * size)[:, None]
    idx = np.minimum(idx.ravel(), n - 1)
    return t[idx], y[idx]


def _line(ax, t, y, *args, **kwargs):
    """``ax.plot`` of a time series through its :func:`envelope`."""
    return ax.plot(*envelope(t, y), *args, **kwargs)


def _log_axis(ax, values: list[np.ndarray], floor: float | None = None) -> None:
    top = max((float(np.nanmax(v)) for v in values if np.any(v > 0)), default=0.0)
    if top > 0:
        ax.set_yscale("log", nonpositive="mask")
        low = top * 10.0**-LOG_DECADES
        if floor is not None and 0.0 < floor < top:
            low = max(low, floor)
        ax.set_ylim(low, top * 2.0)


def _finish(fig: Figure, title: str) -> Figure:
    if title:
        # wrapped to the figure's width (constrained layout makes room for the lines, but never shrinks them)
        chars = max(20, int(fig.get_figwidth() * 10))
        fig.suptitle("\n".join(textwrap.wrap(title, width=chars)))
    return fig


def plot_errors(
    results: Mapping[str, SimulationResult],
    *,
    axes: Sequence[str] = ("shoulder", "elbow", "wrist"),
    title: str = "",
    unit: str = "mrad",
    log: bool = False,
    floor: Mapping[str, float] | None = None,
) -> Figure:
    """Tracking error q_ref − q against time, one subplot per axis, one line per labelled run.

    ``unit`` is that of the rotary axes (``ANGLE_UNITS``); Z is in µm. With ``log=True`` the subplots show |e| on
    a log scale (errors of different controllers differ 10–1000×); zero samples are left out there, and the axis
    spans :data:`LOG_DECADES` decades below its largest value, or down to ``floor[axis]`` [rad; m on Z] where that
    is higher (a tenth of an encoder count, say: below it is quantisation noise).
    """
    labels, runs, cols = _runs(results)
    styles = _styles(cols)
    idx = _axis_indices(axes)
    factor = _angle_unit(unit)
    with plot_style():
        fig = Figure(figsize=(8.0, 1.2 + 2.0 * len(idx)), layout="constrained")
        subs = fig.subplots(len(idx), 1, sharex=True, squeeze=False)[:, 0]
        for ax, j in zip(subs, idx):
            u, f = _Z_ERROR if JOINT_NAMES[j] == "z" else (unit, factor)
            drawn = []
            for label, r in zip(labels, runs):
                e = r.error[:, j] * f
                if log:
                    e = np.abs(e)
                drawn.append(e)
                _line(ax, r.t, e, color=cols[label], linestyle=styles[label], label=label)
            if log:
                low = None if floor is None or JOINT_NAMES[j] not in floor else floor[JOINT_NAMES[j]] * f
                _log_axis(ax, drawn, low)
                ax.set_ylabel(f"|{JOINT_NAMES[j]} error| [{u}]")
            else:
                ax.axhline(0.0, color=REFERENCE_COLOUR, linewidth=0.6)
                ax.set_ylabel(f"{JOINT_NAMES[j]} error [{u}]")
        subs[-1].set_xlabel("time [s]")
        # above the top subplot, one row, outside the data (a legend inside covered the curves of long runs)
        subs[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.02), ncols=min(len(labels), 3), frameon=False)
        return _finish(fig, title)


def plot_response(
    results: Mapping[str, SimulationResult],
    *,
    axes: Sequence[str] = ("shoulder", "elbow", "wrist"),
    title: str = "",
) -> Figure:
    """Per axis (columns) two rows: position against time (reference dashed, then each run) in deg, and the
    tracking error below in mrad (Z: mm and µm)."""
    labels, runs, cols = _runs(results)
    styles = _styles(cols)
    idx = _axis_indices(axes)
    deg, mrad = ANGLE_UNITS["deg"], ANGLE_UNITS["mrad"]
    with plot_style():
        fig = Figure(figsize=(3.4 * len(idx) + 1.0, 5.2), layout="constrained")
        grid = fig.subplots(2, len(idx), sharex=True, squeeze=False)
        for col, j in enumerate(idx):
            name = JOINT_NAMES[j]
            (pu, pf), (eu, ef) = (_Z_POSITION, _Z_ERROR) if name == "z" else (("deg", deg), ("mrad", mrad))
            top, bottom = grid[0, col], grid[1, col]
            ref0 = runs[0]
            _line(top, ref0.t, ref0.q_ref[:, j] * pf, "--", color=REFERENCE_COLOUR, label="reference")
            for label, r in zip(labels[1:], runs[1:]):
                same = r.q_ref.shape == ref0.q_ref.shape and np.allclose(r.q_ref[:, j], ref0.q_ref[:, j])
                if not same:
                    _line(top, r.t, r.q_ref[:, j] * pf, "--", color=cols[label], label=f"{label} reference")
            for label, r in zip(labels, runs):
                _line(top, r.t, r.q[:, j] * pf, color=cols[label], linestyle=styles[label], label=label, alpha=0.9)
                _line(bottom, r.t, r.error[:, j] * ef, color=cols[label], linestyle=styles[label], label=label)
            bottom.axhline(0.0, color=REFERENCE_COLOUR, linewidth=0.6)
            top.set_title(name)
            top.set_ylabel(f"{name} position [{pu}]")
            bottom.set_ylabel(f"{name} error [{eu}]")
            bottom.set_xlabel("time [s]")
        grid[0, 0].legend(loc="best")
        return _finish(fig, title)


#: the drive signals :func:`plot_drive_signals` draws: (series, label) pairs and the unit of a rotary / the Z axis
_DRIVE_SIGNALS = {
    "current": ((("current_cmd", "command"), ("current", "winding")), ("A", "A")),
    "torque": ((("torque_cmd", "command K_t·i_cmd"), ("torque_ff", "feedforward / model")), ("N·m", "N")),
}


def plot_drive_signals(
    result: SimulationResult,
    *,
    signal: str = "current",
    axes: Sequence[str] = JOINT_NAMES,
    title: str = "",
) -> Figure:
    """One run's drive signals against time, one subplot per axis: ``signal = "current"`` (the current command and
    the winding current, A) or ``"torque"`` (the torque command K_t·i_cmd and the decoupling feedforward or
    computed torque; N·m, N on Z)."""
    if signal not in _DRIVE_SIGNALS:
        raise ValueError(f"signal = {signal!r}: must be one of {', '.join(_DRIVE_SIGNALS)}")
    series, (unit, z_unit) = _DRIVE_SIGNALS[signal]
    idx = _axis_indices(axes)
    with plot_style():
        fig = Figure(figsize=(8.0, 1.2 + 2.0 * len(idx)), layout="constrained")
        subs = fig.subplots(len(idx), 1, sharex=True, squeeze=False)[:, 0]
        cols = colours([label for _, label in series])
        for ax, j in zip(subs, idx):
            for (name, label), style in zip(series, ("-", "--")):
                colour = cols[label]
                _line(ax, result.t, getattr(result, name)[:, j], color=colour, linestyle=style, label=label)
            ax.axhline(0.0, color=REFERENCE_COLOUR, linewidth=0.6)
            ax.set_ylabel(f"{JOINT_NAMES[j]} {signal} [{z_unit if JOINT_NAMES[j] == 'z' else unit}]")
        subs[-1].set_xlabel("time [s]")
        subs[0].legend(loc="best")
        return _finish(fig, title)


def plot_metric_bars(
    table: Mapping[str, Mapping[str, float]],
    *,
    ylabel: str,
    title: str = "",
    log: bool = True,
) -> Figure:
    """Grouped bars of ``table[label][group]`` (e.g. label = run, group = axis): one group per axis name, one bar
    per label. NaN values (and, on the log scale, values ≤ 0) get no bar. ``ylabel`` should carry the unit."""
    if not isinstance(table, Mapping) or len(table) == 0:
        raise ValueError("table: must be a non-empty mapping label -> {group: value}")
    labels = [str(k) for k in table]
    groups: list[str] = []
    for row in table.values():
        for g in row:
            if g not in groups:
                groups.append(g)
    if not groups:
        raise ValueError("table has no values: every row is empty")
    cols = colours(labels)
    width = 0.8 / len(labels)
    x = np.arange(len(groups), dtype=float)
    with plot_style():
        fig = Figure(
            figsize=(max(5.0, 1.2 + 1.1 * len(groups) * max(1, len(labels)) ** 0.5), 3.6), layout="constrained"
        )
        ax = fig.subplots()
        rows = []
        for label, row in zip(labels, table.values()):
            v = np.array([float(row.get(g, math.nan)) for g in groups])
            rows.append(np.where(v > 0, v, np.nan) if log else v)
        if log and any(np.any(v > 0) for v in rows):
            ax.set_yscale("log", nonpositive="clip")  # before the bars, so they are drawn up from the axis floor
        for k, (label, v) in enumerate(zip(labels, rows)):
            ax.bar(x - 0.4 + width * (k + 0.5), v, width=width * 0.92, color=cols[label], label=label)
        ax.set_xticks(x, groups)
        ax.set_ylabel(ylabel)
        ax.grid(axis="x", visible=False)
        ax.legend(loc="best")
        return _finish(fig, title)


def _band_pair(name: str, pair, n: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        low, high = pair
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a pair (low, high)") from None
    low = np.broadcast_to(np.asarray(low, dtype=float), (n,))
    high = np.broadcast_to(np.asarray(high, dtype=float), (n,))
    return low, high


def plot_curves(
    x,
    curves: Mapping[str, object],
    *,
    xlabel: str,
    ylabel: str,
    title: str = "",
    logy: bool = False,
    logx: bool = False,
    bands: Mapping[str, tuple[object, object]] | None = None,
    ranges: Mapping[str, tuple[object, object]] | None = None,
    reference_band: tuple | None = None,
    reference_lines: Mapping[str, float] | None = None,
    reference_lines_label: str = "reference",
) -> Figure:
    """Lines ``curves[label]`` against ``x`` (one axes). Optional: shaded ``bands[label] = (low, high)``, in the
    colour of the curve of the same label; ``ranges[label] = (low, high)`` drawn instead as error bars at each point,
    each label's bars shifted a little along x so that the ranges of several curves never cover each other (use
    these for a min–max over seeds); a horizontal ``reference_band = (low, high[, legend label])`` (e.g. a range a
    paper reports); ``reference_lines[label] = y``, a dotted horizontal line in the curve's colour, named once in the
    legend as ``reference_lines_label`` (e.g. "no filter"). Log axes label their ticks as plain numbers (0.5, 6, 20,
    300; no "6×10⁰"). The labels should carry the units."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"x has shape {x.shape}: must be a non-empty 1-D array")
    n = x.size
    if logx and not np.all(x > 0):
        raise ValueError(f"x holds {x.min():g}: a log x axis needs every x > 0")
    if not isinstance(curves, Mapping) or len(curves) == 0:
        raise ValueError("curves: must be a non-empty mapping label -> array")
    ys = {}
    for label, y in curves.items():
        y = np.asarray(y, dtype=float)
        if y.shape != (n,):
            raise ValueError(f"curves[{label!r}] has shape {y.shape}: must be ({n},) like x")
        ys[str(label)] = y
    bands = dict(bands or {})
    ranges = {str(k): _band_pair(f"ranges[{k!r}]", v, n) for k, v in (ranges or {}).items()}
    for k in ranges:
        if k not in ys:
            raise ValueError(f"ranges[{k!r}]: no curve of that label (curves: {', '.join(ys)})")
    cols = colours(list(ys) + [str(k) for k in bands if str(k) not in ys])
    with plot_style():
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.subplots()
        if reference_band is not None:
            if not isinstance(reference_band, (tuple, list)) or len(reference_band) not in (2, 3):
                raise ValueError("reference_band: must be (low, high) or (low, high, label)")
            lo, hi = float(reference_band[0]), float(reference_band[1])
            rlabel = str(reference_band[2]) if len(reference_band) == 3 else "reference"
            ax.axhspan(lo, hi, color=REFERENCE_COLOUR, alpha=0.12, linewidth=0, label=rlabel)
        for label, pair in bands.items():
            low, high = _band_pair(f"bands[{label!r}]", pair, n)
            key = str(label)
            ax.fill_between(
                x, low, high, color=cols[key], alpha=0.2, linewidth=0, label=None if key in ys else f"{key} range"
            )
        shifts = _dodge(x, [k for k in ys if k in ranges], logx)
        for label, y in ys.items():
            xs = shifts.get(label, x)
            ax.plot(xs, y, color=cols[label], marker="o" if n <= 30 else None, markersize=3.5, label=label)
            if label in ranges:
                low, high = ranges[label]
                err = np.vstack([np.clip(y - low, 0, None), np.clip(high - y, 0, None)])
                ax.errorbar(xs, y, yerr=np.nan_to_num(err), fmt="none", ecolor=cols[label], elinewidth=1.0,
                            capsize=2.5, alpha=0.8)  # fmt: skip
        if reference_lines:
            drawn = 0
            for label, yref in reference_lines.items():
                if np.isfinite(yref):
                    ax.axhline(float(yref), color=cols.get(str(label), REFERENCE_COLOUR), linestyle=":", linewidth=1.2)
                    drawn += 1
            if drawn:  # one legend entry for all of them, in the neutral colour: "dotted: <label>"
                ax.plot([], [], color=REFERENCE_COLOUR, linestyle=":", linewidth=1.2,
                        label=f"dotted: {reference_lines_label}")  # fmt: skip
        if logy:
            ax.set_yscale("log", nonpositive="mask")
            _plain_log_ticks(ax.yaxis)
        if logx:
            ax.set_xscale("log")
            _plain_log_ticks(ax.xaxis)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(loc="best")
        return _finish(fig, title)


def _dodge(x: np.ndarray, labels: list[str], logx: bool) -> dict[str, np.ndarray]:
    """x positions of each label's points, spread around x by a fraction of the smallest spacing, so that error
    bars at the same x stand side by side."""
    if len(labels) < 2 or x.size < 1:
        return {}
    base = np.log10(x) if logx else x
    gaps = np.diff(np.unique(base))
    step = 0.12 * (gaps.min() if gaps.size else (abs(base[0]) or 1.0)) / max(len(labels) - 1, 1)
    out = {}
    for k, label in enumerate(labels):
        off = (k - (len(labels) - 1) / 2) * step
        out[label] = 10 ** (base + off) if logx else base + off
    return out


def _plain(v: float) -> str:
    if v <= 0 or not np.isfinite(v):
        return ""
    return f"{v:.4g}" if 1e-3 <= v < 1e5 else f"{v:.0e}"


class _PlainLog(Formatter):
    """Log-axis tick labels as plain numbers ('6', '0.05', '300'; no '6×10⁰'); ``minor``: every one where at most a
    decade is shown, 2 and 5 of each decade where up to three are (decided when drawn, with the final limits). A
    class at module level: figures travel to the drawing processes by pickle."""

    def __init__(self, minor: bool = False):
        self.minor = minor

    def __call__(self, v, pos=None):
        if self.minor:
            lo, hi = self.axis.get_view_interval()
            if not (lo > 0 and hi > 0):
                return ""
            decades = np.log10(hi / lo)
            mantissa = round(v / 10 ** np.floor(np.log10(v) + 1e-9))
            # every minor tick labelled within a decade, 2 and 5 of each decade within three, none beyond
            if decades > 3.0 or (decades > 1.0 and mantissa not in (2, 5)):
                return ""
        return _plain(v)


def _plain_log_ticks(axis) -> None:
    axis.set_major_formatter(_PlainLog())
    axis.set_minor_formatter(_PlainLog(minor=True))


def _stem(stem: str | Path) -> Path:
    stem = Path(stem)
    return stem.with_suffix("") if stem.suffix.lower() in (".png", ".svg") else stem


def save_figure(fig: Figure, stem: str | Path) -> tuple[Path, Path]:
    """Write ``stem.png`` (120 dpi) and ``stem.svg`` (a trailing .png/.svg on ``stem`` is dropped; missing folders
    are created); returns both paths. The figure stays open and usable."""
    base = _stem(stem)
    base.parent.mkdir(parents=True, exist_ok=True)
    png = base.with_name(base.name + ".png")
    svg = base.with_name(base.name + ".svg")
    with plot_style():
        fig.savefig(png, format="png", dpi=120, metadata={"Software": None})
        fig.savefig(svg, format="svg", metadata={"Date": None, "Creator": None})
    return png, svg


def figure_png_bytes(fig: Figure, *, dpi: float = 120) -> bytes:
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    with plot_style():
        fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def figure_png_svg_bytes(fig: Figure, *, dpi: float = 120) -> tuple[bytes, bytes]:
    """The figure as PNG and SVG bytes, laid out once: the layout found for the PNG is frozen for the SVG (the
    constrained-layout pass is about half of a figure's drawing time). The figure keeps the frozen layout."""
    png = figure_png_bytes(fig, dpi=dpi)
    fig.set_layout_engine("none")
    buf = io.BytesIO()
    with plot_style():
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    return png, buf.getvalue()
