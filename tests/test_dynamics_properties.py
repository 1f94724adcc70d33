"""Structural properties of the closed-form dynamics: symmetry, definiteness, passivity, energy, shapes, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robots import random_robots, random_states, robots
from scipy.integrate import solve_ivp

from scaralab.model import (
    bias_forces,
    coriolis_matrix,
    forward_dynamics,
    gravity,
    inverse_dynamics,
    kinetic_energy,
    mass_matrix,
    potential_energy,
    total_energy,
)

SEEDED_ROBOTS = random_robots(seed=77, n=8)


@settings(max_examples=60)
@given(rob=robots(), seed=st.integers(0, 2**32 - 1))
def test_mass_matrix_symmetric_positive_definite(rob, seed):
    q, _, _ = random_states(np.random.default_rng(seed), 32)
    m = mass_matrix(rob, q)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    eig = np.linalg.eigvalsh(m)
    assert np.all(eig > 0), eig.min()
    np.linalg.cholesky(m)  # raises if not positive definite


def _mdot_fd(rob, q, qd, h=1e-6):
    return (mass_matrix(rob, q + h * qd) - mass_matrix(rob, q - h * qd)) / (2 * h)


@pytest.mark.parametrize("rob", SEEDED_ROBOTS, ids=lambda r: f"m3={r.links.wrist.mass:.3g}")
def test_mdot_equals_c_plus_c_transpose(rob):
    q, qd, _ = random_states(np.random.default_rng(11), 50)
    c = coriolis_matrix(rob, q, qd)
    mdot = _mdot_fd(rob, q, qd)
    scale = np.max(np.abs(mass_matrix(rob, q))) * np.max(np.abs(qd))
    # central differences: truncation O(h²)·|q̇|³ and rounding ~eps·|M|/h, both well under 1e-7·scale
    np.testing.assert_allclose(c + np.swapaxes(c, -1, -2), mdot, rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("rob", SEEDED_ROBOTS[:4], ids=lambda r: f"m3={r.links.wrist.mass:.3g}")
def test_mdot_minus_2c_is_skew(rob):
    q, qd, _ = random_states(np.random.default_rng(12), 50)
    n = _mdot_fd(rob, q, qd) - 2 * coriolis_matrix(rob, q, qd)
    scale = np.max(np.abs(mass_matrix(rob, q))) * np.max(np.abs(qd))
    np.testing.assert_allclose(n, -np.swapaxes(n, -1, -2), rtol=0, atol=1e-7 * scale)
    # the passivity identity q̇ᵀ(Ṁ − 2C)q̇ = 0
    np.testing.assert_allclose(np.einsum("...i,...ij,...j->...", qd, n, qd), 0.0, atol=1e-6 * scale)


def test_coriolis_times_qd_is_bias_without_gravity(robot):
    q, qd, _ = random_states(np.random.default_rng(13), 40)
    cq = np.einsum("...ij,...j->...i", coriolis_matrix(robot, q, qd), qd)
    np.testing.assert_allclose(cq + gravity(robot, q), bias_forces(robot, q, qd), rtol=1e-13, atol=1e-13)


def test_gravity_zero_in_plane_and_mz_g_on_z(robot):
    q, _, _ = random_states(np.random.default_rng(14), 10)
    g = gravity(robot, q)
    np.testing.assert_array_equal(g[:, :3], 0.0)
    np.testing.assert_allclose(g[:, 3], 25.0 * 9.80665, rtol=1e-15)  # Z moving mass of the paper robot (assumed)
    np.testing.assert_array_equal(gravity(robot, q[:, :3]), 0.0)
    # at rest the inverse dynamics holds exactly the weight, nothing else
    rest = inverse_dynamics(robot, q, np.zeros(4), np.zeros(4))
    np.testing.assert_allclose(rest, g, rtol=1e-15, atol=0)
    # payload adds to the lifted mass
    from scaralab.model import Payload

    loaded = robot.with_payload(Payload.wafer(0.300, offset=0.2))
    np.testing.assert_allclose(gravity(loaded, q)[:, 3], (25.0 + 0.128) * 9.80665, rtol=1e-15)


@pytest.mark.parametrize("rob", SEEDED_ROBOTS[:4], ids=lambda r: f"m3={r.links.wrist.mass:.3g}")
def test_kinetic_energy_is_half_qd_m_qd(rob):
    q, qd, _ = random_states(np.random.default_rng(15), 40)
    expected = 0.5 * np.einsum("...i,...ij,...j->...", qd, mass_matrix(rob, q), qd)
    np.testing.assert_allclose(kinetic_energy(rob, q, qd), expected, rtol=1e-13)
    np.testing.assert_allclose(
        total_energy(rob, q, qd), expected + rob.total_moving_mass * rob.gravity * q[:, 3], rtol=1e-13
    )
    np.testing.assert_array_equal(potential_energy(rob, q[:, :3]), 0.0)


@pytest.mark.parametrize("rob_index", [0, 1])
def test_energy_conserved_in_free_planar_motion(robot, rob_index):
    rob = robot if rob_index == 0 else SEEDED_ROBOTS[1]
    q0 = np.array([0.3, 1.1, -0.6])
    qd0 = np.array([2.0, -3.0, 4.0])
    zero = np.zeros(3)

    def rhs(_t, x):
        return np.concatenate([x[3:], forward_dynamics(rob, x[:3], x[3:], zero)])

    sol = solve_ivp(
        rhs,
        (0.0, 1.0),
        np.concatenate([q0, qd0]),
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0.0, 1.0, 21),
    )
    assert sol.success
    e = kinetic_energy(rob, sol.y[:3].T, sol.y[3:].T)
    drift = np.max(np.abs(e - e[0])) / e[0]
    assert drift < 1e-8, drift
    # the motion is not trivial: the joints exchange energy, the elbow angle moves
    assert np.ptp(sol.y[1]) > 0.5


def test_energy_changes_when_torque_does_work(robot):
    # the conservation test can fail: a constant shoulder torque adds energy τ·Δθ
    tau = np.array([1.0, 0.0, 0.0])
    q0, qd0 = np.array([0.0, 1.0, 0.0]), np.zeros(3)
    sol = solve_ivp(
        lambda t, x: np.concatenate([x[3:], forward_dynamics(robot, x[:3], x[3:], tau)]),
        (0.0, 0.5),
        np.concatenate([q0, qd0]),
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
    )
    e = kinetic_energy(robot, sol.y[:3, -1], sol.y[3:, -1])
    assert e == pytest.approx(1.0 * (sol.y[0, -1] - q0[0]), rel=1e-8)


@pytest.mark.parametrize("batch", [(), (5,), (2, 3), (4, 2, 3)])
@pytest.mark.parametrize("n", [3, 4])
def test_batch_shapes(robot, batch, n):
    rng = np.random.default_rng(16)
    q, qd, qdd = (rng.normal(size=batch + (n,)) for _ in range(3))
    assert mass_matrix(robot, q).shape == batch + (n, n)
    assert coriolis_matrix(robot, q, qd).shape == batch + (n, n)
    assert gravity(robot, q).shape == batch + (n,)
    assert bias_forces(robot, q, qd).shape == batch + (n,)
    tau = inverse_dynamics(robot, q, qd, qdd)
    assert tau.shape == batch + (n,)
    assert forward_dynamics(robot, q, qd, tau).shape == batch + (n,)
    assert kinetic_energy(robot, q, qd).shape == batch
    assert total_energy(robot, q, qd).shape == batch
    # each batch element equals the single-state result
    flat_q, flat_qd, flat_qdd = (a.reshape(-1, n) for a in (q, qd, qdd))
    for i in range(flat_q.shape[0]):
        np.testing.assert_array_equal(
            tau.reshape(-1, n)[i], inverse_dynamics(robot, flat_q[i], flat_qd[i], flat_qdd[i])
        )


def test_time_by_batch_broadcasting(robot):
    """A (T, N, 4) trajectory bundle against one shared velocity (4,) and per-sample accelerations (N, 4)."""
    rng = np.random.default_rng(17)
    q = rng.normal(size=(6, 5, 4))
    qd = rng.normal(size=4)
    qdd = rng.normal(size=(5, 4))
    tau = inverse_dynamics(robot, q, qd, qdd)
    assert tau.shape == (6, 5, 4)
    np.testing.assert_array_equal(tau[2, 3], inverse_dynamics(robot, q[2, 3], qd, qdd[3]))
    assert coriolis_matrix(robot, q, qd).shape == (6, 5, 4, 4)


@pytest.mark.parametrize("name, position", [("q", 0), ("qd", 1), ("qdd", 2)])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_raises_naming_the_quantity(robot, name, position, bad):
    args = [np.zeros((3, 4)) for _ in range(3)]
    args[position][1, 2] = bad
    with pytest.raises(ValueError) as info:
        inverse_dynamics(robot, *args)
    msg = str(info.value)
    assert msg.startswith(f"{name}[1, 2] = "), msg
    assert "finite" in msg


def test_non_finite_tau_and_bad_shapes(robot):
    with pytest.raises(ValueError, match=r"^tau\[2\] = nan"):
        forward_dynamics(robot, np.zeros(3), np.zeros(3), [0.0, 0.0, np.nan])
    with pytest.raises(ValueError, match=r"q has shape \(5,\): its last axis must hold 3 or 4"):
        mass_matrix(robot, np.zeros(5))
    with pytest.raises(ValueError, match=r"q has shape \(\)"):
        mass_matrix(robot, 1.0)
    with pytest.raises(ValueError, match="qd has 3 components but q has 4"):
        coriolis_matrix(robot, np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="batch shapes do not broadcast"):
        inverse_dynamics(robot, np.zeros((2, 4)), np.zeros((3, 4)), np.zeros(4))


def test_paper_robot_shoulder_inertia_folded_vs_extended(robot):
    """Reference values, computed by hand from the paper's Table 3 (R = 0.25 m; L = 0.073, 0.090, 0.110 m;
    I = 0.065, 0.056, 0.011 kg·m²; m = 6.32, 5.51, 1.37 kg) with the closed form of kernels.py:

        A1 = I1 + m1 L1² + (m2 + m3) R1² = 0.52867928     b12 = (m2 L2 + m3 R2) R1 = 0.2096
        A2 = I2 + m2 L2² + m3 R2²        = 0.186256       b23 = b13 = m3 L3 R = 0.037675
        A3 = I3 + m3 L3²                 = 0.027577
        M11 extended (q = 0)             = ΣA + 2(b12 + b23 + b13) = 1.31241228 kg·m²
        M11 folded (θE = π, θW = 0)      = ΣA − 2 b12             = 0.32331228 kg·m²

    a ratio of 4.06, the "about 4×" of GUIDE §4.
    """
    ext = mass_matrix(robot, np.zeros(3))
    fold = mass_matrix(robot, np.array([0.0, np.pi, 0.0]))
    assert ext[0, 0] == pytest.approx(1.31241228, rel=1e-12)
    assert fold[0, 0] == pytest.approx(0.32331228, rel=1e-12)
    assert ext[0, 0] / fold[0, 0] == pytest.approx(4.059, abs=1e-3)
    # the other entries at q = 0: M22 = A2 + A3 + 2 b23, M33 = A3, M44 = m_z
    assert ext[1, 1] == pytest.approx(0.186256 + 0.027577 + 2 * 0.037675, rel=1e-12)
    assert ext[2, 2] == pytest.approx(0.027577, rel=1e-12)
    assert mass_matrix(robot, np.zeros(4))[3, 3] == 25.0
    # M11 does not depend on θS
    np.testing.assert_allclose(mass_matrix(robot, np.array([2.0, 0.0, 0.0])), ext, rtol=1e-15)
