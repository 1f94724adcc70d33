"""The contract every registered control law passes (docs/architecture.md, "Adding a law").

Run over :data:`law_cases.CASES`, so a new law is tested by adding its case there:

* its compiled step equals its interpreted form (the same source with numba's JIT off, in a subprocess) over a
  whole run's measurements, to 1e-12 of each signal's peak;
* its linear model equals a small-signal sine sweep of the compiled closed loop at two poses (gain within
  0.01 %, phase within 0.01°; the figures measured are printed);
* its settled state is a fixed point of its step;
* its step does not touch its inputs;
* its parameters round-trip through a scenario file;
* its C code (the export's hook) defines its entry; what a law lacks raises the named error; nothing falls back
  to another law.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from law_cases import CASES, IDS, UNCOVERED

import scaralab
from scaralab.analysis.loops import loop_analysis
from scaralab.control import LawCapabilityMissing
from scaralab.control.laws import LAWS, ControlLaw
from scaralab.control.layout import N_WORK, S_ICMD, S_TAUFF
from scaralab.io import load_scenario
from scaralab.io.scenario_file import servo_table
from scaralab.sim import Scenario
from scaralab.sim.conditions import Conditions
from scaralab.sim.simulate import prepare_run
from scaralab.trajectory import TimeLaw, joint_move

HERE = Path(__file__).resolve().parent
ROBOT = scaralab.paper_robot()
REALISTIC = Conditions(ideal_sensors=False, ideal_velocity=False, friction=True, delay_samples=1)
LINEAR = Conditions(ideal_sensors=True, ideal_velocity=False, friction=False, delay_samples=1)
POSES = (np.array([0.3, 1.2, -0.7, 0.1]), np.array([-0.4, 2.0, -1.6, 0.05]))
SWEEP_HZ = (3.0, 12.0, 45.0)


def test_every_registered_law_has_a_case():
    assert not UNCOVERED, f"laws without a contract case in tests/contract/law_cases.py: {sorted(UNCOVERED)}"


# ------------------------------------------------------------------------------- compiled = interpreted


def _replay_inputs(case):
    """A realistic run's measured positions and velocities (the step's inputs, replayed open loop), the
    references and the law's arrays at its start."""
    move = joint_move(ROBOT, POSES[0], POSES[0] + [0.4, -0.3, 0.3, 0.02], law=TimeLaw.QUINTIC, duration=0.2)
    sc = Scenario(ROBOT, move, servo=case.servo, conditions=REALISTIC, duration=0.25, seed=3)
    res = scaralab.simulate(sc)
    run = prepare_run(sc)
    return {
        "key": run.law,
        "cfg": run.cfg,
        "gains": run.gains,
        "nominal": run.p_nom,
        "state": run.state,
        "q_meas": res.q_meas,
        "qd_meas": res.qd,
        "ref_q": run.ref_q,
        "ref_qd": run.ref_qd,
        "ref_qdd": run.ref_qdd,
    }


