"""Fidelity of the servo model: Table 2 readings, the current loop, ideal velocity sensing, the computed-torque
integral and the bandwidth match between computed torque and the cascade."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

import scaralab
from scaralab.control import (
    AxisCascadeGains,
    AxisPD,
    CascadeGains,
    ComputedTorqueGains,
    Measurement,
    Reference,
    ServoConfig,
    ServoController,
    Table2Reading,
    table2_gains,
)
from scaralab.control.blocks import current_step
from scaralab.model.records import Payload
from scaralab.sim import Conditions, Mismatch, Scenario, simulate
from scaralab.synthesis import cascade_bandwidth, matched_computed_torque, matched_pd, pd_bandwidth
from scaralab.trajectory import Hold, TimeLaw, joint_move

ROBOT = scaralab.paper_robot()
POSE = np.array([0.3, 1.2, -0.7, 0.1])


# Reference values: the printed Table 2 (P, I, D = 100, 10, 10; speed 80, 10; current 10, 500) converted by hand.
@pytest.mark.parametrize(
    "reading, expected",
    [
        (Table2Reading.SERIES, (100, 1000, 0.010, 80, 800, 10, 5000)),
        (Table2Reading.SERIES_TD, (100, 1000, 1.0, 80, 800, 10, 5000)),
        (Table2Reading.PARALLEL, (100, 10, 0.010, 80, 10, 10, 500)),
        (Table2Reading.PARALLEL_D_SECONDS, (100, 10, 10.0, 80, 10, 10, 500)),
        (Table2Reading.INTEGRAL_TIME_MS, (100, 1e4, 0.010, 80, 8000, 10, 20)),
    ],
)
def test_table2_readings(reading, expected):
    keys = ("position_p", "position_i", "position_d", "speed_p", "speed_i", "current_p", "current_i")
    got = table2_gains(reading)
    assert tuple(got[k] for k in keys) == pytest.approx(expected, rel=1e-12)
    assert AxisCascadeGains.table2(reading).position_i == pytest.approx(expected[1])


def test_default_gains_are_the_series_reading():
    g = AxisCascadeGains()
    for k, v in table2_gains(Table2Reading.SERIES).items():
        assert getattr(g, k) == v


def test_table2_gains_rejects_a_non_reading():
    with pytest.raises(ValueError, match="reading = 'series': must be a Table2Reading"):
        table2_gains("series")


def test_paper_windings_put_their_pole_on_the_current_pi_zero():
    g = AxisCascadeGains()
    for d in ROBOT.drives.as_tuple():
        assert d.motor.inductance / d.motor.resistance == pytest.approx(g.current_p / g.current_i, rel=1e-12)


def _locked_rotor_step(axis: int, t_end: float, ratio: int = 4):
    """Current response of one axis' winding (rotor locked, so no back-EMF) to a 1 A current command, through the
    controller's own current PI kernel and the exact solution of L di/dt = v − R i over each held tick."""
    cfg = ServoConfig(law="independent", current_loop_ratio=ratio, back_emf_feedforward=False)
    cfg_arr, gains, _ = ServoController(cfg, ROBOT).arrays
    m = ROBOT.drives.as_tuple()[axis].motor
    h = cfg.base_period
    state = ServoController(cfg, ROBOT).initial_state().axes
    i_cmd = np.zeros(4)
    i_cmd[axis] = 1.0
    i, v = np.zeros(4), np.zeros(4)
    a = math.exp(-m.resistance / m.inductance * h)
    out = []
    n = int(round(t_end / h))
    for _ in range(n):
        current_step(cfg_arr, gains, state, i_cmd, i, v)
        i[axis] = i[axis] * a + v[axis] / m.resistance * (1 - a)
        out.append(i[axis])
    return np.arange(1, n + 1) * h, np.array(out)


@pytest.mark.parametrize("axis", [0, 1, 2, 3])
def test_current_loop_reaches_its_command_without_a_slow_tail(axis):
    # with the PI zero on the winding pole the loop is first order, time constant L/K_p (0.16–0.6 ms): 99 % within
    # 5 time constants and no slow tail (the former motor data reached only 99 % after 50 ms)
    m = ROBOT.drives.as_tuple()[axis].motor
    tau = m.inductance / AxisCascadeGains().current_p
    t, i = _locked_rotor_step(axis, 0.05)
    assert i[np.searchsorted(t, 5 * tau + 2.5e-4)] >= 0.99
    assert np.all(np.abs(i[t > 8 * tau + 2.5e-4] - 1.0) < 2e-3)


