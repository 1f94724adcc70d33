"""Metrics a drive engineer reads.

``tracking_metrics``: peak, RMS and final following error per axis (what ``scaralab simulate`` prints).
``run_metrics``: the servo figures of one run per axis — error in SI units, in encoder counts and in µm at the
tool, end error, overshoot, settling time, torque and current — plus the combined XY tool error; ``ratios``
compares two runs.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..model.records import JOINT_NAMES, Robot
from ..sim.result import SimulationResult
from .metrics_kernel import MOVING, N_AXIS_METRICS, N_TOOL_METRICS, N_TRIG, metrics_kernel, reference_trig

__all__ = [
    "TrackingMetrics",
    "tracking_metrics",
    "AxisMetrics",
    "RunMetrics",
    "AXIS_METRIC_FIELDS",
    "axis_metric_name",
    "run_metrics",
    "ratios",
]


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


# ---------------------------------------------------------------------------------------------------------------
# Servo metrics: per-axis error in SI, encoder counts and µm at the tool; overshoot, settling, torque, current.
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AxisMetrics:
    """Figures of one axis of one run: rotary axes in rad and N·m, the Z axis in m and N (the names keep "_rad"
    and "_nm" for both).

    peak_error_rad, rms_error_rad : max |e| and RMS of e, e = q_ref − q (true position).
    peak_error_counts, rms_error_counts : the same in encoder counts (e / one count of the axis's encoder).
    peak_error_um, rms_error_um : the same expressed at the tool point in µm: a rotary joint's error times its lever
        arm (XY distance from the joint's axis to the tool point at the reference pose, per sample); Z: |e|·10⁶.
    end_error_rad : signed mean of e over the last ``end_window`` seconds of the run.
    overshoot_rad : the largest excursion of q past the final reference value, in the direction of the move, at or
        after the end of the move (0 if none); for an axis whose reference does not move, max |e| after the move
        end; NaN if the run has no sample at or after the move end.
    settling_time_s : time from the move end until |e| enters ±settle_counts counts and stays inside for at least
        settle_hold seconds (0 if inside and holding from the move end; NaN if it never settles within the run).
    peak_torque_nm, rms_torque_nm : max |τ_cmd| and RMS τ_cmd (servo torque command).
    peak_current_a, rms_current_a : max |i| and RMS i of the winding current [A].
    """

    peak_error_rad: float
    rms_error_rad: float
    peak_error_counts: float
    rms_error_counts: float
    peak_error_um: float
    rms_error_um: float
    end_error_rad: float
    overshoot_rad: float
    settling_time_s: float
    peak_torque_nm: float
    rms_torque_nm: float
    peak_current_a: float
    rms_current_a: float


AXIS_METRIC_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(AxisMetrics))


def axis_metric_name(field: str, axis: str) -> str:
    """The name of ``field`` as written for ``axis`` (metrics.json): the fields are named for a rotary axis (rad,
    N·m); the prismatic Z axis' hold metres and newtons, so there ``_rad`` reads ``_m`` and ``_nm`` reads ``_n``
    (``peak_error_rad`` → ``peak_error_m``, ``peak_torque_nm`` → ``peak_force_n``)."""
    if field not in AXIS_METRIC_FIELDS:
        raise ValueError(f"field = {field!r}: must be one of {', '.join(AXIS_METRIC_FIELDS)}")
    if axis != "z":
        return field
    if field.endswith("_torque_nm"):
        return field[: -len("_torque_nm")] + "_force_n"
    if field.endswith("_rad"):
        return field[: -len("_rad")] + "_m"
    return field


@dataclass(frozen=True)
class RunMetrics:
    """The servo metrics of one run: per axis (keys ``JOINT_NAMES``), the combined XY tool error [µm] and the
    settings they were computed with (move end [s], settling band [counts], hold [s], end window [s])."""

    axes: dict[str, AxisMetrics]
    tool_peak_error_um: float
    tool_rms_error_um: float
    move_end_s: float
    settle_counts: float
    settle_hold_s: float
    end_window_s: float

    def as_dict(self) -> dict:
        """Plain dict for JSON: ``{"axes": {axis: {field: value}}, "tool_peak_error_um": ..., ...}``.

        Non-finite values (a settling time that never came: NaN) become ``None``, so
        ``json.dumps(..., allow_nan=False)`` works.
        """
        out: dict = {"axes": {name: {k: _json_float(v) for k, v in asdict(m).items()} for name, m in self.axes.items()}}
        for f in fields(self):
            if f.name != "axes":
                out[f.name] = _json_float(getattr(self, f.name))
        return out


def _json_float(v: float) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a number") from None
    rule = ">= 0" if allow_zero else "> 0"
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} = {v!r}: must be finite and {rule}")
    return v


def _result_robot(result: SimulationResult) -> Robot:
    rec = result.metadata.get("robot_record") if isinstance(result.metadata, dict) else None
    if rec is None:
        raise ValueError(
            "result.metadata has no 'robot_record' (the true robot of the run, stored by scaralab.simulate): "
            "pass robot= explicitly"
        )
    return Robot.from_dict(rec)


def _default_move_end(result: SimulationResult) -> float:
    mt = result.metadata.get("move_time") if isinstance(result.metadata, dict) else None
    if mt is not None:
        return float(mt)
    moving = np.flatnonzero(np.any(np.abs(result.qd_ref) > MOVING, axis=1))
    return float(result.t[moving[-1]]) if moving.size else 0.0


def _check_series(result: SimulationResult) -> int:
    t = np.asarray(result.t)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"result.t has shape {t.shape}: must be (T,) with T >= 1")
    n = t.size
    for name in ("q_ref", "qd_ref", "q", "torque_cmd", "current"):
        a = np.asarray(getattr(result, name))
        if a.shape != (n, 4):
            raise ValueError(f"result.{name} has shape {a.shape}: must be ({n}, 4) like result.t")
    return n


def run_metrics(
    result: SimulationResult,
    robot: Robot | None = None,
    *,
    move_end: float | None = None,
    settle_counts: float = 20.0,
    settle_hold: float = 0.05,
    end_window: float = 0.05,
) -> RunMetrics:
    """Servo metrics of one run (see :class:`AxisMetrics` for each field).

    ``robot`` (for the encoder quanta and the lever arms) defaults to the true robot stored in
    ``result.metadata["robot_record"]``. ``move_end`` [s] defaults to ``result.metadata["move_time"]``, else the
    last sample time at which any axis's qd_ref is non-zero, else 0. ``settle_counts`` is the half-width of the
    settling band in encoder counts, ``settle_hold`` [s] how long the error must stay inside it, ``end_window`` [s]
    the final span over which the end error is averaged (samples with t ≥ t_end − end_window).
    """
    _check_series(result)
    settle_counts = _check_positive("settle_counts", settle_counts)
    settle_hold = _check_positive("settle_hold", settle_hold)
    end_window = _check_positive("end_window", end_window)
    if robot is None:
        robot = _result_robot(result)
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: the encoder resolution for counts is missing")
    move_end = _check_positive("move_end", _default_move_end(result) if move_end is None else move_end, allow_zero=True)

    t = np.ascontiguousarray(result.t, dtype=float)
    q_ref, q, torque, current = (
        np.ascontiguousarray(getattr(result, k), dtype=float) for k in ("q_ref", "q", "torque_cmd", "current")
    )
    quanta = encoder_quanta(robot)
    out = np.empty((4, N_AXIS_METRICS))
    tool = np.empty(N_TOOL_METRICS)
    trig = np.empty((q_ref.shape[0], N_TRIG))
    reference_trig(q_ref, trig)
    metrics_kernel(
        t, q_ref, q, torque, current, trig, quanta, link_lengths(robot), move_end, settle_counts, settle_hold,
        end_window, out, tool,
    )  # fmt: skip
    return metrics_from_arrays(out, tool, move_end, settle_counts, settle_hold, end_window)


def encoder_quanta(robot: Robot) -> np.ndarray:
    """One encoder count of each axis [rad, rad, rad, m] (the unit of the ``*_counts`` metrics)."""
    return np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])


def link_lengths(robot: Robot) -> np.ndarray:
    """The three rotary link lengths [m] (lever arms and tool error)."""
    return np.array([link.length for link in robot.links.as_tuple()], dtype=float)


def metrics_from_arrays(
    out: np.ndarray, tool: np.ndarray, move_end: float, settle_counts: float, settle_hold: float, end_window: float
) -> RunMetrics:
    """A :class:`RunMetrics` from the kernel's arrays (``out`` (4, 13) in ``AXIS_METRIC_FIELDS`` order)."""
    axes = {
        name: AxisMetrics(**{k: float(out[j, m]) for m, k in enumerate(AXIS_METRIC_FIELDS)})
        for j, name in enumerate(JOINT_NAMES)
    }
    return RunMetrics(
        axes=axes,
        tool_peak_error_um=float(tool[0]),
        tool_rms_error_um=float(tool[1]),
        move_end_s=move_end,
        settle_counts=settle_counts,
        settle_hold_s=settle_hold,
        end_window_s=end_window,
    )


def ratios(baseline: RunMetrics, other: RunMetrics, field: str = "peak_error_rad") -> dict[str, float]:
    """``baseline / other`` of one :class:`AxisMetrics` field per axis (how many times better ``other`` is);
    inf where other is 0 and baseline is not, NaN where both are 0 (or either is NaN)."""
    if field not in AXIS_METRIC_FIELDS:
        raise ValueError(f"field = {field!r}: must be one of {', '.join(AXIS_METRIC_FIELDS)}")
    out: dict[str, float] = {}
    for name, b in baseline.axes.items():
        if name not in other.axes:
            continue
        num, den = float(getattr(b, field)), float(getattr(other.axes[name], field))
        if math.isnan(num) or math.isnan(den):
            out[name] = math.nan
        elif den == 0.0:
            out[name] = math.nan if num == 0.0 else math.copysign(math.inf, num)
        else:
            out[name] = num / den
    return out