def replay(step, arrays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(current commands (N, 4), model torques (N, 4), final state) of ``step`` driven by the recorded inputs."""
    state = arrays["state"].copy()
    work = np.zeros((N_WORK, 4))
    n = arrays["q_meas"].shape[0]
    icmd, tau = np.zeros((n, 4)), np.zeros((n, 4))
    for k in range(n):
        step(arrays["cfg"], arrays["gains"], arrays["nominal"], state, arrays["q_meas"][k].copy(),
             arrays["qd_meas"][k].copy(), arrays["ref_q"], arrays["ref_qd"], arrays["ref_qdd"], k, work)  # fmt: skip
        icmd[k], tau[k] = state[:, S_ICMD], state[:, S_TAUFF]
    return icmd, tau, state


@pytest.fixture(scope="module")
def interpreted(tmp_path_factory):
    """Every case's replay with numba's JIT off (the laws' pure Python source), in one subprocess."""
    folder = tmp_path_factory.mktemp("interpreted")
    cases = {}
    for case in CASES:
        arrays = _replay_inputs(case)
        np.savez(folder / f"{case.id}.npz", **{k: v for k, v in arrays.items() if k != "key"})
        cases[case.id] = arrays
    (folder / "cases.json").write_text(json.dumps({c.id: cases[c.id]["key"] for c in CASES}))
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    subprocess.run([sys.executable, str(HERE / "_interpreted.py"), str(folder)], check=True, env=env, cwd=HERE)
    return cases, {c.id: np.load(folder / f"{c.id}.out.npz") for c in CASES}


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_compiled_step_equals_its_interpreted_form(case, interpreted):
    inputs, outputs = interpreted
    arrays = inputs[case.id]
    step = LAWS[case.servo.law].step_function()
    icmd, tau, state = replay(step, arrays)
    ref = outputs[case.id]
    assert np.all(np.isfinite(icmd)) and np.ptp(icmd) > 0.0
    for name, got, want in (("current", icmd, ref["icmd"]), ("torque", tau, ref["tau"]), ("state", state,
                                                                                         ref["state"])):  # fmt: skip
        scale = np.maximum(np.max(np.abs(want), axis=0), 1e-300)
        worst = float(np.max(np.abs(got - want) / scale))
        assert worst <= 1e-12, (case.id, name, worst)


# ------------------------------------------------------------------------------- linear model = sine sweep


class _Sine:
    """Hold ``q0``; axis ``axis`` follows q0 + amplitude·sin(ωt) (q, q̇, q̈ consistent)."""

    def __init__(self, q0, axis, amplitude, frequency_hz, duration):
        self.q0, self.axis, self.amplitude, self.duration = q0, axis, amplitude, duration
        self.w = 2 * math.pi * frequency_hz

    def sample(self, t):
        from scaralab.trajectory import TrajectorySample

        t = np.asarray(t, float)
        q = np.tile(self.q0, (t.size, 1))
        qd, qdd = np.zeros((t.size, 4)), np.zeros((t.size, 4))
        a, w = self.amplitude, self.w
        q[:, self.axis] += a * np.sin(w * t)
        qd[:, self.axis] = a * w * np.cos(w * t)
        qdd[:, self.axis] = -a * w * w * np.sin(w * t)
        return TrajectorySample(t=t, q=q, qd=qd, qdd=qdd)


def _measured(servo, q0, axis: int, f_hz: float, amplitude: float = 20e-6) -> complex:
    """q/q_ref at f_hz of the compiled loop: least squares over whole periods after the transient has gone."""
    w = 2 * math.pi * f_hz
    period = 1.0 / f_hz
    n_per = max(3, math.ceil(0.3 / period))
    duration = 1.5 + n_per * period
    sc = Scenario(ROBOT, _Sine(q0, axis, amplitude, f_hz, duration), servo=servo, conditions=LINEAR, duration=duration)
    res = scaralab.simulate(sc)
    n_keep = round(n_per * period * servo.servo_rate_hz)
    t, y = res.t[-n_keep:], res.q[-n_keep:, axis] - q0[axis]
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return (c[0] + 1j * c[1]) / amplitude


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_linear_model_equals_a_sine_sweep_of_the_compiled_loop(case):
    worst_gain, worst_phase = 0.0, 0.0
    for q0 in POSES:
        sc = Scenario(ROBOT, _Sine(q0, 0, 1e-6, 1.0, 1.0), servo=case.servo, conditions=LINEAR)
        la = loop_analysis(sc, pose=q0, frequencies=2 * math.pi * np.array(SWEEP_HZ))
        assert la.stable, case.id
        for axis, name in enumerate(scaralab.JOINT_NAMES):
            predicted = la.axes[name].reference_response
            for k, f in enumerate(SWEEP_HZ):
                m = _measured(case.servo, q0, axis, f)
                gain = abs(abs(m) / abs(predicted[k]) - 1.0)
                phase = abs(math.degrees(float(np.angle(m / predicted[k]))))
                worst_gain, worst_phase = max(worst_gain, gain), max(worst_phase, phase)
                assert gain < 1e-4 and phase < 0.01, (case.id, q0, name, f, m, predicted[k])
    print(f"{case.id}: linear model vs sine sweep, worst gain {100 * worst_gain:.2g} %, phase {worst_phase:.2g}°")


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_a_pose_independent_feedback_is_the_same_at_two_poses(case):
    """A law that declares its feedback (inputs e, w) the same at every pose (the tuner then builds it once)."""
    law = LAWS[case.servo.law]
    if not law.feedback_independent_of_pose(case.servo):
        pytest.skip(f"{case.id}: the law's feedback depends on the pose")
    ks = [law.linear_controller(case.servo, ROBOT, q) for q in POSES]
    ns = [np.asarray(law.command_matrix(case.servo, ROBOT, q), float) for q in POSES]
    z = np.exp(1j * 2 * math.pi * np.array([1.0, 30.0, 300.0]) * case.servo.servo_period)
    resp = []
    for k in ks:
        a, b, c, d = (np.asarray(m, float) for m in (k.A, k.B, k.C, k.D))
        resp.append([c @ np.linalg.solve(zk * np.eye(a.shape[0]) - a, b[:, :8]) + d[:, :8] for zk in z])
    np.testing.assert_allclose(resp[0], resp[1], rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(ns[0], ns[1])


# ------------------------------------------------------------------------------- fixed point, inputs, files


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_settled_state_is_a_fixed_point(case):
    q = POSES[1]
    ctrl = scaralab.control.ServoController(case.servo, ROBOT)
    # the holding current of a mismatched plant on Z (the laws with integral action there carry the difference)
    # and the nominal one (zero) on the rotary axes
    hold = ctrl.settled_state(q).axes[:, S_ICMD] * np.array([1.0, 1.0, 1.0, 1.1])
    if case.id != "computed_torque_statespace":  # integral action on every rotary axis: any current holds
        hold = hold + np.array([0.3, -0.2, 0.1, 0.0])
    state = ctrl.settled_state(q, current=hold)
    meas = scaralab.control.Measurement(q=q, current=hold)
    ref = scaralab.control.Reference(q=q, qd=np.zeros(4), qdd=np.zeros(4))
    s1 = ctrl.step(state, 0, meas, ref)[1]
    s2 = ctrl.step(s1, 4, meas, ref)[1]
    np.testing.assert_allclose(s1.axes[:, S_ICMD], hold, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(s2.axes, s1.axes, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_the_step_does_not_touch_its_inputs(case):
    arrays = _replay_inputs(case)
    step = LAWS[case.servo.law].step_function()
    inputs = ("cfg", "gains", "nominal", "ref_q", "ref_qd", "ref_qdd")
    before = {k: arrays[k].copy() for k in inputs}
    q, qd = arrays["q_meas"][5].copy(), arrays["qd_meas"][5].copy()
    q0, qd0 = q.copy(), qd.copy()
    state = arrays["state"].copy()
    step(arrays["cfg"], arrays["gains"], arrays["nominal"], state, q, qd, arrays["ref_q"], arrays["ref_qd"],
         arrays["ref_qdd"], 5, np.zeros((N_WORK, 4)))  # fmt: skip
    for k in inputs:
        assert np.array_equal(arrays[k], before[k]), k
    assert np.array_equal(q, q0) and np.array_equal(qd, qd0)
    assert not np.array_equal(state, arrays["state"])  # it did advance its own state


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_parameters_round_trip_through_a_scenario_file(case, tmp_path):
    data = {
        "robot": {"preset": "paper"},
        "trajectory": {"start": [0, 0, 0, 0.1], "end": [0.5, 0, 0, 0.1], "move_time": 0.5},
        "servo": servo_table(case.servo),
    }
    path = tmp_path / "scenario.toml"
    path.write_text(tomli_w.dumps(data))
    assert load_scenario(path).servo == case.servo


@pytest.mark.parametrize("name", sorted(LAWS))
def test_what_a_law_lacks_is_refused_by_name(name):
    law = LAWS[name]
    # every registered law has C code (checked tick for tick in tests/test_codegen.py): it defines its entry
    assert f"static inline void {law.c_entry}(" in law.c_source()
    bare = ControlLaw()
    bare.name = "bare"
    with pytest.raises(LawCapabilityMissing, match="control law 'bare' provides no C source"):
        bare.c_source()
    with pytest.raises(LawCapabilityMissing, match="control law 'bare' provides no linear model"):
        bare.linear_controller(None, ROBOT, np.zeros(4))
    with pytest.raises(LawCapabilityMissing, match="control law 'bare' provides no compiled step"):
        bare.step_function()
