"""The studio's answers as plain JSON data: the fields, the margins table, and Plotly figures (data and layout, which
the page hands to ``Plotly.react`` as they are; no plotting code of its own)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.records import JOINT_NAMES
from .engine import LoopView, MoveView
from .model import Tuning, fields_of

__all__ = ["number", "fields_json", "loops_json", "bode_figure", "move_json", "move_figure", "COLOURS"]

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


def bode_figure(view: LoopView) -> dict[str, Any]:
    """Bode of L (magnitude and phase), S and T (magnitude) per axis: four columns (shoulder, elbow, wrist, Z), the
    magnitude [dB] above and the phase of L [deg] below, frequency [Hz] on a log axis."""
    f = np.round(view.w / (2 * math.pi), 6).tolist()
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
            data.append({"type": "scatter", "mode": "lines", "x": f, "y": _db(resp), "xaxis": xa, "yaxis": ya,
                         "name": label, "legendgroup": label, "showlegend": j == 0,
                         "line": {"color": COLOURS[k], "width": 1.5}})  # fmt: skip
        phase = np.degrees(np.unwrap(np.angle(axis.open_loop)))
        phase = phase - 360.0 * np.ceil(phase[0] / 360.0)  # the low-frequency phase in (−360°, 0°]
        data.append({"type": "scatter", "mode": "lines", "x": f, "y": np.round(phase, 3).tolist(), "xaxis": xb,
                     "yaxis": yp, "name": "∠L", "legendgroup": "L", "showlegend": False,
                     "line": {"color": COLOURS[0], "width": 1.5}})  # fmt: skip
    return {"data": data, "layout": layout}


def _scale(axis: str) -> tuple[float, str]:
    return (1e6, "µm") if axis == "z" else (1e6, "µrad")


def move_json(view: MoveView) -> dict[str, Any]:
    """The simulated move's figures per axis (µrad, µm for Z) and its following-error figure."""
    rows = []
    for j, axis in enumerate(JOINT_NAMES):
        f, unit = _scale(axis)
        rows.append({"name": axis, "unit": unit, "max_error": view.max_error[j] * f,
                     "rms_error": view.rms_error[j] * f, "final_error": view.final_error[j] * f})  # fmt: skip
    return {"axes": rows, "diverged": view.diverged, "seconds": view.seconds, "figure": move_figure(view)}


def move_figure(view: MoveView, *, points: int = 1500) -> dict[str, Any]:
    """The following error q_ref − q of the three rotary axes [µrad] over time, decimated to about ``points``."""
    step = max(1, view.t.size // points)
    t = np.round(view.t[::step], 6).tolist()
    data = []
    for j, axis in enumerate(JOINT_NAMES[:3]):
        data.append({"type": "scatter", "mode": "lines", "x": t, "y": np.round(view.error[::step, j] * 1e6, 4).tolist(),
                     "name": axis, "line": {"color": COLOURS[j], "width": 1.2}})  # fmt: skip
    layout = {"margin": {"l": 60, "r": 10, "t": 10, "b": 40}, "xaxis": {"title": {"text": "t [s]"}},
              "yaxis": {"title": {"text": "q_ref − q [µrad]"}}, "legend": {"orientation": "h"},
              "uirevision": "move"}  # fmt: skip
    return {"data": data, "layout": layout}