def _ct_run(ideal_velocity: bool, wn: float):
    pd = AxisPD(natural_frequency=wn)
    servo = ServoConfig(
        law="computed_torque",
        ideal_current_loop=True,
        current_loop_ratio=1,
        acceleration_filter_hz=None,
        computed_torque=ComputedTorqueGains(shoulder=pd, elbow=pd, wrist=pd, z=pd),
    )
    traj = joint_move(ROBOT, [0.0, 0.0, 0.0, 0.1], [math.pi, 0.0, 0.0, 0.1], law=TimeLaw.QUINTIC, duration=1.5)
    cond = Conditions(ideal_sensors=True, ideal_velocity=ideal_velocity, friction=False, substeps=4)
    return simulate(Scenario(robot=ROBOT, trajectory=traj, servo=servo, conditions=cond, duration=1.6))


def test_ideal_velocity_removes_the_difference_floor_of_computed_torque():
    wn = 2 * math.pi * 20
    est = np.abs(_ct_run(False, wn).error[:, :3]).max()
    ideal = np.abs(_ct_run(True, wn).error[:, :3]).max()
    assert est > 1e-5  # the backward difference lags half a sample: a floor of tens of µrad
    assert ideal < 0.05 * est


def test_ideal_velocity_through_the_one_tick_interface():
    cfg = ServoConfig(law="computed_torque", ideal_current_loop=True, current_loop_ratio=1)
    ctrl = ServoController(cfg, ROBOT)
    ref = Reference(POSE, np.zeros(4), np.zeros(4))
    qd = np.array([0.1, -0.2, 0.3, 0.0])
    _, s = ctrl.step(ctrl.initial_state(), 0, Measurement(POSE, np.zeros(4), qd=qd), ref)
    assert s.velocity_estimate == pytest.approx(qd, abs=0)
    _, s = ctrl.step(ctrl.initial_state(), 0, Measurement(POSE, np.zeros(4)), ref)
    assert s.velocity_estimate == pytest.approx(np.zeros(4), abs=0)


def _z_static_error(integral: float) -> float:
    wn = 60.0
    pd = AxisPD(natural_frequency=wn, integral=integral)
    servo = ServoConfig(
        law="computed_torque",
        ideal_current_loop=True,
        current_loop_ratio=1,
        computed_torque=ComputedTorqueGains(shoulder=pd, elbow=pd, wrist=pd, z=pd),
    )
    robot = ROBOT.with_payload(Payload.wafer(0.300, offset=0.1))
    cond = Conditions(ideal_sensors=True, friction=False, substeps=2)
    res = simulate(
        Scenario(robot=robot, trajectory=Hold(POSE, 2.0), servo=servo, conditions=cond, mismatch=Mismatch(mass=0.9))
    )
    return float(np.abs(res.error[-400:, 3]).max())


def test_computed_torque_integral_removes_the_static_error_of_a_mass_error():
    # Z carries gravity: with 10 % less nominal mass, a PD leaves e = ΔG/(M̂·Kp) (about 0.27 mm here)
    without = _z_static_error(0.0)
    with_i = _z_static_error(10 * 60.0**2)
    assert without > 1e-4
    assert with_i < 1e-3 * without


def test_computed_torque_integral_must_keep_the_error_dynamics_stable():
    with pytest.raises(scaralab.ParameterError, match="integral = .* must be < Kp·Kd"):
        AxisPD(natural_frequency=10.0, integral=2000.0)


def test_pd_bandwidth_closed_form_against_python_control():
    for wn, z in [(60.0, 1.0), (60.0, 0.7), (150.0, 0.5)]:
        t = ct.feedback(ct.tf([2 * z * wn, wn * wn], [1, 0, 0]), 1)
        assert pd_bandwidth(wn, z) == pytest.approx(ct.bandwidth(t), rel=5e-3)
        assert matched_pd(pd_bandwidth(wn, z), damping=z).natural_frequency == pytest.approx(wn, rel=1e-9)


