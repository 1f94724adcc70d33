"""The studio's answers as plain JSON data: the fields, the margins table, and Plotly figures (data and layout, which
the page hands to ``Plotly.react`` as they are; no plotting code of its own)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.records import JOINT_NAMES
from .engine import SCOPE_SIGNALS, DisturbanceView, EnvelopeView, LoopView, MoveView, WorkspaceView
from .model import Tuning, fields_of

__all__ = [
    "number",
    "fields_json",
    "loops_json",
    "bode_figure",
    "move_json",
    "move_figure",
    "workspace_json",
    "cursor_readout",
    "trigger_window",
    "disturbance_json",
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


#: How many points of the analysis grid the Bode plot draws (the margins use every point): 200 of the 700
#: log-spaced points, evenly spaced in index and so log-spaced too (5.3 % apart in frequency instead of 1.5 %), a
#: third of what the page receives and draws (benchmarks/bench_studio.py measures the redraw). The numbers in the
#: margins table come from the full grid, refined on the model; a sharp peak may be drawn a little below its top.
PLOT_POINTS = 200


def plot_indices(n: int) -> np.ndarray:
    """The grid points the Bode plot draws: :data:`PLOT_POINTS` evenly spaced indices (the first and the last
    included), every point where the grid has fewer."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, PLOT_POINTS))).astype(int))


