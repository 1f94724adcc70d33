"""Per-segment figures of a simulated transfer sequence (:func:`scaralab.sim.sequence.simulate_sequence`).

``segment_metrics(result)`` reads the segment table the run stored in ``result.metadata["sequence"]`` and, from the
recorded series, gives per segment: the peak tracking error per axis during the move (true position, SI and
encoder counts), the settle time into the in-position window at its end and the time the segment took with its
wait; and the cycle time, planned and simulated. The in-position rule is the runner's own
(:func:`scaralab.sim.sequence.first_in_position`): the drive's following error q_ref − q_meas of every axis inside
±counts encoder counts for ``time`` seconds, counted from the end of the move.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..model.records import JOINT_NAMES, Robot
from ..sim.result import SimulationResult
from ..sim.sequence import first_in_position, hold_samples, in_position_flags
from .metrics import _result_robot, encoder_quanta

__all__ = ["SegmentMetrics", "SequenceMetrics", "segment_metrics"]


@dataclass(frozen=True)
class SegmentMetrics:
    """One segment of a simulated sequence.

    label, phase : the plan's label ("pick foup1:5 / lift") and its last word; carrying : the plan's flag (the
        loaded speed set applies)
    start_s, move_end_s, end_s : simulated times [s] of its start, of the end of its move and of its end (after the
        in-position wait: the next segment's start)
    planned_s : the plan's duration [s]
    peak_error : max |q_ref − q| per axis during the move [rad, rad, rad, m]; peak_error_counts : the same in
        encoder counts
    settle_time_s : from the move end until the in-position window was entered for good (the window then held for
        the hold time); 0 if inside from the move end; None if the segment was not checked or never settled
    settled : True / False (timed out) for a checked segment, None for one the sequence does not wait after
    """

    label: str
    phase: str
    carrying: bool
    start_s: float
    move_end_s: float
    end_s: float
    planned_s: float
    peak_error: tuple[float, ...]
    peak_error_counts: tuple[float, ...]
    settle_time_s: float | None
    settled: bool | None

    @property
    def wait_s(self) -> float:
        """The in-position wait after the move [s]."""
        return self.end_s - self.move_end_s

    @property
    def duration_s(self) -> float:
        """The segment's share of the cycle: its move and its wait [s]."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class SequenceMetrics:
    """The segments of a simulated sequence, its cycle time (simulated, waits included, and planned) and the
    in-position rule they were measured with."""

    segments: tuple[SegmentMetrics, ...]
    cycle_time_s: float
    planned_cycle_time_s: float
    in_position_counts: float
    in_position_time_s: float

    def as_dict(self) -> dict:
        """Plain dict for JSON (per-axis tuples keyed by axis name)."""
        rows = []
        for s in self.segments:
            d = asdict(s)
            for key in ("peak_error", "peak_error_counts"):
                d[key] = dict(zip(JOINT_NAMES, d[key]))
            d["wait_s"] = s.wait_s
            d["duration_s"] = s.duration_s
            rows.append(d)
        return {
            "segments": rows,
            "cycle_time_s": self.cycle_time_s,
            "planned_cycle_time_s": self.planned_cycle_time_s,
            "in_position_counts": self.in_position_counts,
            "in_position_time_s": self.in_position_time_s,
        }


def segment_metrics(
    result: SimulationResult,
    robot: Robot | None = None,
    *,
    in_position_counts: float | None = None,
    in_position_time: float | None = None,
) -> SequenceMetrics:
    """Per-segment figures of a sequence run (see :class:`SegmentMetrics`).

    ``robot`` (for the encoder counts) defaults to the true robot stored in the result; ``in_position_counts`` and
    ``in_position_time`` [s] default to the run's own rule (another window re-measures the settle times inside the
    waits the run made; the timeline stays the run's).
    """
    meta = result.metadata.get("sequence") if isinstance(result.metadata, dict) else None
    if not isinstance(meta, dict) or "segments" not in meta:
        raise ValueError(
            "result.metadata has no 'sequence' table: segment_metrics needs the result of a transfer-sequence run "
            '(a scenario with [trajectory] kind = "sequence", scaralab.sim.sequence.simulate_sequence)'
        )
    rule = meta["in_position"]
    counts = float(rule["counts"] if in_position_counts is None else in_position_counts)
    hold = float(rule["time"] if in_position_time is None else in_position_time)
    if not (math.isfinite(counts) and counts > 0):
        raise ValueError(f"in_position_counts = {counts!r}: must be finite and > 0")
    if not (math.isfinite(hold) and hold >= 0):
        raise ValueError(f"in_position_time = {hold!r} s: must be finite and >= 0")
    if robot is None:
        robot = _result_robot(result)
    quanta = encoder_quanta(robot)
    window = counts * quanta
    rate = float(result.metadata["servo_rate_hz"])
    hold_n = hold_samples(hold, rate)
    t = np.asarray(result.t, float)
    n = t.size
    err = np.abs(result.q_ref - result.q)
    out = []
    for row in meta["segments"]:
        s, e, end = int(row["start"]), int(row["move_end"]), int(row["end"])
        if not (0 <= s <= e <= end < n or (0 <= s <= e <= end == n and result.metadata.get("partial"))):
            raise ValueError(f"segment {row['label']!r}: samples {s}..{e}..{end} do not fit the result's {n} samples")
        peak = err[s:e].max(axis=0) if e > s else np.zeros(4)
        settle, settled = None, None
        if row["settle_checked"]:
            last = min(end, n - 1)
            inside = in_position_flags(result.q_ref[e : last + 1], result.q_meas[e : last + 1], window)
            found = first_in_position(inside, hold_n)
            settled = found is not None
            settle = None if found is None else found[0] / rate
        out.append(
            SegmentMetrics(
                label=str(row["label"]),
                phase=str(row["phase"]),
                carrying=bool(row["carrying"]),
                start_s=s / rate,
                move_end_s=e / rate,
                end_s=end / rate,
                planned_s=float(row["plan_duration_s"]),
                peak_error=tuple(float(v) for v in peak),
                peak_error_counts=tuple(float(v) for v in peak / quanta),
                settle_time_s=settle,
                settled=settled,
            )
        )
    return SequenceMetrics(
        segments=tuple(out),
        cycle_time_s=float(meta["cycle_time_s"]),
        planned_cycle_time_s=float(meta["planned_cycle_time_s"]),
        in_position_counts=counts,
        in_position_time_s=hold,
    )
