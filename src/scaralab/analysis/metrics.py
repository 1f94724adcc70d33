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

from ..model.kinematics import forward_kinematics, joint_positions
from ..model.records import JOINT_NAMES, Robot
from ..sim.result import SimulationResult

__all__ = [
    "TrackingMetrics",
    "tracking_metrics",
    "AxisMetrics",
    "RunMetrics",
    "AXIS_METRIC_FIELDS",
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

_TOOL, _SHOULDER, _ELBOW, _WRIST = 3, 0, 1, 2  # rows of joint_positions(...) (..., 4, 2)
_MOVING = 1e-12  # |Δq_ref| or |qd_ref| below this counts as "does not move"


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
    moving = np.flatnonzero(np.any(np.abs(result.qd_ref) > _MOVING, axis=1))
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


def _settling_times(t: np.ndarray, inside: np.ndarray, hold: float, origin: float) -> np.ndarray:
    """Per column of ``inside`` (n, k): time from ``origin`` to the entry that starts the first run of inside
    samples lasting ≥ ``hold`` seconds (t[last inside sample] − t[entry]); 0 for an entry at t[0]; NaN if none."""
    n, k = inside.shape
    out = np.full(k, np.nan)
    if n == 0:
        return out
    pad = np.zeros((1, k), dtype=bool)
    edges = np.diff(np.vstack([pad, inside, pad]).astype(np.int8), axis=0)  # (n + 1, k): +1 entry, −1 exit
    tol = 1e-9 * hold
    for j in range(k):  # over axes only; the samples are handled vectorised
        starts = np.flatnonzero(edges[:, j] == 1)
        ends = np.flatnonzero(edges[:, j] == -1) - 1  # last inside sample of each run
        ok = np.flatnonzero(t[ends] - t[starts] >= hold - tol)
        if ok.size:
            s = starts[ok[0]]
            out[j] = 0.0 if s == 0 else t[s] - origin
    return out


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

    t = np.asarray(result.t, dtype=float)
    q_ref = np.asarray(result.q_ref, dtype=float)
    q = np.asarray(result.q, dtype=float)
    e = q_ref - q
    ae = np.abs(e)
    quanta = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])

    # lever arms at the reference pose: XY distance from each rotary joint's axis to the tool point
    pts = joint_positions(robot, q_ref[:, :3])  # (T, 4, 2)
    arms = np.linalg.norm(pts[:, _TOOL, None, :] - pts[:, (_SHOULDER, _ELBOW, _WRIST), :], axis=-1)  # (T, 3)
    e_tool = np.empty_like(ae)
    e_tool[:, :3] = ae[:, :3] * arms
    e_tool[:, 3] = ae[:, 3]
    e_tool *= 1e6

    def peak(a: np.ndarray) -> np.ndarray:
        return np.max(np.abs(a), axis=0)

    def rms(a: np.ndarray) -> np.ndarray:
        return np.sqrt(np.mean(np.square(a), axis=0))

    tail = t >= t[-1] - end_window
    end_error = np.mean(e[tail], axis=0)

    after = t >= move_end
    dq = q_ref[-1] - q_ref[0]
    if np.any(after):
        direction = np.sign(dq)
        past = np.max(direction * (q[after] - q_ref[-1]), axis=0)
        overshoot = np.where(np.abs(dq) < _MOVING, np.max(ae[after], axis=0), np.maximum(past, 0.0))
    else:
        overshoot = np.full(4, np.nan)
    inside = ae[after] <= settle_counts * quanta
    settling = _settling_times(t[after], inside, settle_hold, move_end)

    xy_ref = forward_kinematics(robot, q_ref[:, :3])[:, :2]
    xy = forward_kinematics(robot, q[:, :3])[:, :2]
    tool_err = np.linalg.norm(xy_ref - xy, axis=-1) * 1e6

    cols = {
        "peak_error_rad": peak(e),
        "rms_error_rad": rms(e),
        "peak_error_counts": peak(e) / quanta,
        "rms_error_counts": rms(e) / quanta,
        "peak_error_um": peak(e_tool),
        "rms_error_um": rms(e_tool),
        "end_error_rad": end_error,
        "overshoot_rad": overshoot,
        "settling_time_s": settling,
        "peak_torque_nm": peak(result.torque_cmd),
        "rms_torque_nm": rms(result.torque_cmd),
        "peak_current_a": peak(result.current),
        "rms_current_a": rms(result.current),
    }
    axes = {name: AxisMetrics(**{k: float(v[j]) for k, v in cols.items()}) for j, name in enumerate(JOINT_NAMES)}
    return RunMetrics(
        axes=axes,
        tool_peak_error_um=float(np.max(tool_err)),
        tool_rms_error_um=float(np.sqrt(np.mean(tool_err**2))),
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
