"""The compiled metrics pass against an independent vectorised numpy implementation of the same definitions.

The reference below is the array formulation the metrics had before they moved into one compiled pass (numpy
reductions, ``joint_positions`` / ``forward_kinematics`` of the model, run boundaries from ``np.diff``): sums differ
only in their order, so sums and RMS agree to rounding, and peaks, overshoot and settling times exactly; the tool
error, which the kernel takes as an exact difference, agrees to the reference's own rounding (1e-10 µm).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from scaralab.analysis import AXIS_METRIC_FIELDS, run_metrics
from scaralab.model import forward_kinematics, joint_positions, paper_robot
from scaralab.model.records import JOINT_NAMES
from scaralab.sim.result import SimulationResult

_EXACT = {"peak_error_rad", "peak_error_counts", "overshoot_rad", "settling_time_s", "peak_torque_nm", "peak_current_a"}


def _settling(t, inside, hold, origin):
    n, k = inside.shape
    out = np.full(k, np.nan)
    if n == 0:
        return out
    pad = np.zeros((1, k), dtype=bool)
    edges = np.diff(np.vstack([pad, inside, pad]).astype(np.int8), axis=0)
    for j in range(k):
        starts = np.flatnonzero(edges[:, j] == 1)
        ends = np.flatnonzero(edges[:, j] == -1) - 1
        ok = np.flatnonzero(t[ends] - t[starts] >= hold - 1e-9 * hold)
        if ok.size:
            s = starts[ok[0]]
            out[j] = 0.0 if s == 0 else t[s] - origin
    return out


def reference_metrics(robot, t, q_ref, q, torque, current, move_end, counts=20.0, hold=0.05, window=0.05):
    e = q_ref - q
    ae = np.abs(e)
    quanta = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])
    pts = joint_positions(robot, q_ref[:, :3])
    arms = np.linalg.norm(pts[:, 3, None, :] - pts[:, (0, 1, 2), :], axis=-1)
    e_tool = np.empty_like(ae)
    e_tool[:, :3] = ae[:, :3] * arms
    e_tool[:, 3] = ae[:, 3]
    e_tool *= 1e6

    def peak(a):
        return np.max(np.abs(a), axis=0)

    def rms(a):
        return np.sqrt(np.mean(np.square(a), axis=0))

    tail = t >= t[-1] - window
    after = t >= move_end
    dq = q_ref[-1] - q_ref[0]
    if np.any(after):
        past = np.max(np.sign(dq) * (q[after] - q_ref[-1]), axis=0)
        overshoot = np.where(np.abs(dq) < 1e-12, np.max(ae[after], axis=0), np.maximum(past, 0.0))
    else:
        overshoot = np.full(4, np.nan)
    settling = _settling(t[after], ae[after] <= counts * quanta, hold, move_end)
    tool = (
        np.linalg.norm(
            forward_kinematics(robot, q_ref[:, :3])[:, :2] - forward_kinematics(robot, q[:, :3])[:, :2], axis=-1
        )
        * 1e6
    )
    cols = {
        "peak_error_rad": peak(e),
        "rms_error_rad": rms(e),
        "peak_error_counts": peak(e) / quanta,
        "rms_error_counts": rms(e) / quanta,
        "peak_error_um": peak(e_tool),
        "rms_error_um": rms(e_tool),
        "end_error_rad": np.mean(e[tail], axis=0),
        "overshoot_rad": overshoot,
        "settling_time_s": settling,
        "peak_torque_nm": peak(torque),
        "rms_torque_nm": rms(torque),
        "peak_current_a": peak(current),
        "rms_current_a": rms(current),
    }
    return cols, float(np.max(tool)), float(np.sqrt(np.mean(tool**2)))


def _result(t, q_ref, q, torque, current, move_time):
    z = np.zeros_like(q)
    return SimulationResult(
        t=t, q_ref=q_ref, qd_ref=z, qdd_ref=z, q=q, qd=z, q_meas=q, qd_est=z, current_cmd=current,
        torque_cmd=torque, current=current, voltage=z, torque_ff=z, disturbance=z, events=(),
        metadata={"move_time": move_time},
    )  # fmt: skip


def _compare(robot, t, q_ref, q, torque, current, move_end):
    m = run_metrics(_result(t, q_ref, q, torque, current, move_end), robot)
    cols, tool_peak, tool_rms = reference_metrics(robot, t, q_ref, q, torque, current, move_end)
    for f in AXIS_METRIC_FIELDS:
        got = np.array([getattr(m.axes[a], f) for a in JOINT_NAMES])
        if f in _EXACT:
            np.testing.assert_array_equal(got, cols[f], err_msg=f)
        else:
            np.testing.assert_allclose(got, cols[f], rtol=1e-12, atol=1e-300, err_msg=f)
    # the reference subtracts two tool positions (~0.5 m each): its rounding is ~1e-16 m, i.e. 1e-10 µm
    assert m.tool_peak_error_um == pytest.approx(tool_peak, rel=1e-12, abs=1e-9)
    assert m.tool_rms_error_um == pytest.approx(tool_rms, rel=1e-12, abs=1e-9)


@given(st.integers(0, 2**32 - 1), st.integers(2, 400), st.floats(0.0, 1.2))
def test_kernel_matches_the_vectorised_reference_on_random_runs(seed, n, move_frac):
    rng = np.random.default_rng(seed)
    robot = paper_robot()
    t = np.arange(n) / 1000.0
    q_ref = np.cumsum(rng.normal(0, 0.01, (n, 4)), axis=0)
    q_ref[:, 3] = 0.1
    # errors of a few encoder counts, with stretches inside the settling band
    q = q_ref - rng.normal(0, 1e-5, (n, 4)) * (rng.random((n, 1)) < 0.7)
    torque = rng.normal(0, 5, (n, 4))
    current = rng.normal(0, 2, (n, 4))
    _compare(robot, t, q_ref, q, torque, current, move_frac * t[-1])


def test_kernel_matches_the_vectorised_reference_on_a_simulated_run():
    from pathlib import Path

    from scaralab.io import load_scenario
    from scaralab.sim import simulate

    root = Path(__file__).resolve().parents[1]
    res = simulate(load_scenario(root / "examples/scenarios/shoulder_180_decoupled_feedforward.toml"))
    robot = paper_robot()
    _compare(robot, res.t, res.q_ref, res.q, res.torque_cmd, res.current, res.metadata["move_time"])


def test_tool_error_small_angle_series_is_continuous_with_the_trig_branch():
    from scaralab.analysis.metrics_kernel import _sin_versin

    for d in (1e-3 * (1 - 1e-15), 1e-3, -1e-3 * (1 + 1e-15), 3e-4, 1e-9, 0.0):
        s, v = _sin_versin(d)
        assert s == pytest.approx(np.sin(d), rel=2e-16, abs=0)
        assert v == pytest.approx(2 * np.sin(d / 2) ** 2, rel=4e-16, abs=0)
