"""Figures of a throughput study: one cycle's timeline per axis, the search's scan of one move, the controllers'
wafers per hour and time per phase, the cycle times over model errors and payloads.

Each function takes plain data (the rows of ``ThroughputResult.timeline()``, arrays) and returns a
:class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .style import CYCLE, REFERENCE_COLOUR, colour_for, plot_style

__all__ = [
    "plot_timeline",
    "plot_scan",
    "plot_scale_grid",
    "plot_controller_cycles",
    "plot_cycle_spread",
    "PHASE_COLOURS",
]

AXES = ("shoulder", "elbow", "wrist", "z")
#: a colour per transfer phase (the timeline's and the phase breakdown's)
PHASE_COLOURS = {
    "approach": CYCLE[0],
    "extend": CYCLE[1],
    "lift": CYCLE[2],
    "lower": CYCLE[4],
    "retract": CYCLE[3],
    "dwell": CYCLE[5],
}


def plot_timeline(rows: Sequence[Mapping], *, title: str = "") -> Figure:
    """A Gantt chart of one cycle: per axis, a bar for every move in which that axis travels (its colour the
    move's phase) followed by a hatched bar for the time until the move is in position (settling and dwell);
    the top row names the transfers' steps."""
    with plot_style():
        fig = Figure(figsize=(10.0, 3.4), layout="constrained")
        ax = fig.subplots()
        for r in rows:
            colour = PHASE_COLOURS.get(r["phase"], CYCLE[6])
            t0, t1, t2 = r["start_s"], r["move_end_s"], r["in_position_s"]
            for a in r["axes"]:
                y = len(AXES) - 1 - AXES.index(a)
                ax.broken_barh([(t0, t1 - t0)], (y - 0.35, 0.7), facecolors=colour, edgecolor="none")
                if t2 > t1:
                    ax.broken_barh(
                        [(t1, t2 - t1)],
                        (y - 0.35, 0.7),
                        facecolors="white",
                        edgecolor=colour,
                        hatch="////",
                        linewidth=0.6,
                    )
        steps = []
        for r in rows:
            step = r["label"].split(" / ")[0]
            if not steps or steps[-1][0] != step:
                steps.append([step, r["start_s"], r["in_position_s"]])
            else:
                steps[-1][2] = r["in_position_s"]
        for k, (step, a, b) in enumerate(steps):
            ax.axvline(a, color=REFERENCE_COLOUR, lw=0.4, alpha=0.5)
            ax.text(0.5 * (a + b), len(AXES) - 0.4 + 0.25 * (k % 2), step, ha="center", va="bottom", fontsize=7)
        ax.set_yticks(range(len(AXES)), list(reversed(AXES)))
        ax.set_ylim(-0.6, len(AXES) + 0.3)
        ax.set_xlabel("time in the cycle [s]")
        ax.grid(axis="y", visible=False)
        handles = [Patch(facecolor=c, label=p) for p, c in PHASE_COLOURS.items() if any(r["phase"] == p for r in rows)]
        handles.append(Patch(facecolor="white", edgecolor=REFERENCE_COLOUR, hatch="////", label="until in position"))
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=len(handles))
        if title:
            ax.set_title(title)
    return fig


def plot_scan(
    scale,
    plane_error,
    z_error,
    feasible,
    reason,
    *,
    plane_tolerance: float,
    z_tolerance: float,
    found: float,
    title: str = "",
) -> Figure:
    """The candidates of one move: the error held for the dwell within the settle window (plane and z, µm)
    against the time scale, feasible candidates filled, each infeasible one marked by its reason; the
    tolerances as lines and the scale found as a vertical line."""
    scale = np.asarray(scale, float)
    order = np.argsort(scale)
    with plot_style():
        fig = Figure(figsize=(6.0, 3.2), layout="constrained")
        ax = fig.subplots()
        for err, tol, name, c in (
            (plane_error, plane_tolerance, "plane", CYCLE[0]),
            (z_error, z_tolerance, "z", CYCLE[1]),
        ):
            e = np.asarray(err, float)[order] * 1e6
            ax.plot(scale[order], np.maximum(e, 1e-3), "-", color=c, lw=0.8, label=f"{name} error held")
            ok = np.asarray(feasible, bool)[order]
            ax.plot(scale[order][ok], np.maximum(e[ok], 1e-3), "o", color=c, ms=3.5)
            ax.plot(scale[order][~ok], np.maximum(e[~ok], 1e-3), "x", color=c, ms=4)
            ax.axhline(tol * 1e6, color=c, lw=0.8, ls="--", label=f"{name} tolerance")
        reasons = np.asarray(reason, object)[order]
        for s, r in zip(scale[order], reasons):
            if r in ("current", "slip"):
                ax.axvspan(s * 0.995, s * 1.005, color=REFERENCE_COLOUR, alpha=0.15)
        ax.axvline(found, color=REFERENCE_COLOUR, lw=1.0, label=f"found: {found:.4g}×")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("time scale k (duration / planned; < 1 faster)")
        ax.set_ylabel("error [µm]")
        ax.legend(ncol=2, fontsize=7)
        if title:
            ax.set_title(title)
    return fig