def bode_figure(view: LoopView) -> dict[str, Any]:
    """Bode of L (magnitude and phase), S and T (magnitude) per axis: four columns (shoulder, elbow, wrist, Z), the
    magnitude [dB] above and the phase of L [deg] below, frequency [Hz] on a log axis (:func:`plot_indices` of the
    grid). The frequencies are sent once, as the figure's ``x``: every trace has the same (the page puts them in
    each trace before drawing; half the answer's size)."""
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
    xrange = [math.log10(f[0]), math.log10(f[-1])]  # the grid's span, fixed: Plotly computes no autorange for it
    for j, axis in enumerate(view.axes):
        n = j + 1
        x0 = j * (width + gap)
        xa, ya, yp = f"x{2 * n - 1}", f"y{2 * n - 1}", f"y{2 * n}"
        xb = f"x{2 * n}"
        layout[f"xaxis{2 * n - 1}"] = {"type": "log", "domain": [x0, x0 + width], "anchor": ya,
                                       "showticklabels": False, "range": xrange}  # fmt: skip
        if n > 1:  # every frequency axis zooms with the first
            layout[f"xaxis{2 * n - 1}"]["matches"] = "x"
        layout[f"yaxis{2 * n - 1}"] = {"domain": [0.45, 1.0], "anchor": xa, "range": [-60, 40],
                                       **({"title": {"text": "dB"}} if j == 0 else {})}  # fmt: skip
        layout[f"xaxis{2 * n}"] = {"type": "log", "domain": [x0, x0 + width], "anchor": yp, "matches": "x",
                                   "title": {"text": "Hz"}, "range": xrange}  # fmt: skip
        layout[f"yaxis{2 * n}"] = {"domain": [0.0, 0.4], "anchor": xb,
                                   **({"title": {"text": "∠L [deg]"}} if j == 0 else {})}  # fmt: skip
        layout["annotations"].append({"text": axis.name, "xref": "paper", "yref": "paper", "x": x0 + width / 2,
                                      "y": 1.0, "yanchor": "bottom", "showarrow": False})  # fmt: skip
        for k, (label, resp) in enumerate((("L", axis.open_loop), ("S", axis.sensitivity),
                                            ("T", axis.complementary))):  # fmt: skip
            data.append({"type": "scatter", "mode": "lines", "y": _db(resp[idx]), "xaxis": xa, "yaxis": ya,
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
        data.append({"type": "scatter", "mode": "lines", "y": np.round(phase, 3).tolist(), "xaxis": xb,
                     "yaxis": yp, "name": "∠L", "legendgroup": "L", "showlegend": False,
                     "line": {"color": COLOURS[0], "width": 1.5}})  # fmt: skip
    return {"x": f, "data": data, "layout": layout}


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
              tolerance_um: float = HANDOFF_TOLERANCE_UM, envelope: EnvelopeView | None = None,
              trigger: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """The simulated move's figures per axis (µrad, µm for Z; with ``pinned``, tuning A's beside them) and the scope
    figure of ``signals`` (names of :data:`~scaralab.studio.engine.SCOPE_SIGNALS`; default the following error),
    with the run's events, ``envelope``'s bands and ``trigger``'s window (:func:`trigger_window`'s arguments)."""
    rows = []
    for j, axis in enumerate(JOINT_NAMES):
        f, unit = _scale(axis)
        row = {"name": axis, "unit": unit, "max_error": view.max_error[j] * f, "rms_error": view.rms_error[j] * f,
               "final_error": view.final_error[j] * f}  # fmt: skip
        if pinned is not None:
            row["a_max_error"] = pinned.max_error[j] * f
        rows.append(row)
    chosen = _signals(signals)
    window = None if trigger is None else trigger_window(view, **trigger)
    env = None
    if envelope is not None:
        env = {"draws": len(envelope.payloads_kg), "diverged": envelope.diverged, "spread": envelope.spread,
               "payloads_kg": list(envelope.payloads_kg), "seconds": envelope.seconds}  # fmt: skip
    units = {k: v[1] for k, v in SCOPE_SIGNALS.items()}
    return {"axes": rows, "diverged": view.diverged, "seconds": view.seconds, "signals": list(SCOPE_SIGNALS),
            "units": units, "shown": chosen, "pinned": pinned is not None, "wafer": wafer_json(view, tolerance_um),
            "events": [dict(e) for e in view.events], "trigger": window, "envelope": env,
            "figure": move_figure(view, signals=chosen, pinned=pinned, envelope=envelope,
                                  window=window)}  # fmt: skip


def _signals(signals) -> list[str]:
    if not signals:
        return [next(iter(SCOPE_SIGNALS))]
    bad = [s for s in signals if s not in SCOPE_SIGNALS]
    if bad:
        raise ValueError(f"signals: {bad[0]!r} is not a signal of a run (the signals: {', '.join(SCOPE_SIGNALS)})")
    return list(dict.fromkeys(signals))


def move_figure(view: MoveView, *, signals=None, pinned: MoveView | None = None, points: int = 1500,
                envelope: EnvelopeView | None = None, window: dict | None = None) -> dict[str, Any]:  # fmt: skip
    """The scope: each of ``signals`` of the three rotary axes over time, one chart above the other on a shared time
    axis, decimated to about ``points``; with ``pinned``, tuning A's traces dashed beside the current tuning's (B);
    with ``envelope``, its p5–p95 band shaded and its p50 dotted per axis; the run's events as vertical lines on
    every chart; with ``window`` (:func:`trigger_window`), the time axis shows its window and the crossing is
    marked."""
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
        if envelope is not None:
            data.extend(_band(envelope, name, factor, xa, ya, first=r == 0, points=points))
    shapes, notes = [], []
    for e in view.events:  # a vertical line through every chart at each event, its kind and axis at the top
        shapes.append({"type": "line", "xref": "x", "yref": "paper", "x0": e["time"], "x1": e["time"], "y0": 0,
                       "y1": 1, "line": {"color": "#b00", "width": 1, "dash": "dot"}})  # fmt: skip
        notes.append({"x": e["time"], "xref": "x", "y": 1.0, "yref": "paper", "yanchor": "top", "xanchor": "left",
                      "text": f"{e['kind']} ({e['axis']})", "showarrow": False,
                      "font": {"color": "#b00", "size": 10}, "hovertext": e.get("detail", "")})  # fmt: skip
    if window is not None and window.get("crossing_s") is not None:
        layout["xaxis"]["range"] = [window["start_s"], window["end_s"]]
        layout["xaxis"]["autorange"] = False
        layout["uirevision"] = f"move {window['start_s']} {window['end_s']}"  # a new window: Plotly takes its range
        shapes.append({"type": "line", "xref": "x", "yref": "paper", "x0": window["crossing_s"],
                       "x1": window["crossing_s"], "y0": 0, "y1": 1,
                       "line": {"color": "#555", "width": 1}})  # fmt: skip
    layout["shapes"], layout["annotations"] = shapes, notes
    return {"data": data, "layout": layout}


def _band(envelope: EnvelopeView, name: str, factor: float, xa: str, ya: str, *, first: bool, points: int):
    """Per rotary axis the envelope's p95 (an invisible edge), p5 filled up to it, and p50 dotted."""
    step = max(1, envelope.t.size // points)
    t = np.round(envelope.t[::step], 6).tolist()
    q = envelope.quantiles[name][:, ::step] * factor
    out = []
    for j, axis in enumerate(JOINT_NAMES[:3]):
        colour = COLOURS[j]
        fill = "rgba({},{},{},0.18)".format(*(int(colour[k : k + 2], 16) for k in (1, 3, 5)))
        group = f"{axis} p5–p95"
        out.append({"type": "scatter", "mode": "lines", "x": t, "y": np.round(q[2, :, j], 6).tolist(), "xaxis": xa,
                    "yaxis": ya, "name": f"{axis} p95", "legendgroup": group, "showlegend": False,
                    "line": {"width": 0}, "hoverinfo": "skip"})  # fmt: skip
        out.append({"type": "scatter", "mode": "lines", "x": t, "y": np.round(q[0, :, j], 6).tolist(), "xaxis": xa,
                    "yaxis": ya, "name": group, "legendgroup": group, "showlegend": first, "fill": "tonexty",
                    "fillcolor": fill, "line": {"width": 0}, "hoverinfo": "skip"})  # fmt: skip
        out.append({"type": "scatter", "mode": "lines", "x": t, "y": np.round(q[1, :, j], 6).tolist(), "xaxis": xa,
                    "yaxis": ya, "name": f"{axis} p50", "legendgroup": group, "showlegend": False,
                    "line": {"color": colour, "width": 1, "dash": "dot"}})  # fmt: skip
    return out


def _signal_axis(view: MoveView, signal: str, axis) -> tuple[np.ndarray, float, str, int]:
    if signal not in SCOPE_SIGNALS:
        raise ValueError(f"signal: {signal!r} is not a signal of a run (the signals: {', '.join(SCOPE_SIGNALS)})")
    names = JOINT_NAMES[:3]
    if axis not in names:
        raise ValueError(f"axis: {axis!r} is not a rotary axis (one of {', '.join(names)})")
    j = names.index(axis)
    _, unit, factor, _ = SCOPE_SIGNALS[signal]
    return view.signals[signal][:, j] * factor, factor, unit, j


def _finite(name: str, value, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: not a number [{unit}]") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} = {value!r}: must be a finite number [{unit}]")
    return x


def cursor_readout(view: MoveView, signal: str, t1, t2) -> dict[str, Any]:
    """The scope's two cursors on ``signal``: at times ``t1`` and ``t2`` [s] (each within the run), each rotary axis'
    value there (linear between the samples, in the scope's unit), Δt = t2 − t1 and Δy = y(t2) − y(t1)."""
    a = _finite("t1", t1, "s")
    b = _finite("t2", t2, "s")
    lo, hi = float(view.t[0]), float(view.t[-1])
    for name, x in (("t1", a), ("t2", b)):
        if not lo <= x <= hi:
            raise ValueError(f"{name} = {x:g} s is outside the run [{lo:g}, {hi:g}] s")
    if signal not in SCOPE_SIGNALS:
        raise ValueError(f"signal: {signal!r} is not a signal of a run (the signals: {', '.join(SCOPE_SIGNALS)})")
    _, unit, factor, _ = SCOPE_SIGNALS[signal]
    axes = []
    for j, axis in enumerate(JOINT_NAMES[:3]):
        y = view.signals[signal][:, j] * factor
        y1, y2 = float(np.interp(a, view.t, y)), float(np.interp(b, view.t, y))
        axes.append({"name": axis, "y1": y1, "y2": y2, "dy": y2 - y1})
    return {"signal": signal, "unit": unit, "t1": a, "t2": b, "dt": b - a, "axes": axes}


def trigger_window(view: MoveView, signal: str, axis: str, threshold, pre_s, post_s) -> dict[str, Any]:
    """The pre-trigger: the first time ``signal`` of ``axis`` crosses ``threshold`` (in the scope's unit; either
    way, the crossing between two samples interpolated linearly, a sample equal to it counted; a run that starts at
    or beyond it crosses at its first sample), and the window from ``pre_s`` before it to ``post_s`` after it (each
    ≥ 0 [s]; clipped to the run). ``crossing_s`` None: the signal never reaches the threshold."""
    y, _, unit, _ = _signal_axis(view, signal, axis)
    thr = _finite("threshold", threshold, unit)
    pre, post = _finite("pre_s", pre_s, "s"), _finite("post_s", post_s, "s")
    for name, x in (("pre_s", pre), ("post_s", post)):
        if x < 0:
            raise ValueError(f"{name} = {x:g} s: the window's extent must be >= 0")
    t = view.t
    d = y - thr
    crossing = None
    if d[0] == 0.0:
        crossing = float(t[0])
    else:
        hit = np.flatnonzero((d[1:] == 0.0) | (np.sign(d[1:]) != np.sign(d[:-1])))
        if hit.size:
            k = int(hit[0]) + 1
            frac = 0.0 if d[k] == 0.0 else d[k - 1] / (d[k - 1] - d[k])
            crossing = float(t[k]) if d[k] == 0.0 else float(t[k - 1] + (t[k] - t[k - 1]) * frac)
    out = {"signal": signal, "axis": axis, "threshold": thr, "unit": unit, "pre_s": pre, "post_s": post,
           "crossing_s": crossing, "start_s": None, "end_s": None}  # fmt: skip
    if crossing is not None:
        out["start_s"] = max(float(t[0]), crossing - pre)
        out["end_s"] = min(float(t[-1]), crossing + post)
    return out


def disturbance_json(view: DisturbanceView) -> dict[str, Any]:
    """The disturbance steps (one chart per rotary axis stepped: every rotary axis' deviation [µrad] against time
    [ms]) and the coupling (|q_j / q_ref,i| [dB] of the off-diagonal rotary pairs i → j against frequency [Hz]),
    with the peaks: per stepped axis its own peak deviation and the largest on another axis, per pair the peak
    coupling and its frequency."""
    names = JOINT_NAMES[:3]
    step = max(1, view.t.size // 600)
    tm = np.round((view.t[::step] - view.step_time) * 1e3, 4).tolist()
    data: list[dict[str, Any]] = []
    gap = 0.07
    width = (1.0 - 3 * gap) / 4
    layout: dict[str, Any] = {"margin": {"l": 60, "r": 10, "t": 28, "b": 40}, "annotations": [],
                              "legend": {"orientation": "h", "x": 0, "y": -0.3, "yanchor": "top"},
                              "uirevision": "disturbance"}  # fmt: skip
    steps = []
    for j, stepped in enumerate(names):
        n = j + 1
        xa, ya = ("x", "y") if j == 0 else (f"x{n}", f"y{n}")
        x0 = j * (width + gap)
        layout["xaxis" if j == 0 else f"xaxis{n}"] = {"domain": [x0, x0 + width], "anchor": ya,
                                                      "title": {"text": "ms after the step"}}  # fmt: skip
        layout["yaxis" if j == 0 else f"yaxis{n}"] = {"anchor": xa, **({"title": {"text": "q − q₀ [µrad]"}}
                                                                       if j == 0 else {})}  # fmt: skip
        layout["annotations"].append({"text": f"{stepped}: {view.step[j]:.3g} N·m step", "xref": "paper",
                                      "yref": "paper", "x": x0 + width / 2, "y": 1.0, "yanchor": "bottom",
                                      "showarrow": False})  # fmt: skip
        resp = view.response[j] * 1e6
        for i, axis in enumerate(names):
            data.append({"type": "scatter", "mode": "lines", "x": tm, "y": np.round(resp[::step, i], 4).tolist(),
                         "xaxis": xa, "yaxis": ya, "name": axis, "legendgroup": axis, "showlegend": j == 0,
                         "line": {"color": COLOURS[i], "width": 1.3}})  # fmt: skip
        own = float(np.nanmax(np.abs(resp[:, j])))
        others = [i for i in range(3) if i != j]
        cross = max(others, key=lambda i: np.nanmax(np.abs(resp[:, i])))
        steps.append({"axis": stepped, "step_nm": float(view.step[j]), "peak_urad": own,
                      "peak_urad_per_nm": own / view.step[j], "coupled_axis": names[cross],
                      "coupled_peak_urad": float(np.nanmax(np.abs(resp[:, cross])))})  # fmt: skip
    xc, yc = "x4", "y4"
    x0 = 3 * (width + gap)
    layout["xaxis4"] = {"domain": [x0, 1.0], "anchor": yc, "type": "log", "title": {"text": "Hz"}}
    layout["yaxis4"] = {"anchor": xc, "title": {"text": "coupling [dB]"}}
    layout["annotations"].append({"text": "coupling i → j", "xref": "paper", "yref": "paper", "x": x0 + width / 2,
                                  "y": 1.0, "yanchor": "bottom", "showarrow": False})  # fmt: skip
    idx = plot_indices(view.w.size)
    f = np.round(view.w[idx] / (2 * math.pi), 6).tolist()
    pairs = []
    dash = ("solid", "dash", "dot")
    for i, a in enumerate(names):
        for j, b in enumerate(names):
            if i == j:
                continue
            c = view.coupling[:, i, j]
            k = int(np.argmax(c))
            pairs.append({"from": a, "to": b, "peak_db": float(20 * np.log10(max(c[k], 1e-300))),
                          "peak_hz": float(view.w[k] / (2 * math.pi))})  # fmt: skip
            data.append({"type": "scatter", "mode": "lines", "x": f, "y": _db(c[idx]), "xaxis": xc, "yaxis": yc,
                         "name": f"{a} → {b}",
                         "line": {"color": COLOURS[j], "width": 1.2, "dash": dash[i]}})  # fmt: skip
    diverged = [a for a, d in zip(names, view.diverged, strict=True) if d]
    return {"figure": {"data": data, "layout": layout}, "steps": steps, "coupling": pairs, "diverged": diverged,
            "seconds": view.seconds}  # fmt: skip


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
