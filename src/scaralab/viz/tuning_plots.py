"""Figures of a tuning result (:mod:`scaralab.tuning`): the worst margin slack over the pose grid per payload.
Each function returns a :class:`matplotlib.figure.Figure` (never shown)."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..model.records import JOINT_NAMES
from ..tuning.tuner import constraint_values
from .plots import _finish
from .style import plot_style

__all__ = ["plot_margin_heatmap"]


def plot_margin_heatmap(result, *, title: str = "") -> Figure:
    """Per rotary axis (columns) and payload (rows): the gain margin [dB] over the elbow × wrist grid, each cell
    annotated with the axis' phase margin [deg] and M_s, the binding cell outlined (worst relative slack)."""
    spec = result.spec
    ps = spec.plants
    m = result.metrics
    cv = constraint_values(m, spec)
    n_e, n_w, n_p = len(ps.elbow_deg), len(ps.wrist_deg), len(ps.payloads_kg)
    err0 = [k for k, p in enumerate(result.plants) if p.inertia_error == ps.inertia_errors[0]]
    with plot_style():
        fig = Figure(figsize=(3.4 * 3 + 1, 2.6 * n_p + 1), layout="constrained")
        axs = np.atleast_2d(fig.subplots(n_p, 3, squeeze=False))
        for j in range(3):
            gm = m.gm_db[err0, j].reshape(n_p, n_e, n_w)
            pm = m.pm_deg[err0, j].reshape(n_p, n_e, n_w)
            ms = m.ms[err0, j].reshape(n_p, n_e, n_w)
            rel = np.min(
                [cv[k][err0, j] / max(abs(v), 1e-9) for k, v in (("gain margin [dB]", spec.axis(j).min_gain_margin_db),
                 ("phase margin [deg]", spec.axis(j).min_phase_margin_deg),
                 ("peak sensitivity M_s", spec.axis(j).max_peak_sensitivity))], axis=0
            ).reshape(n_p, n_e, n_w)  # fmt: skip
            worst = np.unravel_index(int(np.argmin(rel)), rel.shape)
            vmax = float(np.nanmax(np.where(np.isfinite(gm), gm, np.nan)))
            for p in range(n_p):
                ax = axs[p, j]
                img = ax.imshow(np.where(np.isfinite(gm[p]), gm[p], vmax), origin="lower", aspect="auto",
                                cmap="viridis", vmin=0.0, vmax=vmax)  # fmt: skip
                for a in range(n_e):
                    for b in range(n_w):
                        light = np.isfinite(gm[p, a, b]) and gm[p, a, b] > 0.6 * vmax  # dark text on light cells
                        ax.text(b, a, f"{pm[p, a, b]:.0f}°\n{ms[p, a, b]:.2f}", ha="center", va="center",
                                fontsize=6, color="black" if light else "white")  # fmt: skip
                if worst[0] == p:
                    ax.add_patch(_outline(worst[2], worst[1]))
                ax.set_xticks(range(n_w), [f"{v:g}" for v in ps.wrist_deg])
                ax.set_yticks(range(n_e), [f"{v:g}" for v in ps.elbow_deg])
                ax.set_title(f"{JOINT_NAMES[j]}, payload {ps.payloads_kg[p]:g} kg", fontsize="small")
                if p == n_p - 1:
                    ax.set_xlabel("wrist [deg]")
                if j == 0:
                    ax.set_ylabel("elbow [deg]")
            bar = fig.colorbar(img, ax=axs[:, j], label="gain margin [dB]", shrink=0.8)
            bar.ax.axhline(spec.axis(j).min_gain_margin_db, color="red", linewidth=1.5)  # the spec's minimum
        return _finish(fig, title or "tuned loops over the plant set: gain margin (colour; red line on the bar: the "
                       "spec's minimum), phase margin and M_s (text); outlined: the binding plant")  # fmt: skip


def _outline(x: int, y: int):
    from matplotlib.patches import Rectangle

    return Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor="red", linewidth=2)
