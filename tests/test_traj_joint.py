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


def _smooth(plus, minus, scale):
    """Rows where no component jumps between t − h and t + h (a jump is a sizeable part of the signal's peak)."""
    return np.all(np.abs(plus - minus) < 1e-3 * scale, axis=-1)


def _fd_errors(traj, n=300, h=1e-6):
    """Central-difference errors of q̇, q̈ and q⃛ relative to each signal's peak, skipping the times whose difference
    straddles a jump of the differentiated signal (the trapezoid's acceleration corners, the S-curves' jerk steps);
    also the fraction of times kept."""
    t = np.linspace(0.0, traj.duration, n)[1:-1]
    a, b, c = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    scale_v = max(1.0, np.abs(a.qd).max())
    scale_a = max(1.0, np.abs(a.qdd).max())
    scale_j = max(1.0, np.abs(a.qddd).max())
    smooth_a = _smooth(b.qdd, c.qdd, scale_a)
    smooth_j = smooth_a & _smooth(b.qddd, c.qddd, scale_j)
    return (
        np.abs((b.q - c.q) / (2 * h) - a.qd).max() / scale_v,
        np.abs((b.qd - c.qd) / (2 * h) - a.qdd)[smooth_a].max() / scale_a,
        np.abs((b.qdd - c.qdd) / (2 * h) - a.qddd)[smooth_j].max() / scale_j,
        min(smooth_a.mean(), smooth_j.mean()),
    )


SHAPES = [QuinticShape(), TrapezoidShape(0.2), TrapezoidShape(0.5), DoubleSShape(0.1, 0.3), DoubleSShape(0.25, 0.5)]


@pytest.mark.parametrize("shape", SHAPES)
def test_shape_boundary_values_and_peaks(shape):
    tau = np.linspace(0, 1, 20001)
    f, f1, f2, f3 = shape.evaluate(tau)
    assert f[0] == 0.0 and abs(f[-1] - 1.0) < 1e-14
    assert abs(f1[0]) < 1e-12 and abs(f1[-1]) < 1e-12
    assert np.all(np.diff(f) >= -1e-15)
    pv, pa, pj = shape.peaks
    assert np.abs(f1).max() == pytest.approx(pv, rel=1e-6)
    assert np.abs(f2).max() == pytest.approx(pa, rel=1e-3)
    if np.isfinite(pj):  # the trapezoid's jerk is a train of impulses (peak ∞), reported as zero between them
        assert np.abs(f3).max() == pytest.approx(pj, rel=1e-3)
    else:
        assert not np.any(f3)
    # numerical integration of the derivatives returns the function
    assert np.allclose(np.cumsum(f1[:-1] * np.diff(tau))[-1], 1.0, atol=1e-3)


@pytest.mark.parametrize("shape", SHAPES)
def test_shape_derivatives_match_finite_differences(shape):
    # the first three derivatives against central differences of s, s′, s″ on τ ∈ (0, 1), skipping a difference
    # that straddles a jump of the differentiated function (none does on this grid: every point is kept)
    tau = np.linspace(0.0, 1.0, 2000)[1:-1]
    h = 1e-7
    f, f1, f2, f3 = shape.evaluate(tau)
    fp, f1p, f2p, f3p = shape.evaluate(tau + h)
    fm, f1m, f2m, f3m = shape.evaluate(tau - h)
    s1, s2, s3 = np.abs(f1).max(), np.abs(f2).max(), max(1.0, np.abs(f3).max())
    smooth2 = np.abs(f2p - f2m) < 1e-3 * s2
    smooth3 = smooth2 & (np.abs(f3p - f3m) < 1e-3 * s3)
    assert smooth3.mean() > 0.99
    # largest over these five shapes (rounding of the differences, h = 1e-7), measured: 6.4e-9, 1.0e-9, 1.5e-9
    assert np.abs((fp - fm) / (2 * h) - f1).max() / s1 < 2e-8
    assert np.abs((f1p - f1m) / (2 * h) - f2)[smooth2].max() / s2 < 3e-9
    assert np.abs((f2p - f2m) / (2 * h) - f3)[smooth3].max() / s3 < 5e-9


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
    # q̇, q̈ and the jerk q⃛ of every law against central differences (the trapezoid's q̈ away from its corners, its
    # jerk zero between the impulses; the S-curves' jerk away from its steps); h = 1e-6 s, rounding-limited
    tr = joint_move(ROBOT, Q_A, Q_B, law=law)
    ev, ea, ej, kept = _fd_errors(tr)
    assert kept > 0.95  # the skipped times are a few around the corners at most (none on this grid)
    # largest over the four laws (relative to each signal's peak), measured: q̇ 2.9e-10, q̈ 8.1e-11, q⃛ 9.0e-11
    assert ev < 1e-9
    assert ea < 3e-10
    assert ej < 3e-10
    if law is TimeLaw.TRAPEZOID:
        assert not np.any(tr.sample(np.linspace(0.0, tr.duration, 50)).qddd)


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


def test_double_s_without_cruise_keeps_its_jerk_at_the_midpoint():
    # ta = ½ leaves no cruise: the jerk is −J on both sides of τ = ½, and so at ½ itself (it read the cruise's 0)
    from scaralab.trajectory.laws import DoubleSShape

    shape = DoubleSShape(tj=0.125, ta=0.5)
    jerk = shape.evaluate(np.array([0.5 - 1e-9, 0.5, 0.5 + 1e-9]))[3]
    assert jerk[1] == pytest.approx(jerk[0]) and jerk[1] == pytest.approx(jerk[2]) and jerk[1] < 0


def test_a_move_of_zero_length_holds_still_with_every_derivative_zero():
    # the zero-duration profile (T = 0) must report rest: s = 1, and ṡ = s̈ = s⃛ = 0
    from scaralab.trajectory.laws import Profile, shape_for

    f, f1, f2, f3 = Profile(shape_for(TimeLaw.QUINTIC), 0.0).evaluate(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_array_equal(f, 1.0)
    for derivative in (f1, f2, f3):
        np.testing.assert_array_equal(derivative, 0.0)
