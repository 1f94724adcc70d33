"""Cross-algorithm checks: closed form (compiled kernels) = recursive Newton–Euler = symbolic Lagrange.

Three independent derivations of the same equations of motion must agree to rounding (1e-12 relative) on random
states, for the paper's robot and for random physical parameter sets, payload and drives (random rotor inertias and
Z forcer masses, which each derivation adds on its own) included.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import max_rel_error
from hypothesis import given, settings
from hypothesis import strategies as st
from robots import random_robots, random_states, robots

from scaralab.model import (
    Link,
    Links,
    Payload,
    bias_forces,
    coriolis_matrix,
    forward_dynamics,
    gravity,
    inverse_dynamics,
    lagrange,
    mass_matrix,
    paper_robot,
    params,
    replace,
    rnea,
)
from scaralab.model.selfcheck import dynamics_self_check

RTOL = 1e-12
SEEDED_ROBOTS = random_robots(seed=20240611, n=12, with_drives=True)


def _check_all_three(model, robot, rng, n=60):
    q, qd, qdd = random_states(rng, n)
    tau = inverse_dynamics(robot, q, qd, qdd)
    m_l, c_l, g_l, tau_l = lagrange.evaluate(model, robot, q, qd, qdd)
    assert max_rel_error(tau, rnea(robot, q, qd, qdd)) < RTOL
    assert max_rel_error(tau, tau_l) < RTOL
    assert max_rel_error(mass_matrix(robot, q), m_l) < RTOL
    assert max_rel_error(coriolis_matrix(robot, q, qd), c_l) < RTOL
    np.testing.assert_allclose(gravity(robot, q), g_l, rtol=RTOL, atol=0)
    # Lagrange's equation formed directly equals its own M q̈ + C q̇ + G
    own = np.einsum("...ij,...j->...i", m_l, qdd) + np.einsum("...ij,...j->...i", c_l, qd) + g_l
    assert max_rel_error(tau_l, own) < RTOL


def test_paper_robot_three_derivations_agree(lagrange_model, robot):
    _check_all_three(lagrange_model, robot, np.random.default_rng(1), n=200)


def test_paper_robot_with_wafer_three_derivations_agree(lagrange_model, robot):
    loaded = robot.with_payload(Payload.wafer(0.300, offset=0.2))
    _check_all_three(lagrange_model, loaded, np.random.default_rng(2), n=200)


def test_paper_robot_with_drives_three_derivations_agree(lagrange_model):
    _check_all_three(lagrange_model, paper_robot(), np.random.default_rng(3), n=200)


def test_seeded_random_robots_carry_rotor_inertias():
    # the cross-derivation checks below only see the rotor inertias if the robots have them
    for rob in SEEDED_ROBOTS:
        assert rob.drives is not None and min(rob.rotor_inertias()) > 0.0


@pytest.mark.parametrize("index", range(4))
def test_rotor_inertias_turn_with_their_links(index):
    # rotor k, centred on its joint axis, turns at θ̇S + … + θ̇k (relative angles): it adds j_k·1_k·1_kᵀ to M (1_k:
    # ones on joints 1..k) and nothing to C; the Z forcer mass m_f moves with Z, adding to M_zz and m_f·g to G_z
    rob = SEEDED_ROBOTS[index]
    bare = replace(rob, drives=None)
    q, qd, qdd = random_states(np.random.default_rng(40 + index), 30)
    j = rob.rotor_inertias()
    added = np.zeros((4, 4))
    for k in range(3):
        added[: k + 1, : k + 1] += j[k]
    added[3, 3] = j[3]
    np.testing.assert_allclose(
        mass_matrix(rob, q) - mass_matrix(bare, q),
        np.broadcast_to(added, (30, 4, 4)),
        rtol=0,
        atol=1e-12 * np.abs(mass_matrix(rob, q)).max(),
    )
    weight = np.array([0.0, 0.0, 0.0, j[3] * rob.gravity])
    assert max_rel_error(bias_forces(rob, q, qd), bias_forces(bare, q, qd) + weight) < RTOL
    for tau in (inverse_dynamics(rob, q, qd, qdd), rnea(rob, q, qd, qdd)):
        expected = inverse_dynamics(bare, q, qd, qdd) + qdd @ added.T + weight
        assert max_rel_error(tau, expected) < RTOL


@pytest.mark.parametrize("index", range(len(SEEDED_ROBOTS)))
def test_seeded_random_robots_three_derivations_agree(lagrange_model, index):
    _check_all_three(lagrange_model, SEEDED_ROBOTS[index], np.random.default_rng(100 + index))


@settings(max_examples=12)
@given(rob=robots(with_drives=None), seed=st.integers(0, 2**32 - 1))
def test_hypothesis_robots_closed_form_equals_lagrange(lagrange_model, rob, seed):
    _check_all_three(lagrange_model, rob, np.random.default_rng(seed), n=20)


@settings(max_examples=60)
@given(rob=robots(with_drives=None), seed=st.integers(0, 2**32 - 1))
def test_hypothesis_robots_closed_form_equals_newton_euler(rob, seed):
    rng = np.random.default_rng(seed)
    for size in (3, 4):
        q, qd, qdd = random_states(rng, 16, size)
        assert max_rel_error(inverse_dynamics(rob, q, qd, qdd), rnea(rob, q, qd, qdd)) < RTOL


def test_self_check_passes_and_is_deterministic(lagrange_model, robot):
    a = dynamics_self_check(robot, n_states=50, seed=3, model=lagrange_model)
    b = dynamics_self_check(robot, n_states=50, seed=3, model=lagrange_model)
    assert a.passed and a == b
    assert (
        max(a.tau_closed_vs_rnea, a.tau_closed_vs_lagrange, a.mass_closed_vs_lagrange, a.coriolis_closed_vs_lagrange)
        <= 1e-12
    )


def test_self_check_fails_on_a_wrong_model(lagrange_model, robot):
    # The check must be able to fail: a Lagrange model with the wrist inertia doubled disagrees.
    i3 = lagrange.symbols_for()[8]
    wrong = lagrange.LagrangeModel(
        lagrange_model.q,
        lagrange_model.qd,
        lagrange_model.qdd,
        lagrange_model.params,
        lagrange_model.kinetic,
        lagrange_model.potential,
        lagrange_model.M.subs(i3, 2 * i3),
        lagrange_model.C,
        lagrange_model.G,
        lagrange_model.tau.subs(i3, 2 * i3),
    )
    assert not dynamics_self_check(robot, n_states=20, model=wrong).passed


@pytest.mark.parametrize("index", range(6))
@pytest.mark.parametrize("size", [3, 4])
def test_forward_dynamics_inverts_inverse_dynamics(index, size):
    rob = SEEDED_ROBOTS[index]
    rng = np.random.default_rng(7 + index)
    q, qd, qdd = random_states(rng, 200, size)
    tau = inverse_dynamics(rob, q, qd, qdd)
    back = forward_dynamics(rob, q, qd, tau)
    np.testing.assert_allclose(back, qdd, rtol=0, atol=1e-9 * np.max(np.abs(qdd)))
    # and against a dense solve of M q̈ = τ − C q̇ − G
    dense = np.linalg.solve(mass_matrix(rob, q), (tau - bias_forces(rob, q, qd))[..., None])[..., 0]
    np.testing.assert_allclose(back, dense, rtol=0, atol=1e-9 * np.max(np.abs(qdd)))


def test_planar_block_equals_first_three_components(robot):
    q, qd, qdd = random_states(np.random.default_rng(4), 50)
    full = inverse_dynamics(robot, q, qd, qdd)
    planar = inverse_dynamics(robot, q[:, :3], qd[:, :3], qdd[:, :3])
    np.testing.assert_allclose(planar, full[:, :3], rtol=1e-14, atol=0)
    np.testing.assert_allclose(mass_matrix(robot, q[:, :3]), mass_matrix(robot, q)[:, :3, :3], rtol=0, atol=0)


def test_payload_is_folded_into_link_three(robot):
    """A payload on the blade is dynamically the same as a heavier wrist link (parallel-axis theorem)."""
    loaded = robot.with_payload(Payload(mass=0.5, offset=0.22, inertia=0.003))
    m3, l3, i3 = params.effective_wrist(loaded)
    assert m3 == pytest.approx(1.37 + 0.5, rel=1e-15)
    assert l3 == pytest.approx((1.37 * 0.11 + 0.5 * 0.22) / 1.87, rel=1e-15)
    assert i3 == pytest.approx(0.011 + 1.37 * (0.11 - l3) ** 2 + 0.003 + 0.5 * (0.22 - l3) ** 2, rel=1e-14)
    w = loaded.links.wrist
    equivalent = replace(
        robot,
        links=Links(
            shoulder=robot.links.shoulder,
            elbow=robot.links.elbow,
            wrist=Link(length=w.length, com=l3, inertia=i3, mass=m3),
        ).model_dump(),
        z_axis={"moving_mass": robot.z_axis.moving_mass + 0.5, "stroke": robot.z_axis.stroke},
    )
    np.testing.assert_allclose(params.pack(equivalent), params.pack(loaded), rtol=1e-15)
    q, qd, qdd = random_states(np.random.default_rng(5), 30)
    assert max_rel_error(inverse_dynamics(equivalent, q, qd, qdd), rnea(loaded, q, qd, qdd)) < RTOL
    # and the payload matters: the loaded robot needs different torques than the empty one
    assert max_rel_error(inverse_dynamics(robot, q, qd, qdd), inverse_dynamics(loaded, q, qd, qdd)) > 1e-3


def test_pack_layout(robot):
    p = params.pack(robot)
    assert p.shape == (params.N_PARAMS,)
    expected = {
        params.P_R1: 0.25,
        params.P_R2: 0.25,
        params.P_R3: 0.25,
        params.P_L1: 0.073,
        params.P_L2: 0.090,
        params.P_L3: 0.110,
        params.P_I1: 0.065,
        params.P_I2: 0.056,
        params.P_I3: 0.011,
        params.P_M1: 6.32,
        params.P_M2: 5.51,
        params.P_M3: 1.37,
        params.P_MZ: 25.0,
        params.P_G: 9.80665,
    }
    assert sorted(expected) == list(range(params.N_PARAMS))
    for i, v in expected.items():
        # L3 passes through the (empty) payload folding (m3·L3 + 0)/m3: equal to rounding
        assert p[i] == pytest.approx(v, rel=2e-16, abs=0)
    assert paper_robot(drives=False) == robot
