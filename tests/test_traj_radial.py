"""Radial extend/retract: straight to 1 µm, heading held, exact derivatives, singular paths refused."""

import math

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from scaralab import forward_kinematics, paper_robot
from scaralab.trajectory import (
    PlanningError,
    TimeLaw,
    concatenate,
    extended_pose,
    folded_pose,
    folded_radius,
    radial_move,
)

ROBOT = paper_robot()
R_FOLD = folded_radius(ROBOT)


@pytest.mark.parametrize("law", [TimeLaw.SCURVE, TimeLaw.RUCKIG, TimeLaw.QUINTIC])
@pytest.mark.parametrize("angle_deg", [0.0, 90.0, -135.0])
def test_radial_path_straight_to_a_micrometre_and_heading_held(law, angle_deg):
    a = math.radians(angle_deg)
    m = radial_move(ROBOT, a, R_FOLD, 0.68, z=0.1, law=law)
    s = m.sample_grid(250e-6)
    x = forward_kinematics(ROBOT, s.q)
    normal = -x[:, 0] * math.sin(a) + x[:, 1] * math.cos(a)  # distance from the line
    along = x[:, 0] * math.cos(a) + x[:, 1] * math.sin(a)
    assert np.abs(normal).max() < 1e-6
    assert np.abs(np.remainder(x[:, 2] - a + math.pi, 2 * math.pi) - math.pi).max() < 1e-9
    assert np.all(x[:, 3] == 0.1)
    assert along[0] == pytest.approx(R_FOLD, abs=1e-12) and along[-1] == pytest.approx(0.68, abs=1e-12)
    assert np.all(np.diff(along) >= -1e-12)  # monotone: no back-and-forth


def test_radial_derivatives_are_exact_against_finite_differences():
    m = radial_move(ROBOT, 0.3, 0.70, R_FOLD, z=0.05)
    t = np.linspace(0, m.duration, 301)[1:-1]
    h = 1e-6
    a, b, c = m.sample(t), m.sample(t + h), m.sample(t - h)
    assert np.abs((b.q - c.q) / (2 * h) - a.qd).max() < 1e-6
    assert np.abs((b.qd - c.qd) / (2 * h) - a.qdd).max() < 1e-4
    # and the tool's Cartesian velocity is the path speed along the line
    r, rd, rdd, _ = m.path(t)
    from scaralab import jacobian

    xd = np.einsum("tij,tj->ti", jacobian(ROBOT, a.q[:, :3]), a.qd[:, :3])
    assert np.allclose(xd[:, 0], rd * math.cos(0.3), atol=1e-9)
    assert np.allclose(xd[:, 2], 0.0, atol=1e-9)


def test_radial_end_points_exact_and_at_rest():
    m = radial_move(ROBOT, 1.0, R_FOLD, 0.6, z=0.2)
    assert np.array_equal(m.sample(0.0).q, m.start)
    assert np.allclose(forward_kinematics(ROBOT, m.end)[:2], [0.6 * math.cos(1.0), 0.6 * math.sin(1.0)], atol=1e-15)
    for t in (0.0, m.duration):
        s = m.sample(t)
        assert np.allclose(s.qd, 0, atol=1e-12) and np.allclose(s.qdd, 0, atol=1e-9)


def test_path_through_folded_singularity_is_refused():
    with pytest.raises(PlanningError, match="folded singularity"):
        radial_move(ROBOT, 0.0, 0.1, 0.6, z=0.1)


def test_path_to_full_stretch_is_refused():
    with pytest.raises(PlanningError, match="stretched singularity"):
        radial_move(ROBOT, 0.0, 0.4, ROBOT.reach, z=0.1)


def test_path_beyond_reach_is_refused():
    with pytest.raises(PlanningError, match="unreachable"):
        radial_move(ROBOT, 0.0, 0.4, 0.8, z=0.1)


def test_named_poses():
    f = folded_pose(ROBOT, 0.5, 0.1)
    lim = ROBOT.limits.elbow.position[1]
    assert f[1] == pytest.approx(lim - 0.05)
    x = forward_kinematics(ROBOT, f)
    assert x[2] == pytest.approx(0.5)  # blade points along the line
    assert math.hypot(x[0], x[1]) == pytest.approx(R_FOLD)
    assert np.array_equal(extended_pose(ROBOT, 0.5, 0.1), [0.5, 0.0, 0.0, 0.1])


def test_extend_then_retract_concatenates_continuously():
    out = radial_move(ROBOT, 0.2, R_FOLD, 0.65, z=0.1, label="extend")
    back = radial_move(ROBOT, 0.2, 0.65, R_FOLD, z=0.1, near=out.end, label="retract")
    tr = concatenate(out, back)
    assert [s.label for s in tr.segments] == ["extend", "retract"]
    s = tr.sample(np.array([out.duration - 1e-9, out.duration, out.duration + 1e-9]))
    assert np.abs(np.diff(s.q, axis=0)).max() < 1e-8


R_MAX = 0.70
MIN_STROKE = 1e-4  # m: shorter radial moves are not what this property is about


@st.composite
def radial_ends(draw):
    """(r0, r1) in [R_FOLD, R_MAX], at least MIN_STROKE apart, outward or inward: every draw is a valid case."""
    stroke = draw(st.floats(MIN_STROKE, R_MAX - R_FOLD))
    low = draw(st.floats(R_FOLD, R_MAX - stroke))
    high = min(low + stroke, R_MAX)
    return (low, high) if draw(st.booleans()) else (high, low)


def test_radial_ends_strategy_draws_valid_cases_only():
    # every example of the property test below reaches its assertion (no filter, no early return)
    @seed(7)
    @settings(max_examples=200, deadline=None)
    @given(radial_ends())
    def check(ends):
        r0, r1 = ends
        assert R_FOLD <= min(r0, r1) and max(r0, r1) <= R_MAX
        assert abs(r1 - r0) >= MIN_STROKE * (1 - 1e-9)
        drawn.append(r1 > r0)

    drawn: list[bool] = []
    check()
    assert len(drawn) == 200 and 0 < sum(drawn) < 200  # both directions drawn


@seed(7)
@settings(max_examples=25, deadline=None)
@given(st.floats(-math.pi, math.pi), radial_ends())
def test_random_radial_paths_stay_on_their_line(angle, ends):
    r0, r1 = ends
    m = radial_move(ROBOT, angle, r0, r1, z=0.1)
    s = m.sample(np.linspace(0, m.duration, 400))
    x = forward_kinematics(ROBOT, s.q)
    normal = -x[:, 0] * math.sin(angle) + x[:, 1] * math.cos(angle)
    assert np.abs(normal).max() < 1e-6
