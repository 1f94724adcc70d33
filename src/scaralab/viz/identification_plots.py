"""Figures of an identification: measured against modelled torques, per axis."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..model.records import JOINT_NAMES
from .plots import _finish
from .style import colours, plot_style

__all__ = ["plot_torque_fit"]


def plot_torque_fit(measured: np.ndarray, predicted: np.ndarray, *, title: str = "") -> Figure:
    """The log's torques and the identified model's, (S, 4) each, against the sample index (the filtered and
    decimated samples the fit used), one subplot per axis, with the difference."""
    measured, predicted = np.asarray(measured, float), np.asarray(predicted, float)
    if measured.shape != predicted.shape or measured.ndim != 2 or measured.shape[1] != 4:
        raise ValueError(f"measured {measured.shape} and predicted {predicted.shape}: must both be (S, 4)")
    k = np.arange(measured.shape[0])
    with plot_style():
        fig = Figure(figsize=(8.0, 9.0), layout="constrained")
        subs = fig.subplots(4, 1, sharex=True)
        cols = colours(["measured", "model", "difference"])
        for j, ax in enumerate(subs):
            unit = "N" if JOINT_NAMES[j] == "z" else "N·m"
            ax.plot(k, measured[:, j], color=cols["measured"], label="log (filtered)")
            ax.plot(k, predicted[:, j], color=cols["model"], linestyle="--", label="identified model")
            ax.plot(k, measured[:, j] - predicted[:, j], color=cols["difference"], linewidth=0.8, label="difference")
            ax.set_ylabel(f"{JOINT_NAMES[j]} [{unit}]")
        subs[-1].set_xlabel("sample (filtered, decimated)")
        subs[0].legend(loc="best")
        return _finish(fig, title)
