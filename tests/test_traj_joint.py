"""Time laws and synchronised joint moves: end points, finite differences, limits, synchronisation, clamping."""

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from scaralab import paper_robot
from scaralab.trajectory import (
    DoubleSShape,
    PlanningError,
    QuinticShape,
    SpeedSet,
    TimeLaw,
    TrapezoidShape,
    joint_move,
    optimal_profile,
)

ROBOT = paper_robot()
Q_A = np.array([0.0, 0.0, 0.0, 0.05])
Q_B = np.array([np.pi * 0.9, -2.5, 1.0, 0.20])


def _fd_errors(traj, n=300, h=1e-6):
    t = np.linspace(0.0, traj.duration, n)[1:-1]
    a, b, c = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    scale_v = max(1.0, np.abs(a.qd).max())
    scale_a = max(1.0, np.abs(a.qdd).max())
    return (
        np.abs((b.q - c.q) / (2 * h) - a.qd).max() / scale_v,
        np.abs((b.qd - c.qd) / (2 * h) - a.qdd).max() / scale_a,
    )


@pytest.mark.parametrize(
    "shape", [QuinticShape(), TrapezoidShape(0.2), TrapezoidShape(0.5), DoubleSShape(0.1, 0.3), DoubleSShape(0.25, 0.5)]
)
def test_shape_boundary_values_and_peaks(shape):
    tau = np.linspace(0, 1, 20001)
    f, f1, f2, f3 = shape.evaluate(tau)
    assert f[0] == 0.0 and abs(f[-1] - 1.0) < 1e-14
    assert abs(f1[0]) < 1e-12 and abs(f1[-1]) < 1e-12
    assert np.all(np.diff(f) >= -1e-15)
    pv, pa, pj = shape.peaks
    assert np.abs(f1).max() == pytest.approx(pv, rel=1e-6)
    assert np.abs(f2).max() == pytest.approx(pa, rel=1e-3)
    # numerical integration of the derivatives returns the function
    assert np.allclose(np.cumsum(f1[:-1] * np.diff(tau))[-1], 1.0, atol=1e-3)


@pytest.mark.parametrize("law", list(TimeLaw))
def test_joint_move_end_points_exact_and_synchronised(law):
    tr = joint_move(ROBOT, Q_A, Q_B, law=law)
    assert np.array_equal(tr.sample(0.0).q, Q_A)
    assert np.array_equal(tr.sample(tr.duration).q, Q_B)
    # all axes at rest at both ends, and all move during the whole interval (start and finish together)
    for t in (0.0, tr.duration):
        s = tr.sample(t)
        assert np.allclose(s.qd, 0, atol=1e-9)
        if law is not TimeLaw.TRAPEZOID:  # the trapezoid's acceleration jumps at both ends
            assert np.allclose(s.qdd, 0, atol=1e-6)
    # every moving axis is still on its way just before the end and already moving just after the start
    near = tr.sample(np.array([0.02, 0.98]) * tr.duration)
    assert np.all(near.q[0] != Q_A) and np.all(near.q[1] != Q_B)
    assert np.all(np.abs(near.qd) > 0)


@pytest.mark.parametrize("law", list(TimeLaw))
def test_joint_move_derivatives_match_finite_differences(law):
    tr = joint_move(ROBOT, Q_A, Q_B, law=law)
    ev, ea = _fd_errors(tr)
    assert ev < 1e-6
    # the trapezoid's acceleration jumps: a central difference straddling a jump is off; ignore those few points
    if law is not TimeLaw.TRAPEZOID:
        assert ea < 1e-5


@pytest.mark.parametrize("law", list(TimeLaw))
def test_joint_move_within_speed_set_and_slowest_axis_saturates(law):
    speed = SpeedSet.from_robot(ROBOT, velocity_scale=0.5, jerk_time=0.03)
    tr = joint_move(ROBOT, Q_A, Q_B, law=law, speed=speed)
    e = tr.extrema()
    tol = 1 + 1e-9
    assert np.all(e.qd_max <= np.array(speed.velocity) * tol)
    assert np.all(e.qdd_max <= np.array(speed.acceleration) * tol)
    if law in (TimeLaw.SCURVE, TimeLaw.RUCKIG):
        assert np.all(e.qddd_max <= np.array(speed.jerk) * tol)
    ratios = np.concatenate([e.qd_max / speed.velocity, e.qdd_max / speed.acceleration])
    assert ratios.max() > 0.97  # time-optimal for its shape: some bound is (nearly) active


def test_scurve_time_matches_ruckig_for_a_single_axis():
    speed = SpeedSet.from_robot(ROBOT)
    for d in (0.001, 0.05, 0.5, 3.0):
        a = joint_move(ROBOT, [0, 0, 0, 0], [d, 0, 0, 0], law=TimeLaw.SCURVE, speed=speed)
        b = joint_move(ROBOT, [0, 0, 0, 0], [d, 0, 0, 0], law=TimeLaw.RUCKIG, speed=speed)
        assert a.duration == pytest.approx(b.duration, rel=1e-6)


def test_sample_clamps_and_grid_is_integer_indexed():
    tr = joint_move(ROBOT, Q_A, Q_B)
    s = tr.sample(np.array([-1.0, tr.duration + 1.0]))
    assert np.array_equal(s.q[0], Q_A) and np.array_equal(s.q[1], Q_B)
    assert not np.any(s.qd) and not np.any(s.qdd)
    dt = 2.5e-4
    g = tr.sample_grid(dt)
    k = np.arange(len(g.t))
    assert np.array_equal(g.t, k * dt)
    assert g.t[-1] >= tr.duration and g.t[-1] - dt < tr.duration
    assert g.q.shape == (len(k), 4) and g.qdd.shape == (len(k), 4)
    one = tr.sample(0.1)
    assert one.q.shape == (4,)


def test_explicit_duration_and_immutability():
    tr = joint_move(ROBOT, Q_A, Q_B, law=TimeLaw.QUINTIC, duration=2.0)
    assert tr.duration == 2.0
    with pytest.raises(AttributeError):
        tr._duration = 3.0
    assert tr.segments[0].t_end == 2.0


def test_joint_move_refuses_positions_outside_limits():
    with pytest.raises(PlanningError, match="elbow"):
        joint_move(ROBOT, Q_A, [0, 3.2, 0, 0.1])


@seed(20240601)
@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=8, max_size=8), st.sampled_from(list(TimeLaw)))
def test_random_moves_respect_bounds(vals, law):
    lims = ROBOT.limits.as_tuple()
    mid = np.array([0.5 * (lo + hi) for lo, hi in (lim.position for lim in lims)])
    half = np.array([0.5 * (hi - lo) for lo, hi in (lim.position for lim in lims)]) * 0.999
    q0 = mid + half * np.array(vals[:4])
    q1 = mid + half * np.array(vals[4:])
    speed = SpeedSet.from_robot(ROBOT)
    tr = joint_move(ROBOT, q0, q1, law=law, speed=speed)
    e = tr.extrema()
    assert np.all(e.qd_max <= np.array(speed.velocity) * (1 + 1e-7))
    assert np.all(e.qdd_max <= np.array(speed.acceleration) * (1 + 1e-7))
    assert np.allclose(tr.sample(tr.duration).q, q1, atol=1e-12)


def test_optimal_profile_trapezoid_triangle_case():
    p = optimal_profile(TimeLaw.TRAPEZOID, 0.01, 6.0, 30.0)
    assert p.duration == pytest.approx(2 * np.sqrt(0.01 / 30.0))
