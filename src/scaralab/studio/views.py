"""The studio's answers as plain JSON data: the fields, the margins table, and Plotly figures (data and layout, which
the page hands to ``Plotly.react`` as they are; no plotting code of its own)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.records import JOINT_NAMES
from .engine import SCOPE_SIGNALS, LoopView, MoveView, WorkspaceView
from .model import Tuning, fields_of

__all__ = [
    "number",
    "fields_json",
    "loops_json",
    "bode_figure",
    "move_json",
    "move_figure",
    "workspace_json",
    "COLOURS",
]

#: One colour per response (L, S, T) and per axis: the tab10 palette the report's figures use.
COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")


def number(x: float) -> float | str | None:
    """A float for JSON: finite as it is, ±inf as the strings "inf"/"-inf", NaN as None."""
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def fields_json(tuning: Tuning) -> list[dict[str, Any]]:
    return [f.to_json() for f in fields_of(tuning)]


def loops_json(view: LoopView) -> dict[str, Any]:
    """The margins of every axis with their pass/fail against the spec, the stability verdict and its radius."""
    axes = []
    for a in view.axes:
        axes.append(
            {
                "name": a.name,
                "gain_margin_db": number(a.gain_margin_db),
                "phase_margin_deg": number(a.phase_margin_deg),
                "delay_margin_ms": number(a.delay_margin_s * 1e3),
                "peak_sensitivity": number(a.peak_sensitivity),
                "crossover_hz": number(a.crossover_hz),
                "passes": dict(a.passes),
            }
        )
    return {
        "stable": bool(view.stable),
        "spectral_radius": float(view.spectral_radius),
        "q_deg": [math.degrees(float(x)) for x in view.q[:3]],
        "axes": axes,
        "seconds": view.seconds,
    }


def _db(x: np.ndarray) -> list[float]:
    return np.round(20.0 * np.log10(np.maximum(np.abs(x), 1e-300)), 4).tolist()


#: Every how many points of the analysis grid the Bode plot draws (the margins use every point): 350 of the 700
#: log-spaced points, 1.5 % apart, halve what the page receives and draws.
PLOT_STRIDE = 2


def plot_indices(n: int) -> np.ndarray:
    """The grid points the Bode plot draws: every :data:`PLOT_STRIDE`-th and the last."""
    return np.unique(np.r_[np.arange(0, n, PLOT_STRIDE), n - 1])


def bode_figure(view: LoopView) -> dict[str, Any]:
    """Bode of L (magnitude and phase), S and T (magnitude) per axis: four columns (shoulder, elbow, wrist, Z), the
    magnitude [dB] above and the phase of L [deg] below, frequency [Hz] on a log axis (:func:`plot_indices` of the
    grid)."""
    idx = plot_indices(view.w.size)
    f = np.round(view.w[idx] / (2 * math.pi), 6).tolist()
    data: list[dict[str, Any]] = []
    layout: dict[str, Any] = {
        "margin": {"l": 50, "r": 10, "t": 28, "b": 40},
        "showlegend": True,
        "legend": {"orientation": "h", "x": 0, "y": 1.12},
        "annotations": [],
        "uirevision": "bode",
    }
    gap = 0.035
    width = (1.0 - 3 * gap) / 4
    for j, axis in enumerate(view.axes):
        n = j + 1
        x0 = j * (width + gap)
        xa, ya, yp = f"x{2 * n - 1}", f"y{2 * n - 1}", f"y{2 * n}"
        xb = f"x{2 * n}"
        layout[f"xaxis{2 * n - 1}"] = {"type": "log", "domain": [x0, x0 + width], "anchor": ya,
                                       "showticklabels": False}  # fmt: skip
        if n > 1:  # every frequency axis zooms with the first
            layout[f"xaxis{2 * n - 1}"]["matches"] = "x"
        layout[f"yaxis{2 * n - 1}"] = {"domain": [0.45, 1.0], "anchor": xa, "range": [-60, 40],
                                       **({"title": {"text": "dB"}} if j == 0 else {})}  # fmt: skip
        layout[f"xaxis{2 * n}"] = {"type": "log", "domain": [x0, x0 + width], "anchor": yp, "matches": "x",
                                   "title": {"text": "Hz"}}  # fmt: skip
        layout[f"yaxis{2 * n}"] = {"domain": [0.0, 0.4], "anchor": xb,
                                   **({"title": {"text": "∠L [deg]"}} if j == 0 else {})}  # fmt: skip
        layout["annotations"].append({"text": axis.name, "xref": "paper", "yref": "paper", "x": x0 + width / 2,
                                      "y": 1.0, "yanchor": "bottom", "showarrow": False})  # fmt: skip
        for k, (label, resp) in enumerate((("L", axis.open_loop), ("S", axis.sensitivity),
                                            ("T", axis.complementary))):  # fmt: skip
            data.append({"type": "scatter", "mode": "lines", "x": f, "y": _db(resp[idx]), "xaxis": xa, "yaxis": ya,
                         "name": label, "legendgroup": label, "showlegend": j == 0,
                         "line": {"color": COLOURS[k], "width": 1.5}})  # fmt: skip
        phase = np.degrees(np.unwrap(np.angle(axis.open_loop)))[idx]
        phase = phase - 360.0 * np.ceil(phase[0] / 360.0)  # the low-frequency phase in (−360°, 0°]
        # a fixed range in steps of 90°: a small gain change leaves it as it is, and Plotly redraws no axis
        layout[f"yaxis{2 * n}"]["range"] = [
            90.0 * math.floor(np.min(phase) / 90.0),
            90.0 * math.ceil(np.max(phase) / 90.0),
        ]
        layout[f"yaxis{2 * n}"]["dtick"] = 90
        data.append({"type": "scatter", "mode": "lines", "x": f, "y": np.round(phase, 3).tolist(), "xaxis": xb,
                     "yaxis": yp, "name": "∠L", "legendgroup": "L", "showlegend": False,
                     "line": {"color": COLOURS[0], "width": 1.5}})  # fmt: skip
    return {"data": data, "layout": layout}


def _scale(axis: str) -> tuple[float, str]:
    return (1e6, "µm") if axis == "z" else (1e6, "µrad")


#: The handoff tolerance the wafer view starts with [µm]: a user setting (a station's placement tolerance; wafer
#: handlers commonly state ±0.1 mm), changed on the page.
HANDOFF_TOLERANCE_UM = 100.0


def wafer_json(view: MoveView, tolerance_um: float = HANDOFF_TOLERANCE_UM, *, points: int = 1500) -> dict[str, Any]:
    """The wafer centre's error in the plane: its reference path [mm] coloured by |error| [µm] with the worst point
    marked, and |error| over time against the handoff tolerance band; the worst point and the time outside the band
    at the end of the move (after the reference stops)."""
    tol = float(tolerance_um)
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tolerance_um = {tolerance_um!r}: the handoff tolerance must be a finite number > 0 [µm]")
    mag = np.hypot(view.wafer_error[:, 0], view.wafer_error[:, 1]) * 1e6
    k = int(np.argmax(mag))
    step = max(1, view.t.size // points)
    path = view.wafer_path * 1e3
    moving = np.flatnonzero(np.any(np.abs(np.diff(path, axis=0)) > 0, axis=1))
    t_end = float(view.t[moving[-1] + 1]) if moving.size else float(view.t[0])
    # from when on, after the reference stops, the error stays inside the band (None: still outside at the end)
    outside = np.flatnonzero((view.t >= t_end) & (mag > tol))
    if not outside.size:
        settled = t_end
    elif outside[-1] + 1 < view.t.size:
        settled = float(view.t[outside[-1] + 1])
    else:
        settled = None
    t = np.round(view.t[::step], 6).tolist()
    data = [
        {"type": "scatter", "mode": "markers", "x": np.round(path[::step, 0], 4).tolist(),
         "y": np.round(path[::step, 1], 4).tolist(), "xaxis": "x", "yaxis": "y", "name": "reference path",
         "marker": {"size": 4, "color": np.round(mag[::step], 3).tolist(), "colorscale": "Viridis",
                    "colorbar": {"title": {"text": "|e| [µm]"}, "x": 0.42, "thickness": 14}}, "showlegend": False},
        {"type": "scatter", "mode": "markers", "x": [round(float(path[k, 0]), 4)], "y": [round(float(path[k, 1]), 4)],
         "xaxis": "x", "yaxis": "y", "name": f"worst {mag[k]:.1f} µm at {view.t[k]:.3f} s",
         "marker": {"symbol": "star", "size": 14, "color": "#d62728"}},
        {"type": "scatter", "mode": "lines", "x": t, "y": np.round(mag[::step], 3).tolist(), "xaxis": "x2",
         "yaxis": "y2", "name": "|e| wafer centre", "line": {"color": COLOURS[0], "width": 1.2}},
        {"type": "scatter", "mode": "lines", "x": [t[0], t[-1]], "y": [tol, tol], "xaxis": "x2", "yaxis": "y2",
         "name": f"handoff tolerance {tol:g} µm", "line": {"color": "#2ca02c", "dash": "dash"}},
        {"type": "scatter", "mode": "markers", "x": [round(float(view.t[k]), 6)], "y": [round(float(mag[k]), 3)],
         "xaxis": "x2", "yaxis": "y2", "showlegend": False,
         "marker": {"symbol": "star", "size": 12, "color": "#d62728"}},
    ]  # fmt: skip
    layout = {
        "margin": {"l": 60, "r": 10, "t": 30, "b": 40}, "legend": {"orientation": "h", "x": 0.5, "y": 1.0,
                                                                    "yanchor": "bottom"},
        "xaxis": {"domain": [0.0, 0.38], "title": {"text": "x [mm]"}, "anchor": "y"},
        "yaxis": {"title": {"text": "y [mm]"}, "scaleanchor": "x", "anchor": "x"},
        "xaxis2": {"domain": [0.6, 1.0], "title": {"text": "t [s]"}, "anchor": "y2"},
        "yaxis2": {"title": {"text": "|e| [µm]"}, "anchor": "x2", "rangemode": "tozero"},
        "uirevision": "wafer",
    }  # fmt: skip
    return {
        "figure": {"data": data, "layout": layout},
        "worst_um": float(mag[k]),
        "worst_t": float(view.t[k]),
        "worst_xy_mm": [float(path[k, 0]), float(path[k, 1])],
        "tolerance_um": tol,
        "reference_end_s": t_end,
        "inside_from_s": settled,
    }


def move_json(view: MoveView, *, signals=None, pinned: MoveView | None = None,
              tolerance_um: float = HANDOFF_TOLERANCE_UM) -> dict[str, Any]:  # fmt: skip
    """The simulated move's figures per axis (µrad, µm for Z; with ``pinned``, tuning A's beside them) and the scope
    figure of ``signals`` (names of :data:`~scaralab.studio.engine.SCOPE_SIGNALS`; default the following error)."""
    rows = []
    for j, axis in enumerate(JOINT_NAMES):
        f, unit = _scale(axis)
        row = {"name": axis, "unit": unit, "max_error": view.max_error[j] * f, "rms_error": view.rms_error[j] * f,
               "final_error": view.final_error[j] * f}  # fmt: skip
        if pinned is not None:
            row["a_max_error"] = pinned.max_error[j] * f
        rows.append(row)
    chosen = _signals(signals)
    return {"axes": rows, "diverged": view.diverged, "seconds": view.seconds, "signals": list(SCOPE_SIGNALS),
            "shown": chosen, "pinned": pinned is not None, "wafer": wafer_json(view, tolerance_um),
            "figure": move_figure(view, signals=chosen, pinned=pinned)}  # fmt: skip


def _signals(signals) -> list[str]:
    if not signals:
        return [next(iter(SCOPE_SIGNALS))]
    bad = [s for s in signals if s not in SCOPE_SIGNALS]
    if bad:
        raise ValueError(f"signals: {bad[0]!r} is not a signal of a run (the signals: {', '.join(SCOPE_SIGNALS)})")
    return list(dict.fromkeys(signals))


def move_figure(view: MoveView, *, signals=None, pinned: MoveView | None = None, points: int = 1500) -> dict[str, Any]:
    """The scope: each of ``signals`` of the three rotary axes over time, one chart above the other on a shared time
    axis, decimated to about ``points``; with ``pinned``, tuning A's traces dashed beside the current tuning's (B)."""
    chosen = _signals(signals)
    n = len(chosen)
    gap = 0.06
    height = (1.0 - (n - 1) * gap) / n
    data = []
    layout: dict[str, Any] = {"margin": {"l": 70, "r": 10, "t": 30, "b": 40},
                              "legend": {"orientation": "h", "x": 0, "y": 1.0, "yanchor": "bottom"},
                              "uirevision": "move", "hovermode": "x"}  # fmt: skip
    runs = [("B", view, "solid")] + ([("A", pinned, "dash")] if pinned is not None else [])
    for r, name in enumerate(chosen):
        _, unit, factor, short = SCOPE_SIGNALS[name]
        xa, ya = ("x", "y") if r == 0 else (f"x{r + 1}", f"y{r + 1}")
        top = 1.0 - r * (height + gap)
        xname, yname = ("xaxis", "yaxis") if r == 0 else (f"xaxis{r + 1}", f"yaxis{r + 1}")
        layout[xname] = {"anchor": ya, **({"matches": "x"} if r else {}),
                         **({"title": {"text": "t [s]"}} if r == n - 1 else {})}  # fmt: skip
        layout[yname] = {"domain": [top - height, top], "anchor": xa, "title": {"text": f"{short} [{unit}]"}}
        for label, run, dash in runs:
            step = max(1, run.t.size // points)
            t = np.round(run.t[::step], 6).tolist()
            sig = run.signals[name]
            for j, axis in enumerate(JOINT_NAMES[:3]):
                trace = f"{axis} ({label})" if pinned is not None else axis
                data.append({"type": "scatter", "mode": "lines", "x": t,
                             "y": np.round(sig[::step, j] * factor, 6).tolist(), "xaxis": xa, "yaxis": ya,
                             "name": trace, "legendgroup": trace, "showlegend": r == 0,
                             "line": {"color": COLOURS[j], "width": 1.2, "dash": dash}})  # fmt: skip
    return {"data": data, "layout": layout}


def workspace_json(view: WorkspaceView, *, min_gain_margin_db: float = 8.0) -> dict[str, Any]:
    """The heat map of the worst gain margin of the rotary axes [dB] over elbow × wrist, one panel per payload;
    an unstable plant is no colour but an "unstable" cross. Each cell's hover carries GM, PM and M_s."""
    n = len(view.payloads_kg)
    gap = 0.06
    width = (1.0 - (n - 1) * gap) / n
    data: list[dict[str, Any]] = []
    layout: dict[str, Any] = {"margin": {"l": 60, "r": 10, "t": 28, "b": 45}, "annotations": [],
                              "uirevision": "workspace"}  # fmt: skip
    cells = []
    for k, m in enumerate(view.payloads_kg):
        xa, ya = ("x", "y") if k == 0 else (f"x{k + 1}", f"y{k + 1}")
        x0 = k * (width + gap)
        xname, yname = ("xaxis", "yaxis") if k == 0 else (f"xaxis{k + 1}", f"yaxis{k + 1}")
        layout[xname] = {"domain": [x0, x0 + width], "anchor": ya, "title": {"text": "wrist [deg]"},
                         "type": "category"}  # fmt: skip
        layout[yname] = {"anchor": xa, "type": "category", **({"title": {"text": "elbow [deg]"}} if k == 0 else {})}
        layout["annotations"].append({"text": f"payload {m:g} kg", "xref": "paper", "yref": "paper",
                                      "x": x0 + width / 2, "y": 1.0, "yanchor": "bottom",
                                      "showarrow": False})  # fmt: skip
        stable = view.stable[k]
        z = np.where(stable, view.gm_db[k], np.nan)
        text = [[(f"GM {view.gm_db[k, i, j]:.2f} dB, PM {view.pm_deg[k, i, j]:.1f}°, M_s {view.ms[k, i, j]:.2f}"
                  if stable[i, j] else "unstable") for j in range(len(view.wrist_deg))]
                for i in range(len(view.elbow_deg))]  # fmt: skip
        data.append({"type": "heatmap", "x": [f"{w:g}" for w in view.wrist_deg],
                     "y": [f"{e:g}" for e in view.elbow_deg],
                     "z": [[number(v) for v in row] for row in z], "text": text, "hoverinfo": "text+x+y",
                     "xaxis": xa, "yaxis": ya, "coloraxis": "coloraxis", "name": f"{m:g} kg",
                     "customdata": [[m] * len(view.wrist_deg)] * len(view.elbow_deg)})  # fmt: skip
        bad = np.argwhere(~stable)
        if bad.size:
            data.append({"type": "scatter", "mode": "markers", "x": [f"{view.wrist_deg[j]:g}" for _, j in bad],
                         "y": [f"{view.elbow_deg[i]:g}" for i, _ in bad], "xaxis": xa, "yaxis": ya,
                         "marker": {"symbol": "x", "size": 14, "color": "#b00"}, "name": "unstable",
                         "showlegend": False, "hoverinfo": "skip"})  # fmt: skip
        for i, e in enumerate(view.elbow_deg):
            for j, w in enumerate(view.wrist_deg):
                cells.append({"payload_kg": m, "elbow_deg": e, "wrist_deg": w, "stable": bool(stable[i, j]),
                              "gain_margin_db": number(view.gm_db[k, i, j]),
                              "phase_margin_deg": number(view.pm_deg[k, i, j]),
                              "peak_sensitivity": number(view.ms[k, i, j])})  # fmt: skip
    layout["coloraxis"] = {"colorscale": "RdYlGn", "cmin": 0.0, "cmax": 2.0 * min_gain_margin_db,
                           "colorbar": {"title": {"text": "worst GM [dB]"}}}  # fmt: skip
    return {"figure": {"data": data, "layout": layout}, "cells": cells, "seconds": view.seconds}