def test_cascade_bandwidth_against_a_frequency_sweep():
    g = AxisCascadeGains()
    j, kt = 1.3, 3.0
    bw = cascade_bandwidth(g, j, kt)
    s = ct.tf("s")
    pid = g.position_p + g.position_i / s + g.position_d * s / (g.derivative_filter * s + 1)
    inner = ct.feedback((g.speed_p + g.speed_i / s) * kt / (j * s), 1)
    t = ct.feedback(pid * inner / s, 1)
    w = np.linspace(0.5 * bw, 2 * bw, 20001)
    mag = np.abs(t(1j * w))
    crossing = w[np.flatnonzero(mag < 1 / math.sqrt(2))[0]]
    assert bw == pytest.approx(crossing, rel=1e-3)


def test_matched_computed_torque_on_the_paper_robot():
    # reference values of this design (Table 2 series reading, M_jj at the extended pose): the cascade's closed loop
    # has 139–154 rad/s; computed torque at ζ = 1 matches it with ωn ≈ 56–62 rad/s (T's bandwidth ≈ 2.49·ωn)
    gains, bws = matched_computed_torque(ROBOT, CascadeGains(), [0.0, 0.0, 0.0, 0.1])
    assert 135 < min(bws.values()) < max(bws.values()) < 160
    for name, pd in zip(("shoulder", "elbow", "wrist", "z"), gains.as_tuple()):
        assert pd_bandwidth(pd.natural_frequency) == pytest.approx(bws[name], rel=1e-9)
        assert 50 < pd.natural_frequency < 65


def test_bandwidth_inputs_are_checked():
    with pytest.raises(ValueError, match="inertia = -1.0 kg·m²: must be a finite number > 0"):
        cascade_bandwidth(AxisCascadeGains(), -1.0, 3.0)
    with pytest.raises(ValueError, match="bandwidth = nan rad/s"):
        matched_pd(float("nan"))


def test_a_uniform_mass_and_inertia_factor_only_scales_the_rigid_body_model():
    # the bare Table 3 robot (no rotors, no payload): M̂ = k·M, Ĉ = k·C exactly, so the coupling ratios are exact
    from scaralab.sim.conditions import nominal_robot

    bare = scaralab.paper_robot(drives=False)
    k = 1.2
    nom = nominal_robot(bare, Mismatch(mass=k, inertia=k), np.random.default_rng(0))
    rng = np.random.default_rng(3)
    q = rng.uniform(-3, 3, (50, 4))
    qd = rng.uniform(-2, 2, (50, 4))
    m, m_nom = scaralab.mass_matrix(bare, q), scaralab.mass_matrix(nom, q)
    np.testing.assert_allclose(m_nom[..., :3, :3], k * m[..., :3, :3], rtol=1e-12)
    np.testing.assert_allclose(
        scaralab.coriolis_matrix(nom, q, qd)[..., :3, :3],
        k * scaralab.coriolis_matrix(bare, q, qd)[..., :3, :3],
        rtol=1e-12,
        atol=1e-15,
    )
    # a seeded spread changes the coupling ratios themselves
    spread = nominal_robot(bare, Mismatch(random_spread=0.2), np.random.default_rng(0))
    m_s = scaralab.mass_matrix(spread, q)
    assert np.max(np.abs(m_s[..., 0, 1] / m_s[..., 0, 0] - m[..., 0, 1] / m[..., 0, 0])) > 1e-2


def test_computed_torque_coupling_error_grows_with_the_seeded_spread():
    # decoupling under a coupling error (seeded per-link spread, not a uniform gain factor): the held axes' error
    # grows with the spread, from the sampling floor at zero
    traj = joint_move(ROBOT, [0, 0.5, -0.5, 0.1], [np.pi / 2, 0.5, -0.5, 0.1], law=TimeLaw.QUINTIC, duration=1.0)
    servo = ServoConfig(
        law="computed_torque", ideal_current_loop=True, current_loop_ratio=1, acceleration_filter_hz=None
    )
    cond = Conditions(ideal_sensors=True, ideal_velocity=True, friction=False, substeps=2)
    peaks = []
    for s in (0.0, 0.05, 0.1, 0.2):
        sc = Scenario(
            robot=ROBOT,
            trajectory=traj,
            servo=servo,
            conditions=cond,
            mismatch=Mismatch(random_spread=s),
            duration=1.1,
            seed=4,
        )
        peaks.append(np.abs(simulate(sc).error[:, 1:3]).max())
    assert peaks[0] < 1e-5  # the sampling floor (torque held over a servo period)
    assert np.all(np.diff(peaks) > 0)
    assert peaks[-1] > 10 * peaks[0]
