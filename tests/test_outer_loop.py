"""Computed torque's state-space outer loop: the compiled block against python-control, the built-in PD/PID
realised as a block, discretisation and realisation, and the validation of blocks."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest

import scaralab
from scaralab.control import (
    AxisOuterLoop,
    AxisPD,
    ComputedTorqueGains,
    Measurement,
    OuterLoops,
    Reference,
    ServoConfig,
    ServoController,
)
from scaralab.sim import Conditions, Mismatch, Scenario, simulate
from scaralab.synthesis import OuterLoopError, outer_loop, pd_outer_loop
from scaralab.trajectory import TimeLaw, joint_move

ROBOT = scaralab.paper_robot()
DT = 2.5e-4
POSE = np.array([0.3, 1.2, -0.7, 0.1])


def _lead_lag() -> ct.TransferFunction:
    # a PD with a roll-off pole and a lag for integral-like low-frequency gain: v = K (s + z)/(s + p) · e
    s = ct.tf("s")
    return 3600.0 * (1 + s / 30.0) / (1 + s / 3000.0) * (s + 10.0) / (s + 0.1)


def _block_response(loop: AxisOuterLoop, u: np.ndarray) -> np.ndarray:
    """v_k of the block for inputs u_k = (e_k, ė_k), straight from its matrices."""
    a, b, c, d = loop.matrices()
    x = np.zeros(loop.order)
    out = []
    for uk in u:
        out.append(float((c @ x + d @ uk)[0]))
        x = a @ x + b @ uk
    return np.array(out)


def test_compiled_block_matches_python_control_on_a_lead_lag():
    # drive the controller one servo sample at a time with a chirp of position error on the elbow (measured
    # velocity 0, no reference velocity or acceleration): v recovered from the current command must equal the
    # discrete system's forced response
    sysd = ct.sample_system(ct.ss(_lead_lag()), DT, method="tustin")
    loop = outer_loop(_lead_lag(), DT)
    cfg = ServoConfig(
        law="computed_torque",
        ideal_current_loop=True,
        current_loop_ratio=1,
        acceleration_filter_hz=None,
        outer=OuterLoops(elbow=loop),
    )
    ctrl = ServoController(cfg, ROBOT)
    n = 400
    t = np.arange(n) * DT
    e = 1e-4 * np.sin(2 * np.pi * (5 + 200 * t / t[-1]) * t)
    m = scaralab.mass_matrix(ROBOT, POSE)
    g = scaralab.gravity(ROBOT, POSE)
    kts = np.array([d.motor.torque_constant for d in ROBOT.drives.as_tuple()])
    state = ctrl.initial_state()
    v = []
    for k in range(n):
        ref_q = POSE.copy()
        ref_q[1] += e[k]
        cmd, state = ctrl.step(
            state, k, Measurement(POSE, np.zeros(4), qd=np.zeros(4)), Reference(ref_q, np.zeros(4), np.zeros(4))
        )
        # τ = M̂(q)(q̈_d + v) + Ĉq̇ + Ĝ with q̇ = 0 and q̈_d = 0: the elbow's v is (M⁻¹(τ − G))_elbow
        v.append(np.linalg.solve(m, cmd.current * kts - g)[1])
    _, expected = ct.forced_response(sysd, t, e)
    np.testing.assert_allclose(np.array(v), expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))
    # and the block's own recursion gives the same sequence
    np.testing.assert_allclose(
        _block_response(loop, np.c_[e, 0 * e]), expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected))
    )


@pytest.mark.parametrize("integral", [0.0, 10 * 60.0**2])
def test_state_space_pd_equals_the_built_in_pd(integral):
    # realistic sensing (quantised encoders, estimated velocity), simulated current loops, friction, delay, mismatch
    pd = AxisPD(natural_frequency=60.0, integral=integral)
    gains = ComputedTorqueGains(shoulder=pd, elbow=pd, wrist=pd, z=pd)
    base = ServoConfig(law="computed_torque", computed_torque=gains)
    block = pd_outer_loop(pd, base.servo_period)
    assert block.order == 1
    as_blocks = base.model_copy(update={"outer": OuterLoops(shoulder=block, elbow=block, wrist=block, z=block)})
    traj = joint_move(ROBOT, [0, 0.5, -0.5, 0.1], [1.0, 1.5, 0.5, 0.12], law=TimeLaw.QUINTIC, duration=0.6)
    runs = []
    for servo in (base, as_blocks):
        sc = Scenario(
            robot=ROBOT,
            trajectory=traj,
            servo=servo,
            conditions=Conditions(delay_samples=1),
            mismatch=Mismatch(random_spread=0.1),
            duration=0.8,
            seed=3,
        )
        runs.append(simulate(sc))
    scale = np.max(np.abs(runs[0].error))
    assert np.max(np.abs(runs[0].error - runs[1].error)) < 1e-12 * max(scale, 1e-12) + 1e-15
    np.testing.assert_allclose(runs[1].current_cmd, runs[0].current_cmd, rtol=1e-12, atol=1e-12)


def test_tustin_block_matches_the_continuous_response_below_a_tenth_of_the_rate():
    loop = outer_loop(_lead_lag(), DT)
    a, b, c, d = loop.matrices()
    sysd = ct.ss(a, b[:, :1], c, d[:, :1], DT)
    f = np.logspace(0, math.log10(400), 40)  # up to a tenth of the 4 kHz servo rate
    w = 2 * np.pi * f
    hc = np.array([complex(_lead_lag()(1j * x)) for x in w])
    hd = np.array([complex(sysd(np.exp(1j * x * DT))) for x in w])
    assert np.max(np.abs(np.abs(hd) / np.abs(hc) - 1)) < 0.02
    assert np.max(np.abs(np.degrees(np.angle(hd / hc)))) < 2.0


def test_prewarping_matches_the_response_exactly_at_its_frequency():
    f0 = 800.0
    loop = outer_loop(_lead_lag(), DT, prewarp_hz=f0)
    a, b, c, d = loop.matrices()
    z = np.exp(1j * 2 * np.pi * f0 * DT)
    hd = complex((c @ np.linalg.solve(z * np.eye(loop.order) - a, b[:, :1]) + d[:, :1])[0, 0])
    hc = complex(_lead_lag()(1j * 2 * np.pi * f0))
    assert abs(hd / hc - 1) < 1e-9


def test_zoh_and_discrete_inputs():
    s = ct.tf("s")
    k = 100.0 / (s / 200.0 + 1)
    zoh = outer_loop(k, DT, method="zoh")
    expected = ct.sample_system(ct.ss(k), DT, method="zoh")
    assert np.allclose(np.linalg.eigvals(zoh.matrices()[0]), np.linalg.eigvals(expected.A))
    # a discrete system at the servo period passes through (balanced only)
    again = outer_loop(expected, DT)
    u = np.c_[np.random.default_rng(0).normal(size=50), np.zeros(50)]
    np.testing.assert_allclose(_block_response(again, u), _block_response(zoh, u), rtol=1e-12, atol=1e-12)


def test_two_input_block_reads_the_velocity_error():
    k = ct.ss([], [], [], [[3600.0, 120.0]])  # a static PD gain [Kp, Kd]
    loop = outer_loop(k, DT, inputs="position_velocity")
    assert loop.order == 0 and loop.d == (3600.0, 120.0)


def test_balancing_keeps_the_transfer_function():
    # a badly scaled realisation of the lead-lag: states scaled by 1e6
    sys = ct.ss(_lead_lag())
    t = np.diag([1e6, 1e-3])
    bad = ct.ss(np.linalg.inv(t) @ sys.A @ t, np.linalg.inv(t) @ sys.B, sys.C @ t, sys.D)
    a, b, c, d = outer_loop(bad, DT).matrices()
    assert np.max(np.abs(a)) < 1e3 and np.max(np.abs(b)) < 1e6  # scaled back
    ref = outer_loop(_lead_lag(), DT)
    u = np.c_[np.random.default_rng(1).normal(size=80), np.zeros(80)]
    got = _block_response(
        AxisOuterLoop(a=tuple(map(tuple, a)), b=tuple(map(tuple, b)), c=tuple(c[0]), d=tuple(d[0]), dt=DT), u
    )
    np.testing.assert_allclose(got, _block_response(ref, u), rtol=1e-9, atol=1e-6)


def test_blocks_are_validated():
    with pytest.raises(OuterLoopError, match="inputs and 1 outputs"):
        outer_loop(ct.ss([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]]), DT)
    with pytest.raises(OuterLoopError, match="must be 0.00025 s"):
        outer_loop(ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1e-3), DT)
    s = ct.tf("s")
    with pytest.raises(OuterLoopError, match="at most 12"):
        outer_loop(ct.ss(ct.tf([1.0], np.poly(-np.arange(1, 15)))), DT)
    with pytest.raises(OuterLoopError, match="method = 'euler'"):
        outer_loop(1 / (s + 1), DT, method="euler")
    with pytest.raises(scaralab.ParameterError, match="spectral radius"):
        AxisOuterLoop(a=((1.5,),), b=((1.0, 0.0),), c=(1.0,), dt=DT)
    with pytest.raises(scaralab.ParameterError, match="must be 1 \\(one per state\\) of 2|b has 0 rows"):
        AxisOuterLoop(a=((0.5,),), c=(1.0,), dt=DT)
    with pytest.raises(scaralab.ParameterError, match="must equal the servo period"):
        ServoConfig(outer=OuterLoops(elbow=AxisOuterLoop(d=(1.0, 0.0), dt=1e-3)))
