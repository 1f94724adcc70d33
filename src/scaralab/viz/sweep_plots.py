"""Figures of sweeps: metric histograms per axis, a metric against each parameter, the decoupling ratio's spread.

Each function takes plain arrays (the finished runs) and returns a :class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from .style import CYCLE, plot_style

__all__ = ["plot_histograms", "plot_metric_vs_parameters", "plot_ratio_distribution"]


def _title(fig: Figure, title: str) -> Figure:
    if title:
        fig.suptitle("\n".join(textwrap.wrap(title, width=max(20, int(fig.get_figwidth() * 10)))))
    return fig


def _finite(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v[np.isfinite(v)]


def plot_histograms(series: Mapping[str, np.ndarray], *, xlabel: str, title: str = "", bins: int = 40) -> Figure:
    """One histogram panel per entry of ``series`` (e.g. one per axis), with the median and the 95th percentile."""
    names = list(series)
    with plot_style():
        fig = Figure(figsize=(3.0 * max(1, len(names)), 2.8), layout="constrained")
        axes = fig.subplots(1, max(1, len(names)), squeeze=False)[0]
        for k, (ax, name) in enumerate(zip(axes, names)):
            v = _finite(series[name])
            ax.set_title(name)
            ax.set_xlabel(xlabel)
            if v.size == 0:
                ax.text(0.5, 0.5, "no finished runs", ha="center", va="center", transform=ax.transAxes)
                continue
            ax.hist(v, bins=bins, color=CYCLE[k % len(CYCLE)], alpha=0.85)
            for q, style in ((50, "-"), (95, "--")):
                ax.axvline(np.percentile(v, q), color="#333333", ls=style, lw=1.0, label=f"p{q}")
            ax.legend()
        axes[0].set_ylabel("samples")
    return _title(fig, title)


def plot_metric_vs_parameters(
    metric: np.ndarray, parameters: Mapping[str, np.ndarray], *, ylabel: str, title: str = ""
) -> Figure:
    """The metric of each finished sample against each (numeric) parameter, one panel per parameter."""
    names = list(parameters)
    metric = np.asarray(metric, dtype=float)
    with plot_style():
        fig = Figure(figsize=(3.2 * max(1, len(names)), 2.9), layout="constrained")
        axes = fig.subplots(1, max(1, len(names)), squeeze=False)[0]
        for k, (ax, name) in enumerate(zip(axes, names)):
            x = np.asarray(parameters[name], dtype=float)
            ok = np.isfinite(x) & np.isfinite(metric)
            ax.scatter(x[ok], metric[ok], s=4, alpha=0.5, color=CYCLE[k % len(CYCLE)], linewidths=0)
            ax.set_xlabel(name)
        axes[0].set_ylabel(ylabel)
    return _title(fig, title)


def plot_ratio_distribution(ratios: Mapping[str, np.ndarray], *, title: str = "") -> Figure:
    """Histograms of the decoupling ratio (baseline peak error / decoupled peak error) per axis, log scale."""
    names = list(ratios)
    with plot_style():
        fig = Figure(figsize=(3.0 * max(1, len(names)), 2.8), layout="constrained")
        axes = fig.subplots(1, max(1, len(names)), squeeze=False)[0]
        for k, (ax, name) in enumerate(zip(axes, names)):
            v = _finite(ratios[name])
            v = v[v > 0]
            ax.set_title(name)
            ax.set_xlabel("baseline / decoupled peak error")
            if v.size == 0:
                ax.text(0.5, 0.5, "no finite ratio", ha="center", va="center", transform=ax.transAxes)
                continue
            lo, hi = np.log10(v.min()), np.log10(v.max())
            edges = np.logspace(lo - 0.05, hi + 0.05, 40) if hi > lo else 20
            ax.hist(v, bins=edges, color=CYCLE[k % len(CYCLE)], alpha=0.85)
            ax.set_xscale("log")
            ax.axvline(np.median(v), color="#333333", lw=1.0, label=f"median {np.median(v):.3g}")
            ax.axvline(1.0, color="#d62728", lw=1.0, ls=":", label="1 (no gain)")
            ax.legend()
        axes[0].set_ylabel("samples")
    return _title(fig, title)
