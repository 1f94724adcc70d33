"""The servo's two signal filters: the velocity estimate's low-pass and the acceleration feedforward's low-pass.

Both run once per *servo* sample, so their coefficient is a = 1 − exp(−2π·f·T_servo) (the step-invariant
discretisation of a first-order low-pass with cut-off f), not one computed with the current-loop period
T_servo / current_loop_ratio. Every check here uses a current-loop ratio > 1, where the two periods differ; the
expected values are written out from the formula, not taken from :func:`scaralab.control.low_pass_alpha`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scaralab
from scaralab.control import (
    Measurement,
    Reference,
    ServoConfig,
    ServoController,
    low_pass_alpha,
)
from scaralab.control.layout import C_ACC_ALPHA, C_VEL_ALPHA
from scaralab.control.servo import pack_controller
from scaralab.model.params import P_G, P_MZ, pack
from scaralab.sim import Conditions, Scenario, simulate
from scaralab.trajectory import Hold, TimeLaw, concatenate, joint_move

ROBOT = scaralab.paper_robot()
POSE = np.array([0.3, 1.2, -0.7, 0.1])


def _alpha(f_hz: float, servo_rate_hz: float) -> float:
    """1 − exp(−2π·f·T_servo), written out."""
    return 1.0 - math.exp(-2.0 * math.pi * f_hz / servo_rate_hz)


# (servo rate, current-loop ratio, velocity filter, acceleration filter); every filter below the servo Nyquist rate
RATES = [
    (4000.0, 4, 1500.0, 100.0),  # the defaults
    (4000.0, 2, 400.0, 25.0),
    (8000.0, 8, 3000.0, 500.0),
    (2000.0, 3, 900.0, 60.0),
    (1000.0, 1, 200.0, 10.0),
]


@pytest.mark.parametrize(("rate", "ratio", "f_vel", "f_acc"), RATES)
def test_filter_coefficients_use_the_servo_period(rate, ratio, f_vel, f_acc):
    config = ServoConfig(
        servo_rate_hz=rate, current_loop_ratio=ratio, velocity_filter_hz=f_vel, acceleration_filter_hz=f_acc
    )
    cfg, _, _ = pack_controller(config, ROBOT)
    assert cfg[C_VEL_ALPHA] == pytest.approx(_alpha(f_vel, rate), rel=1e-14)
    assert cfg[C_ACC_ALPHA] == pytest.approx(_alpha(f_acc, rate), rel=1e-14)
    # the controller packs the same arrays
    cfg_ctrl, _, _ = ServoController(config, ROBOT).arrays
    np.testing.assert_array_equal(cfg_ctrl, cfg)


def test_filters_off_give_coefficient_one():
    config = ServoConfig(velocity_filter_hz=None, acceleration_filter_hz=None)
    cfg, _, _ = pack_controller(config, ROBOT)
    assert cfg[C_VEL_ALPHA] == 1.0 and cfg[C_ACC_ALPHA] == 1.0


@pytest.mark.parametrize("f_hz", [10.0, 100.0, 1500.0])
def test_low_pass_alpha_is_step_invariant(f_hz):
    # y += a (x − y) from rest under a unit step equals the continuous filter's 1 − exp(−t/τ) at every sample
    dt = 2.5e-4
    a = low_pass_alpha(f_hz, dt)
    y, out = 0.0, []
    for _ in range(50):
        y += a * (1.0 - y)
        out.append(y)
    t = dt * np.arange(1, 51)
    np.testing.assert_allclose(out, 1.0 - np.exp(-2.0 * np.pi * f_hz * t), rtol=1e-12, atol=1e-15)
    assert low_pass_alpha(None, dt) == 1.0


@pytest.mark.parametrize(("rate", "ratio", "f_vel"), [(4000.0, 4, 1500.0), (4000.0, 4, 200.0), (8000.0, 2, 500.0)])
def test_velocity_estimate_answers_a_speed_step_as_the_servo_rate_filter(rate, ratio, f_vel):
    # the encoder stands still until sample n0, then moves at w: the encoder difference steps from 0 to w on sample
    # n0 + 1, and the filtered estimate is w·(1 − exp(−2π f k T_servo)) k samples after n0
    config = ServoConfig(
        law="independent",
        servo_rate_hz=rate,
        current_loop_ratio=ratio,
        ideal_current_loop=True,
        velocity_filter_hz=f_vel,
    )
    ctrl = ServoController(config, ROBOT)
    state = ctrl.initial_state()
    period = 1.0 / rate
    w = np.array([0.5, -0.3, 0.2, 0.01])
    n0, n_total = 5, 40
    estimates = []
    for n in range(n_total):
        q = POSE + w * period * max(n - n0, 0)
        ref = Reference(q=q, qd=np.zeros(4), qdd=np.zeros(4))
        _, state = ctrl.step(state, n * ratio, Measurement(q=q, current=np.zeros(4)), ref)
        estimates.append(state.velocity_estimate)
    estimates = np.array(estimates)
    np.testing.assert_array_equal(estimates[: n0 + 1], 0.0)
    k = np.arange(n_total - n0)[:, None]
    expected = w * (1.0 - np.exp(-2.0 * np.pi * f_vel * period * k))
    # equal to the rounding of the encoder difference (q ≈ 1 rad differenced over 250 µs): measured 4.6e-12 relative;
    # the current-loop period in the coefficient would be off by tens of per cent
    np.testing.assert_allclose(estimates[n0:], expected, rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize(("ratio", "f_acc"), [(4, 100.0), (2, 30.0)])
def test_acceleration_feedforward_is_the_servo_rate_filter_of_the_reference(ratio, f_acc):
    # decoupled cascade, exact nominal model: the Z feedforward force is m_z (ã + g), with ã the low-passed
    # reference acceleration; a trapezoid on Z after a hold steps q̈_ref from 0 to A at sample n0, so
    # ã[n] = A (1 − exp(−2π f (n − n0 + 1) T_servo)) during the acceleration phase
    rate = 4000.0
    config = ServoConfig(
        law="decoupled_feedforward",
        servo_rate_hz=rate,
        current_loop_ratio=ratio,
        ideal_current_loop=True,
        acceleration_filter_hz=f_acc,
    )
    move = joint_move(ROBOT, POSE, POSE + [0, 0, 0, 0.02], law=TimeLaw.TRAPEZOID, duration=0.2)
    traj = concatenate(Hold(POSE, 0.01), move)
    cond = Conditions(ideal_sensors=True, friction=False)
    res = simulate(Scenario(robot=ROBOT, trajectory=traj, servo=config, conditions=cond, duration=0.04))
    acc_ref = res.qdd_ref[:, 3]
    n0 = int(np.flatnonzero(acc_ref)[0])
    assert n0 == 40  # the hold lasts 10 ms = 40 samples
    big_a = acc_ref[n0]
    assert np.all(acc_ref[n0:] == big_a)  # still accelerating at the end (the phase lasts 50 ms)
    p = pack(ROBOT)
    filtered = res.torque_ff[:, 3] / p[P_MZ] - p[P_G]
    np.testing.assert_allclose(filtered[:n0], 0.0, atol=1e-12)
    k = np.arange(1, acc_ref.size - n0 + 1)
    expected = big_a * (1.0 - np.exp(-2.0 * np.pi * f_acc * k / rate))
    # force/mass − g loses a few ulps of g (9.8 m/s²): measured 2.7e-15 m/s² against A = 2 m/s²
    np.testing.assert_allclose(filtered[n0:], expected, rtol=0, atol=1e-12 * abs(big_a))
