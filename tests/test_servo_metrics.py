"""Servo metrics (``scaralab.analysis.run_metrics``) against hand-computed values on synthetic signals."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import scaralab
from scaralab.analysis import AXIS_METRIC_FIELDS, AxisMetrics, RunMetrics, ratios, run_metrics
from scaralab.sim.result import SimulationResult

SCENARIO = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "shoulder_180_independent.toml"
ROBOT = scaralab.paper_robot()
Q_ROT = 2 * math.pi / 4e6  # one count of the paper robot's 4·10⁶-count rotary encoders [rad]
BAND = 20 * Q_ROT  # the default settling band, ±20 counts [rad]
DT = 1e-3


def make_result(t, q_ref, q, *, qd_ref=None, torque=None, current=None, metadata=None, robot=ROBOT):
    """A SimulationResult from hand-made signals (all other series zero)."""
    t = np.asarray(t, float)
    n = t.size
    z = np.zeros((n, 4))
    meta = {"robot_record": robot.to_dict(), "scenario": "synthetic"}
    meta.update(metadata or {})
    return SimulationResult(
        t=t,
        q_ref=np.asarray(q_ref, float),
        qd_ref=z.copy() if qd_ref is None else np.asarray(qd_ref, float),
        qdd_ref=z.copy(),
        q=np.asarray(q, float),
        qd=z.copy(),
        q_meas=np.asarray(q, float),
        qd_est=z.copy(),
        current_cmd=z.copy() if current is None else np.asarray(current, float),
        torque_cmd=z.copy() if torque is None else np.asarray(torque, float),
        current=z.copy() if current is None else np.asarray(current, float),
        voltage=z.copy(),
        torque_ff=z.copy(),
        disturbance=z.copy(),
        metadata=meta,
    )


def grid(duration: float, dt: float = DT) -> np.ndarray:
    return np.arange(int(round(duration / dt)) + 1) * dt


def with_error(t, e, q_ref=None, **kw):
    """Result whose error q_ref − q is ``e`` (T, 4); reference ``q_ref`` (default: the zero pose)."""
    q_ref = np.zeros((t.size, 4)) if q_ref is None else np.asarray(q_ref, float)
    return make_result(t, q_ref, q_ref - e, **kw)


# ---------------------------------------------------------------------------------------------------------------
# errors in rad, counts and µm
# ---------------------------------------------------------------------------------------------------------------


def test_paper_robot_encoder_quantum_is_2pi_over_4e6():
    assert ROBOT.drives.shoulder.encoder.quantum(rotary=True) == pytest.approx(Q_ROT, rel=1e-15)
    assert ROBOT.reach == pytest.approx(0.75)


def test_error_ramp_peak_rms_counts_and_um_at_the_zero_pose():
    t = np.linspace(0.0, 1.0, 1001)
    a = 2e-3  # rad/s
    e = np.zeros((t.size, 4))
    e[:, 0] = a * t
    m = run_metrics(with_error(t, e), move_end=0.0)
    s = m.axes["shoulder"]
    n = t.size
    rms = a * math.sqrt((2 * n - 1) / (6 * (n - 1)))  # sqrt(mean((k/(n-1))²)), k = 0..n-1
    assert s.peak_error_rad == pytest.approx(a, rel=1e-12)
    assert s.rms_error_rad == pytest.approx(rms, rel=1e-12)
    assert s.peak_error_counts == pytest.approx(a / Q_ROT, rel=1e-12)
    assert s.rms_error_counts == pytest.approx(rms / Q_ROT, rel=1e-12)
    # at q = 0 the tool is 0.75 m from the shoulder axis
    assert s.peak_error_um == pytest.approx(a * 0.75 * 1e6, rel=1e-12)
    assert s.rms_error_um == pytest.approx(rms * 0.75 * 1e6, rel=1e-12)
    # the combined XY tool error of a pure shoulder rotation by a·t is the chord 2·0.75·sin(a·t/2)
    chord = 2 * 0.75 * np.sin(a * t / 2) * 1e6
    assert m.tool_peak_error_um == pytest.approx(chord.max(), rel=1e-9)
    assert m.tool_rms_error_um == pytest.approx(math.sqrt(np.mean(chord**2)), rel=1e-9)
    for other in ("elbow", "wrist", "z"):
        ax = m.axes[other]
        assert ax.peak_error_rad == ax.rms_error_rad == ax.peak_error_um == ax.end_error_rad == 0.0


def test_lever_arms_follow_the_reference_pose():
    r1, r2, r3 = (link.length for link in ROBOT.links.as_tuple())
    t = grid(0.2)
    n = t.size
    c = 1e-4
    e = np.full((n, 4), c)
    # extended pose: shoulder arm R1+R2+R3, elbow arm R2+R3, wrist arm R3
    m = run_metrics(with_error(t, e), move_end=0.0)
    assert m.axes["shoulder"].peak_error_um == pytest.approx(c * (r1 + r2 + r3) * 1e6, rel=1e-12)
    assert m.axes["elbow"].peak_error_um == pytest.approx(c * (r2 + r3) * 1e6, rel=1e-12)
    assert m.axes["wrist"].peak_error_um == pytest.approx(c * r3 * 1e6, rel=1e-12)
    assert m.axes["z"].peak_error_um == pytest.approx(c * 1e6, rel=1e-12)
    assert m.axes["z"].peak_error_counts == pytest.approx(c * ROBOT.drives.z.encoder.counts, rel=1e-12)
    # elbow at 90°: the tool sits at (R1, R2 + R3); wrist at 90° as well: tool at (R1 − R3, R2)
    q_ref = np.tile([0.3, math.pi / 2, 0.0, 0.1], (n, 1))
    m = run_metrics(with_error(t, e, q_ref), move_end=0.0)
    assert m.axes["shoulder"].peak_error_um == pytest.approx(c * math.hypot(r1, r2 + r3) * 1e6, rel=1e-12)
    assert m.axes["elbow"].peak_error_um == pytest.approx(c * (r2 + r3) * 1e6, rel=1e-12)
    q_ref = np.tile([0.0, math.pi / 2, math.pi / 2, 0.0], (n, 1))
    m = run_metrics(with_error(t, e, q_ref), move_end=0.0)
    assert m.axes["shoulder"].peak_error_um == pytest.approx(c * math.hypot(r1 - r3, r2) * 1e6, rel=1e-12)
    assert m.axes["elbow"].peak_error_um == pytest.approx(c * math.hypot(r2, r3) * 1e6, rel=1e-12)
    assert m.axes["wrist"].peak_error_um == pytest.approx(c * r3 * 1e6, rel=1e-12)


def test_lever_arm_is_taken_per_sample():
    # the elbow folds from 0 to 180° while the shoulder error is constant: the shoulder arm shrinks from
    # R1+R2+R3 to |R1 − R2 − R3|, so peak = c·(R1+R2+R3) and the µm RMS follows the arm over time
    r1, r2, r3 = (link.length for link in ROBOT.links.as_tuple())
    t = grid(1.0)
    n = t.size
    q_ref = np.zeros((n, 4))
    q_ref[:, 1] = math.pi * t
    c = 5e-5
    e = np.zeros((n, 4))
    e[:, 0] = c
    m = run_metrics(with_error(t, e, q_ref), move_end=1.0)
    arm = np.hypot(r1 + (r2 + r3) * np.cos(q_ref[:, 1]), (r2 + r3) * np.sin(q_ref[:, 1]))
    assert m.axes["shoulder"].peak_error_um == pytest.approx(c * arm.max() * 1e6, rel=1e-12)
    assert m.axes["shoulder"].rms_error_um == pytest.approx(c * math.sqrt(np.mean(arm**2)) * 1e6, rel=1e-12)
    assert arm.min() == pytest.approx(abs(r1 - r2 - r3), abs=1e-12)


def test_end_error_is_the_signed_mean_over_the_end_window():
    t = grid(1.0)
    e = np.zeros((t.size, 4))
    e[:, 0] = np.where(t < 0.8, 3e-4, -2e-5)  # constant over the last 0.2 s
    e[:, 1] = 1e-3 * t  # ramp: mean over [0.95, 1] is its midpoint 0.975e-3
    e[:, 2] = np.where(t < 0.5, 1e-3, 0.0)
    m = run_metrics(with_error(t, e), move_end=0.0)
    assert m.axes["shoulder"].end_error_rad == pytest.approx(-2e-5, rel=1e-12)
    assert m.axes["elbow"].end_error_rad == pytest.approx(0.975e-3, abs=1e-3 * DT)
    assert m.axes["wrist"].end_error_rad == 0.0
    m = run_metrics(with_error(t, e), move_end=0.0, end_window=0.5)
    assert m.axes["elbow"].end_error_rad == pytest.approx(0.75e-3, abs=1e-3 * DT)
    assert m.end_window_s == 0.5


def test_torque_and_current_peak_and_rms():
    period = 0.1
    t = np.arange(1000) * (period / 100)  # ten whole periods, endpoint excluded
    w = 2 * math.pi / period
    torque = np.zeros((t.size, 4))
    torque[:, 0] = 7.5 * np.sin(w * t)
    torque[:, 3] = -245.0  # Z holds its weight: constant, negative
    current = torque / np.array([3.0, 1.0, 1.0, 100.0])
    m = run_metrics(with_error(t, np.zeros((t.size, 4)), torque=torque, current=current), move_end=0.0)
    s, z = m.axes["shoulder"], m.axes["z"]
    assert s.peak_torque_nm == pytest.approx(7.5, rel=1e-12)
    assert s.rms_torque_nm == pytest.approx(7.5 / math.sqrt(2), rel=1e-12)
    assert s.peak_current_a == pytest.approx(2.5, rel=1e-12)
    assert s.rms_current_a == pytest.approx(2.5 / math.sqrt(2), rel=1e-12)
    assert z.peak_torque_nm == pytest.approx(245.0) and z.rms_torque_nm == pytest.approx(245.0)
    assert z.peak_current_a == pytest.approx(2.45) and z.rms_current_a == pytest.approx(2.45)
    assert m.axes["elbow"].peak_torque_nm == 0.0


# ---------------------------------------------------------------------------------------------------------------
# overshoot
# ---------------------------------------------------------------------------------------------------------------


def _move(t, start, end, t_move):
    """A quintic move start → end over [0, t_move], then holding."""
    s = np.clip(t / t_move, 0.0, 1.0)
    return start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _bump(t, t0, height, width=0.1):
    """0 before t0, then height·x·e^(1−x) with x = (t − t0)/width: peaks at t0 + width with ``height``."""
    x = np.clip((t - t0) / width, 0.0, None)
    return height * x * np.exp(1.0 - x)


@pytest.mark.parametrize("direction", [+1.0, -1.0])
def test_overshoot_is_measured_in_the_direction_of_the_move(direction):
    t = grid(1.5)
    n = t.size
    q_ref = np.zeros((n, 4))
    q_ref[:, 0] = _move(t, 0.0, direction * 1.0, 0.5)
    q = q_ref.copy()
    q[:, 0] += direction * _bump(t, 0.5, 3e-3)  # past the target: overshoot
    q[:, 1] = -direction * _bump(t, 0.5, 2e-3)  # the elbow holds: its excursion counts whichever the sign
    res = make_result(t, q_ref, q)
    m = run_metrics(res, move_end=0.5)
    assert m.axes["shoulder"].overshoot_rad == pytest.approx(3e-3, rel=1e-9)
    assert m.axes["elbow"].overshoot_rad == pytest.approx(2e-3, rel=1e-9)
    # staying short of the target is no overshoot
    q[:, 0] = q_ref[:, 0] - direction * _bump(t, 0.5, 3e-3)
    m = run_metrics(make_result(t, q_ref, q), move_end=0.5)
    assert m.axes["shoulder"].overshoot_rad == 0.0
    # an excursion before the move end does not count
    q[:, 0] = q_ref[:, 0] + direction * _bump(t, 0.1, 3e-3, width=0.05) * (t < 0.45)
    m = run_metrics(make_result(t, q_ref, q), move_end=0.5)
    assert m.axes["shoulder"].overshoot_rad == 0.0


def test_overshoot_past_the_final_reference_not_the_current_one():
    # the reference is still moving toward 1 at move_end = 0.4 (a caller's choice); q past the *final* value
    t = grid(1.0)
    n = t.size
    q_ref = np.zeros((n, 4))
    q_ref[:, 0] = _move(t, 0.0, 1.0, 0.5)
    q = q_ref.copy()
    q[:, 0] = np.where(t >= 0.6, 1.0 + 1e-3, q_ref[:, 0])
    m = run_metrics(make_result(t, q_ref, q), move_end=0.4)
    assert m.axes["shoulder"].overshoot_rad == pytest.approx(1e-3, rel=1e-9)


def test_overshoot_is_nan_without_samples_after_the_move_end():
    t = grid(0.5)
    m = run_metrics(with_error(t, np.zeros((t.size, 4))), move_end=0.8)
    assert all(math.isnan(a.overshoot_rad) for a in m.axes.values())
    assert all(math.isnan(a.settling_time_s) for a in m.axes.values())


# ---------------------------------------------------------------------------------------------------------------
# settling time
# ---------------------------------------------------------------------------------------------------------------


def test_settling_time_of_an_exponential_decay():
    t = grid(2.0)
    tau, e0, t_end = 0.05, 2e-3, 0.5
    e = np.zeros((t.size, 4))
    e[:, 0] = np.where(t < t_end, e0, e0 * np.exp(-(t - t_end) / tau))
    m = run_metrics(with_error(t, e), move_end=t_end)
    expected = tau * math.log(e0 / BAND)  # |e| = band
    ts = m.axes["shoulder"].settling_time_s
    assert expected <= ts + 1e-12 and ts <= expected + DT  # the first sample inside
    assert m.axes["elbow"].settling_time_s == 0.0  # no error at all
    # a band 10× wider is entered ln(10)·τ earlier
    m10 = run_metrics(with_error(t, e), move_end=t_end, settle_counts=200)
    assert m10.axes["shoulder"].settling_time_s == pytest.approx(expected - tau * math.log(10), abs=DT)
    assert m10.settle_counts == 200


def test_never_settling_gives_nan():
    t = grid(1.0)
    e = np.zeros((t.size, 4))
    e[:, 0] = 2 * BAND
    m = run_metrics(with_error(t, e), move_end=0.2)
    assert math.isnan(m.axes["shoulder"].settling_time_s)
    assert m.as_dict()["axes"]["shoulder"]["settling_time_s"] is None


def test_a_short_entry_that_leaves_again_does_not_count():
    t = grid(1.0)
    e = np.zeros((t.size, 4))
    inside_briefly = (t >= 0.3) & (t < 0.32)  # 20 ms inside, then out again
    e[:, 0] = np.where(t < 0.5, np.where(inside_briefly, 0.5 * BAND, 3 * BAND), 0.5 * BAND)
    m = run_metrics(with_error(t, e), move_end=0.2, settle_hold=0.05)
    assert m.axes["shoulder"].settling_time_s == pytest.approx(0.5 - 0.2, abs=1e-9)
    # with a hold of 10 ms the brief entry is enough
    m = run_metrics(with_error(t, e), move_end=0.2, settle_hold=0.01)
    assert m.axes["shoulder"].settling_time_s == pytest.approx(0.3 - 0.2, abs=1e-9)
    assert m.settle_hold_s == 0.01


def test_a_hold_cut_short_by_the_end_of_the_run_does_not_count():
    t = grid(1.0)
    e = np.zeros((t.size, 4))
    e[:, 0] = np.where(t < 0.97, 3 * BAND, 0.0)  # inside for the last 30 ms only
    m = run_metrics(with_error(t, e), move_end=0.2, settle_hold=0.05)
    assert math.isnan(m.axes["shoulder"].settling_time_s)
    m = run_metrics(with_error(t, e), move_end=0.2, settle_hold=0.03)
    assert m.axes["shoulder"].settling_time_s == pytest.approx(0.97 - 0.2, abs=1e-9)


def test_already_settled_at_the_move_end_gives_zero():
    t = grid(1.0)
    e = np.zeros((t.size, 4))
    e[:, 0] = np.where(t < 0.4, 5 * BAND, 0.9 * BAND)  # outside during the move, inside from before its end
    m = run_metrics(with_error(t, e), move_end=0.5)
    assert m.axes["shoulder"].settling_time_s == 0.0
    # a move end between two samples: still 0, and an entry later is timed from the move end itself
    m = run_metrics(with_error(t, e), move_end=0.4995)
    assert m.axes["shoulder"].settling_time_s == 0.0
    e[:, 0] = np.where(t < 0.6, 5 * BAND, 0.9 * BAND)
    m = run_metrics(with_error(t, e), move_end=0.4995)
    assert m.axes["shoulder"].settling_time_s == pytest.approx(0.6 - 0.4995, abs=1e-9)


def test_settling_band_is_in_counts_of_each_axis():
    t = grid(1.0)
    e = np.zeros((t.size, 4))
    q_z = 1.0 / ROBOT.drives.z.encoder.counts
    e[:, 3] = np.where(t < 0.3, 25 * q_z, 15 * q_z)  # 25 counts, then 15 (inside ±20)
    e[:, 0] = 15 * q_z  # far inside the rotary band (q_z ≪ one rotary count)
    m = run_metrics(with_error(t, e), move_end=0.1)
    assert m.axes["z"].settling_time_s == pytest.approx(0.3 - 0.1, abs=1e-9)
    assert m.axes["shoulder"].settling_time_s == 0.0


# ---------------------------------------------------------------------------------------------------------------
# defaults, validation, dict, ratios
# ---------------------------------------------------------------------------------------------------------------


def test_move_end_defaults():
    t = grid(1.0)
    n = t.size
    qd_ref = np.zeros((n, 4))
    qd_ref[(t > 0.1) & (t < 0.4), 2] = 0.3
    res = make_result(t, np.zeros((n, 4)), np.zeros((n, 4)), qd_ref=qd_ref)
    last = t[(t > 0.1) & (t < 0.4)][-1]
    assert run_metrics(res).move_end_s == pytest.approx(last)
    res = make_result(t, np.zeros((n, 4)), np.zeros((n, 4)), qd_ref=qd_ref, metadata={"move_time": 0.7})
    assert run_metrics(res).move_end_s == 0.7
    assert run_metrics(res, move_end=0.25).move_end_s == 0.25
    res = make_result(t, np.zeros((n, 4)), np.zeros((n, 4)))
    assert run_metrics(res).move_end_s == 0.0


def test_robot_defaults_to_the_record_in_the_metadata_and_is_required():
    t = grid(0.1)
    res = with_error(t, np.full((t.size, 4), 1e-4))
    assert run_metrics(res).as_dict() == run_metrics(res, ROBOT).as_dict()
    bare = dataclasses.replace(res, metadata={})
    with pytest.raises(ValueError, match="robot_record"):
        run_metrics(bare)
    assert run_metrics(bare, ROBOT).as_dict() == run_metrics(res).as_dict()
    with pytest.raises(ValueError, match="no drives"):
        run_metrics(bare, scaralab.paper_robot(drives=False))


@pytest.mark.parametrize(
    "kw, text",
    [
        ({"settle_counts": -1.0}, "settle_counts = -1.0: must be finite and > 0"),
        ({"settle_counts": 0.0}, "settle_counts = 0.0: must be finite and > 0"),
        ({"settle_hold": math.nan}, "settle_hold = nan: must be finite and > 0"),
        ({"end_window": math.inf}, "end_window = inf: must be finite and > 0"),
        ({"move_end": -0.1}, "move_end = -0.1: must be finite and >= 0"),
        ({"settle_counts": "many"}, "settle_counts = 'many': must be a number"),
    ],
)
def test_bad_arguments_are_named(kw, text):
    t = grid(0.1)
    res = with_error(t, np.zeros((t.size, 4)))
    with pytest.raises(ValueError) as info:
        run_metrics(res, **kw)
    assert str(info.value) == text


def test_bad_result_shapes_are_named():
    t = grid(0.1)
    res = with_error(t, np.zeros((t.size, 4)))
    with pytest.raises(ValueError, match=r"result.q has shape \(101, 3\)"):
        run_metrics(dataclasses.replace(res, q=res.q[:, :3]))
    with pytest.raises(ValueError, match="result.t has shape"):
        run_metrics(res.slice(0))


def test_as_dict_is_json_safe_and_complete():
    t = grid(0.3)
    e = np.zeros((t.size, 4))
    e[:, 0] = 1.0  # never settles: NaN settling time
    m = run_metrics(with_error(t, e), move_end=0.1)
    d = m.as_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert set(back["axes"]) == {"shoulder", "elbow", "wrist", "z"}
    assert set(back["axes"]["elbow"]) == set(AXIS_METRIC_FIELDS)
    assert back["axes"]["shoulder"]["settling_time_s"] is None
    assert back["axes"]["shoulder"]["peak_error_rad"] == 1.0
    for key in ("tool_peak_error_um", "tool_rms_error_um", "move_end_s", "settle_counts", "settle_hold_s"):
        assert key in back
    assert back["end_window_s"] == 0.05 and back["move_end_s"] == 0.1


def _metrics_with(**values) -> RunMetrics:
    base = dict.fromkeys(AXIS_METRIC_FIELDS, 1.0)
    axes = {}
    for name in ("shoulder", "elbow", "wrist", "z"):
        axes[name] = AxisMetrics(**{**base, "peak_error_rad": values.get(name, 1.0)})
    return RunMetrics(axes, 0.0, 0.0, 0.0, 20.0, 0.05, 0.05)


def test_ratios():
    baseline = _metrics_with(shoulder=8e-3, elbow=1e-3, wrist=0.0, z=0.0)
    other = _metrics_with(shoulder=1e-3, elbow=0.0, wrist=0.0, z=2e-6)
    r = ratios(baseline, other)
    assert r["shoulder"] == pytest.approx(8.0)
    assert r["elbow"] == math.inf
    assert math.isnan(r["wrist"])
    assert r["z"] == 0.0
    assert ratios(baseline, other, "rms_error_rad") == {"shoulder": 1.0, "elbow": 1.0, "wrist": 1.0, "z": 1.0}
    with pytest.raises(ValueError, match="field = 'peak': must be one of peak_error_rad"):
        ratios(baseline, other, "peak")


# ---------------------------------------------------------------------------------------------------------------
# properties
# ---------------------------------------------------------------------------------------------------------------


@given(seed=st.integers(0, 2**32 - 1), k=st.floats(0.01, 100.0))
def test_scaling_the_error_scales_peak_and_rms(seed, k):
    rng = np.random.default_rng(seed)
    t = grid(0.2)
    q_ref = np.tile(rng.uniform(-3, 3, 4), (t.size, 1))
    e = rng.normal(0.0, 1e-3, (t.size, 4)) * rng.uniform(0.1, 10, 4)
    m1 = run_metrics(with_error(t, e, q_ref), move_end=0.1)
    mk = run_metrics(with_error(t, k * e, q_ref), move_end=0.1)
    for name in m1.axes:
        a, b = m1.axes[name], mk.axes[name]
        for f in ("peak_error_rad", "rms_error_rad", "peak_error_counts", "rms_error_counts"):
            assert getattr(b, f) == pytest.approx(k * getattr(a, f), rel=1e-9)
        for f in ("peak_error_um", "rms_error_um", "end_error_rad"):
            assert getattr(b, f) == pytest.approx(k * getattr(a, f), rel=1e-9, abs=1e-15)
        for m in (a, b):
            assert m.rms_error_rad <= m.peak_error_rad * (1 + 1e-12)
            assert m.rms_error_um <= m.peak_error_um * (1 + 1e-12)
            assert abs(m.end_error_rad) <= m.peak_error_rad * (1 + 1e-12)
            assert m.overshoot_rad <= m.peak_error_rad * (1 + 1e-12)
    assert mk.tool_rms_error_um <= mk.tool_peak_error_um * (1 + 1e-12)


# ---------------------------------------------------------------------------------------------------------------
# a real run
# ---------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_run() -> SimulationResult:
    scenario = scaralab.load_scenario(SCENARIO)
    return scaralab.simulate(dataclasses.replace(scenario, duration=0.3))


def test_metrics_of_a_saved_and_reloaded_run_are_equal(short_run, tmp_path):
    m = run_metrics(short_run)
    back = scaralab.load_result(short_run.save(tmp_path / "run.npz"))
    assert run_metrics(back).as_dict() == m.as_dict()
    s = m.axes["shoulder"]
    assert s.peak_error_rad == pytest.approx(float(np.max(np.abs(short_run.error[:, 0]))), rel=1e-15)
    assert s.peak_error_counts == pytest.approx(s.peak_error_rad / Q_ROT, rel=1e-12)
    assert 0 < s.peak_error_um <= s.peak_error_rad * 0.75e6 * (1 + 1e-12)
    assert s.peak_torque_nm > 0 and s.peak_current_a > 0
    assert m.tool_peak_error_um > 0
