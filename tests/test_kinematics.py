"""Kinematics: reference poses, Jacobians by finite differences, inverse kinematics, workspace."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robots import make_robot, random_robots, random_states

from scaralab.errors import UnreachableError
from scaralab.model import (
    Elbow,
    WorkspaceAnnulus,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    jacobian_dot,
    joint_positions,
    singularity_measure,
    tool_reach,
    workspace_annulus,
    wrap_angle,
)

PI = np.pi
# R1 ≠ R2 ≠ R3 so that a swapped length shows up; annulus of the wrist centre [0.1, 0.5] m
UNEQUAL = make_robot([0.3, 0.2, 0.15], [0.4, 0.4, 0.4], [0.1, 0.1, 0.1], [5.0, 4.0, 1.0])
SEEDED = random_robots(seed=5, n=5)


def _fd_jacobian(rob, q, h=1e-6):
    cols = []
    for k in range(q.shape[-1]):
        dq = np.zeros(q.shape[-1])
        dq[k] = h
        cols.append((forward_kinematics(rob, q + dq) - forward_kinematics(rob, q - dq)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize(
    "q, expected",
    [
        ((0, 0, 0), (0.65, 0.0, 0.0)),  # fully extended along +x: x = R1 + R2 + R3
        ((PI / 2, 0, 0), (0.0, 0.65, PI / 2)),  # extended along +y
        ((0, PI, 0), (0.3 - 0.2 - 0.15, 0.0, PI)),  # elbow folded back: blade points at −x
        ((0, PI, PI), (0.3 - 0.2 + 0.15, 0.0, 2 * PI)),  # elbow and wrist folded
        ((0, PI / 2, 0), (0.3, 0.35, PI / 2)),  # forearm along +y (counter-clockwise positive)
        ((0, 0, -PI / 2), (0.5, -0.15, -PI / 2)),  # blade turned clockwise
    ],
)
def test_forward_kinematics_reference_poses(q, expected):
    np.testing.assert_allclose(forward_kinematics(UNEQUAL, np.array(q, float)), expected, rtol=0, atol=1e-15)


def test_forward_kinematics_with_z_and_paper_reach(robot):
    pose = forward_kinematics(robot, np.array([0.0, 0.0, 0.0, 0.12]))
    np.testing.assert_allclose(pose, [0.75, 0.0, 0.0, 0.12], atol=1e-15)
    assert robot.reach == pytest.approx(0.75)


def test_joint_positions_end_at_the_tool_point():
    q = np.array([0.0, 0.0, 0.0])
    np.testing.assert_allclose(joint_positions(UNEQUAL, q), [[0, 0], [0.3, 0], [0.5, 0], [0.65, 0]], atol=1e-15)
    qs, _, _ = random_states(np.random.default_rng(1), 20, 3)
    pts = joint_positions(UNEQUAL, qs)
    assert pts.shape == (20, 4, 2)
    np.testing.assert_allclose(pts[:, 3], forward_kinematics(UNEQUAL, qs)[:, :2], atol=1e-14)
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(pts, axis=-2), axis=-1), np.broadcast_to([0.3, 0.2, 0.15], (20, 3)), rtol=1e-14
    )


@pytest.mark.parametrize("rob", [UNEQUAL, *SEEDED], ids=lambda r: f"R1={r.links.shoulder.length:.3g}")
@pytest.mark.parametrize("n", [3, 4])
def test_jacobian_matches_finite_differences(rob, n):
    qs, _, _ = random_states(np.random.default_rng(2), 25, n)
    for q in qs:
        np.testing.assert_allclose(jacobian(rob, q), _fd_jacobian(rob, q), rtol=0, atol=1e-8)
    assert jacobian(rob, qs).shape == (25, n, n)


@pytest.mark.parametrize("rob", [UNEQUAL, *SEEDED[:2]], ids=lambda r: f"R1={r.links.shoulder.length:.3g}")
def test_jacobian_dot_matches_finite_differences_along_qd(rob):
    qs, qds, _ = random_states(np.random.default_rng(3), 30, 4)
    h = 1e-6
    fd = (jacobian(rob, qs + h * qds) - jacobian(rob, qs - h * qds)) / (2 * h)
    jd = jacobian_dot(rob, qs, qds)
    assert jd.shape == (30, 4, 4)
    np.testing.assert_allclose(jd, fd, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(jd[:, 3, :], 0.0)


def test_jacobian_maps_joint_rates_to_tool_velocity(robot):
    q, qd, _ = random_states(np.random.default_rng(4), 10, 3)
    h = 1e-6
    v_fd = (forward_kinematics(robot, q + h * qd) - forward_kinematics(robot, q - h * qd)) / (2 * h)
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", jacobian(robot, q), qd), v_fd, atol=1e-8)


def _q_on_branch(draw, elbow):
    ts = draw(st.floats(-3.1, 3.1))
    te = draw(st.floats(0.02, PI - 0.02))
    tw = draw(st.floats(-3.1, 3.1))
    return np.array([ts, te if elbow is Elbow.POSITIVE else -te, tw])


@settings(max_examples=80)
@given(data=st.data(), elbow=st.sampled_from(list(Elbow)), index=st.integers(0, len(SEEDED)))
def test_ik_of_fk_is_identity_on_both_branches(data, elbow, index):
    rob = ([UNEQUAL] + SEEDED)[index]
    q = _q_on_branch(data.draw, elbow)
    back = inverse_kinematics(rob, forward_kinematics(rob, q), elbow=elbow)
    # |sin θE| ≥ sin 0.02 keeps the inverse well conditioned; 1e-9 rad is far below an encoder count
    np.testing.assert_allclose(back, q, rtol=0, atol=1e-9)


@settings(max_examples=80)
@given(
    r=st.floats(0.0, 1.0),
    ang=st.floats(-PI, PI),
    phi=st.floats(-PI, PI),
    z=st.floats(0.0, 0.35),
    elbow=st.sampled_from(list(Elbow)),
)
def test_fk_of_ik_is_identity_for_reachable_poses(r, ang, phi, z, elbow):
    ann = workspace_annulus(UNEQUAL)
    rho = ann.r_min + 1e-6 + r * (ann.r_max - ann.r_min - 2e-6)  # wrist centre strictly inside the annulus
    r3 = UNEQUAL.links.wrist.length
    pose = np.array([rho * np.cos(ang) + r3 * np.cos(phi), rho * np.sin(ang) + r3 * np.sin(phi), phi, z])
    q = inverse_kinematics(UNEQUAL, pose, elbow=elbow)
    assert q.shape == (4,)
    assert (q[1] >= 0) if elbow is Elbow.POSITIVE else (q[1] <= 0)
    back = forward_kinematics(UNEQUAL, q)
    np.testing.assert_allclose(back[:2], pose[:2], atol=1e-12)
    assert wrap_angle(back[2] - pose[2]) == pytest.approx(0.0, abs=1e-12)
    assert back[3] == z


def test_ik_branches_differ_and_batch_shapes():
    qs = np.array([[0.3, 1.0, -0.4], [1.0, 2.0, 0.5]])
    poses = forward_kinematics(UNEQUAL, qs)
    pos = inverse_kinematics(UNEQUAL, poses, elbow=Elbow.POSITIVE)
    neg = inverse_kinematics(UNEQUAL, poses, elbow=Elbow.NEGATIVE)
    np.testing.assert_allclose(pos, qs, atol=1e-12)
    np.testing.assert_allclose(neg[:, 1], -qs[:, 1], atol=1e-12)
    np.testing.assert_allclose(forward_kinematics(UNEQUAL, neg), poses, atol=1e-12)
    assert inverse_kinematics(UNEQUAL, np.broadcast_to(poses, (3, 2, 3))).shape == (3, 2, 3)


def test_ik_wraps_angles_without_near_and_follows_near_along_a_path():
    # shoulder swept through 3 turns: plain IK wraps into (−π, π], IK with near= stays continuous
    t = np.linspace(0.0, 6 * PI, 400)
    path = np.stack([t, np.full_like(t, 1.2), -0.5 * t], axis=-1)
    poses = forward_kinematics(UNEQUAL, path)
    wrapped = inverse_kinematics(UNEQUAL, poses)
    assert np.all(wrapped[:, 0] > -PI) and np.all(wrapped[:, 0] <= PI)
    np.testing.assert_allclose(wrap_angle(wrapped[:, 0] - path[:, 0]), 0.0, atol=1e-12)
    q = [inverse_kinematics(UNEQUAL, poses[0], near=path[0])]
    for pose in poses[1:]:
        q.append(inverse_kinematics(UNEQUAL, pose, near=q[-1]))
    q = np.array(q)
    np.testing.assert_allclose(q, path, atol=1e-10)
    assert np.max(np.abs(np.diff(q, axis=0))) < 0.1  # no 2π jumps
    # near= shifts by whole turns only
    far = np.array([7.0, 1.0, -9.0])
    np.testing.assert_allclose(inverse_kinematics(UNEQUAL, forward_kinematics(UNEQUAL, far), near=far), far, atol=1e-12)


def test_ik_rejects_a_non_enum_elbow():
    with pytest.raises(ValueError, match="elbow = 'positive': must be an Elbow member"):
        inverse_kinematics(UNEQUAL, np.array([0.4, 0.0, 0.0]), elbow="positive")


def test_unreachable_too_far(robot):
    with pytest.raises(UnreachableError) as info:
        inverse_kinematics(robot, np.array([1.0, 0.0, 0.0]))  # wrist centre 0.75 m away, reach 0.5 m
    err = info.value
    assert err.distance == pytest.approx(0.75)
    assert (err.reach_min, err.reach_max) == (0.0, 0.5)
    assert err.index == ()
    msg = str(err)
    assert "0.75 m from the shoulder axis" in msg and "beyond the outer reach" in msg and "[0, 0.5] m" in msg
    assert isinstance(err, ValueError)


def test_unreachable_too_near_reports_the_batch_index():
    # annulus [0.1, 0.5]: a wrist centre 0.05 m from the shoulder lies in the inner dead zone
    poses = np.array([[0.4, 0.0, 0.0], [0.05 + 0.15, 0.0, 0.0], [0.45, 0.1, 0.0]])
    with pytest.raises(UnreachableError) as info:
        inverse_kinematics(UNEQUAL, poses)
    err = info.value
    assert err.distance == pytest.approx(0.05)
    assert (err.reach_min, err.reach_max) == pytest.approx((0.1, 0.5))
    assert err.index == (1,)
    msg = str(err)
    assert "batch index (1,)" in msg and "0.05 m" in msg and "inside the inner dead zone" in msg
    assert "[0.1, 0.5] m" in msg


def test_annulus_boundary_is_reachable():
    # exactly on the outer and inner circles: stretched and folded arm
    q = inverse_kinematics(UNEQUAL, np.array([0.65, 0.0, 0.0]))
    np.testing.assert_allclose(q, [0.0, 0.0, 0.0], atol=1e-7)
    q = inverse_kinematics(UNEQUAL, np.array([0.1 + 0.15, 0.0, 0.0]))
    assert abs(q[1]) == pytest.approx(PI, abs=1e-7)


def test_singularity_measure():
    q = np.array([[0.3, 0.0, 1.0], [0.3, PI / 2, 1.0], [0.3, -PI / 2, 0.0], [0.0, PI, 0.0], [0.0, PI / 6, 0.0]])
    np.testing.assert_allclose(singularity_measure(UNEQUAL, q), [0.0, 1.0, 1.0, 0.0, 0.5], atol=1e-15)
    assert singularity_measure(UNEQUAL, np.zeros((2, 3, 4))).shape == (2, 3)
    # the planar position Jacobian loses rank where the measure vanishes (the wrist centre Jacobian, R1 R2 sin θE)
    j = jacobian(UNEQUAL, q)
    wrist_det = np.linalg.det(j[:, :2, :2] - j[:, :2, 2:3] * np.ones((1, 2)))
    np.testing.assert_allclose(np.abs(wrist_det), 0.3 * 0.2 * singularity_measure(UNEQUAL, q), atol=1e-15)


def test_workspace_annulus_and_tool_reach(robot):
    assert workspace_annulus(UNEQUAL) == WorkspaceAnnulus(pytest.approx(0.1), 0.5)
    assert tool_reach(UNEQUAL) == WorkspaceAnnulus(0.0, pytest.approx(0.65))
    assert workspace_annulus(robot) == WorkspaceAnnulus(0.0, 0.5)
    assert tool_reach(robot) == WorkspaceAnnulus(0.0, 0.75)
    long_blade = make_robot([0.1, 0.15, 0.5], [0.5] * 3, [0.1] * 3, [1.0] * 3)
    ann = tool_reach(long_blade)  # blade longer than the arm: the tool cannot reach the shoulder axis
    assert (ann.r_min, ann.r_max) == pytest.approx((0.25, 0.75))
    np.testing.assert_array_equal(ann.contains([0.2, 0.25, 0.5, 0.75, 0.8]), [False, True, True, True, False])
    # every sampled tool point lies in tool_reach; the extremes are attained
    qs, _, _ = random_states(np.random.default_rng(6), 2000, 3)
    r = np.linalg.norm(forward_kinematics(long_blade, qs)[:, :2], axis=-1)
    assert np.all(ann.contains(r))
    far = np.linalg.norm(forward_kinematics(long_blade, np.zeros(3))[:2])
    near = np.linalg.norm(forward_kinematics(long_blade, np.array([0.0, 0.0, PI]))[:2])
    assert (near, far) == pytest.approx((0.25, 0.75))


def test_wrap_angle():
    np.testing.assert_allclose(
        wrap_angle([0.0, PI, -PI, 3 * PI, 2 * PI + 0.1, -0.1]), [0.0, PI, PI, PI, 0.1, -0.1], atol=1e-15
    )
