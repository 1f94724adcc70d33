"""Tracking metrics a drive engineer reads: peak, RMS and final following error per axis."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..model.records import JOINT_NAMES
from ..sim.result import SimulationResult

__all__ = ["TrackingMetrics", "tracking_metrics"]


@dataclass(frozen=True)
class TrackingMetrics:
    """Per-axis error figures of one run (rad for the rotary axes, m for Z), true position against reference.

    ``settle_window`` is the final time span over which ``final_error`` (mean) and ``static_error`` (peak) are
    taken.
    """

    max_error: tuple[float, ...]
    rms_error: tuple[float, ...]
    final_error: tuple[float, ...]
    static_error: tuple[float, ...]
    peak_current: tuple[float, ...]
    settle_window: float

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: (dict(zip(JOINT_NAMES, v)) if isinstance(v, tuple) else v) for k, v in d.items()}


def tracking_metrics(result: SimulationResult, *, settle_window: float = 0.25) -> TrackingMetrics:
    """Peak |e|, RMS e, mean e and peak |e| over the last ``settle_window`` seconds, peak |current command|."""
    e = result.error
    tail = result.t >= result.t[-1] - settle_window
    return TrackingMetrics(
        max_error=tuple(float(v) for v in np.max(np.abs(e), axis=0)),
        rms_error=tuple(float(v) for v in np.sqrt(np.mean(e**2, axis=0))),
        final_error=tuple(float(v) for v in np.mean(e[tail], axis=0)),
        static_error=tuple(float(v) for v in np.max(np.abs(e[tail]), axis=0)),
        peak_current=tuple(float(v) for v in np.max(np.abs(result.current_cmd), axis=0)),
        settle_window=float(settle_window),
    )