def plot_scale_grid(
    series: Mapping[str, Mapping[str, tuple]],
    *,
    plane_tolerance: float,
    picks: Mapping[str, Mapping[str, float | None]],
    title: str = "",
) -> Figure:
    """One panel per move: per controller the wafer centre's plane error held for the dwell (µm) against the time
    scale of a fixed grid, ``series[move][controller] = (scales, errors [m], feasible)``; feasible points filled,
    the others crosses (any rule broken), the tolerance dashed and each controller's pick (``picks[move][ctrl]``,
    None: none) ringed."""
    moves = list(series)
    with plot_style():
        fig = Figure(figsize=(3.4 * max(len(moves), 1), 3.2), layout="constrained")
        axes = np.atleast_1d(fig.subplots(1, max(len(moves), 1), sharey=True))
        for ax, move in zip(axes, moves):
            for i, (ctrl, (scales, err, ok)) in enumerate(series[move].items()):
                k = np.asarray(scales, float)
                e = np.asarray(err, float) * 1e6
                ok = np.asarray(ok, bool)
                fin = np.isfinite(e)
                c = colour_for(ctrl, i)
                ax.plot(k[fin], np.maximum(e[fin], 1e-2), "-", color=c, lw=0.9, label=ctrl)
                ax.plot(k[fin & ok], np.maximum(e[fin & ok], 1e-2), "o", color=c, ms=3.5)
                ax.plot(k[fin & ~ok], np.maximum(e[fin & ~ok], 1e-2), "x", color=c, ms=4.5)
                pick = picks.get(move, {}).get(ctrl)
                if pick is not None:
                    j = int(np.argmin(np.abs(k - pick)))
                    if fin[j]:
                        ax.plot([k[j]], [max(e[j], 1e-2)], "o", mfc="none", mec=c, ms=9, mew=1.2)
            ax.axhline(plane_tolerance * 1e6, color=REFERENCE_COLOUR, lw=0.8, ls="--", label="plane tolerance")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("time scale k (< 1 faster)")
            ax.set_title(move, fontsize=9)
        axes[0].set_ylabel("plane error held [µm]")
        axes[-1].legend(fontsize=7)
        if title:
            fig.suptitle(title, fontsize=10)
    return fig


def plot_controller_cycles(
    wafers_per_hour: Mapping[str, float], phase_times: Mapping[str, Mapping[str, float]], *, title: str = ""
) -> Figure:
    """Left: wafers per hour per controller; right: each controller's cycle split by phase (seconds)."""
    names = list(wafers_per_hour)
    with plot_style():
        fig = Figure(figsize=(9.0, 3.2), layout="constrained")
        a1, a2 = fig.subplots(1, 2)
        x = np.arange(len(names))
        a1.bar(x, [wafers_per_hour[n] for n in names], color=[colour_for(n, i) for i, n in enumerate(names)])
        for i, n in enumerate(names):
            a1.text(i, wafers_per_hour[n], f"{wafers_per_hour[n]:.0f}", ha="center", va="bottom", fontsize=8)
        a1.set_xticks(x, [n.replace("_", " ") for n in names], rotation=15)
        a1.set_ylabel("wafers per hour")
        phases = [p for p in PHASE_COLOURS if any(p in phase_times[n] for n in names)]
        bottom = np.zeros(len(names))
        for p in phases:
            v = np.array([phase_times[n].get(p, 0.0) for n in names])
            a2.bar(x, v, bottom=bottom, color=PHASE_COLOURS[p], label=p)
            bottom += v
        a2.set_xticks(x, [n.replace("_", " ") for n in names], rotation=15)
        a2.set_ylabel("time per cycle [s]")
        a2.legend(fontsize=7, ncol=2)
        if title:
            fig.suptitle(title)
    return fig


def plot_cycle_spread(cycle_times, *, nominal: float, margin: float, yield_: float, title: str = "") -> Figure:
    """A histogram of the sampled cycle times (in position at every move), the found cycle and the cycle plus
    the margin for the yield."""
    v = np.asarray(cycle_times, float)
    with plot_style():
        fig = Figure(figsize=(5.0, 3.0), layout="constrained")
        ax = fig.subplots()
        ax.hist(v, bins=max(5, min(30, v.size // 2)), color=CYCLE[0], alpha=0.8)
        ax.axvline(nominal, color=REFERENCE_COLOUR, lw=1.0, label=f"found cycle {nominal:.3f} s")
        ax.axvline(
            nominal + margin,
            color=CYCLE[1],
            lw=1.0,
            ls="--",
            label=f"+ margin for {yield_ * 100:g} %: {margin * 1e3:.1f} ms",
        )
        ax.set_xlabel("cycle time until in position [s]")
        ax.set_ylabel("samples")
        ax.legend(fontsize=7)
        if title:
            ax.set_title(title)
    return fig
