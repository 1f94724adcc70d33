"""Key claims of docs/errata.md, checked against the transcription in scaralab.model.paper_equations."""

import numpy as np
import pytest

import scaralab
from scaralab.model import paper_equations as pe

ROBOT = scaralab.paper_robot(drives=False)  # the paper's equations know no motor rotors
Q, QD, QDD = pe.TYPICAL_Q, pe.TYPICAL_QD, pe.TYPICAL_QDD


@pytest.fixture(scope="module")
def table():
    return {(r.eq, r.quantity): r for r in pe.errata_table(ROBOT)}


@pytest.fixture(scope="module")
def states():
    return pe._sample_states(200, seed=7)


def test_printed_mass_matrix_is_asymmetric_by_the_stated_amount():
    m = pe.mass_matrix_eq19_27(ROBOT, Q)
    assert m[0, 1] - m[1, 0] == pytest.approx(0.1807, abs=5e-4)
    np.testing.assert_allclose(m[0, 2], m[2, 0], rtol=1e-12)  # only the (1,2) pair is asymmetric
    np.testing.assert_allclose(m[1, 2], m[2, 1], rtol=1e-12)


def test_printed_m11_differs_from_derived():
    m_p = pe.mass_matrix_eq19_27(ROBOT, Q)
    m_d = scaralab.mass_matrix(ROBOT, Q)
    assert m_p[0, 0] == pytest.approx(0.5991, abs=1e-4)
    assert m_d[0, 0] == pytest.approx(1.0182, abs=1e-4)
    # extended arm: the printed M11 gives the folded-arm value
    assert pe.mass_matrix_eq19_27(ROBOT, np.zeros(3))[0, 0] == pytest.approx(
        scaralab.mass_matrix(ROBOT, np.array([0.0, np.pi, 0.0]))[0, 0], rel=1e-12
    )


def test_backward_link2_convention_explains_row_one_and_newton_euler(states):
    q, qd, qdd = states
    d = pe.derived_in_convention(ROBOT, q, qd, qdd, "backward link 2")
    m_p = pe.mass_matrix_eq19_27(ROBOT, q)
    np.testing.assert_allclose(m_p[:, 0, :2], d["M"][:, 0, :2], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        pe.newton_euler_eq14_16(ROBOT, q, qd, qdd, fix_typos=True), d["tau"], rtol=1e-10, atol=1e-12
    )
    # ... and the same as negating R2 and L2 at the printed angles
    # Records reject negative lengths, so flip R2 and L2 in the kernel parameter vector.
    from scaralab.model import kernels
    from scaralab.model.params import P_L2, P_R2, pack

    pv = pack(ROBOT)
    pv[P_R2] *= -1
    pv[P_L2] *= -1
    pv.flags.writeable = False  # as the library passes them (packed): the kernel's signature it compiles anyway
    out = np.empty((4, 4))
    kernels.mass_matrix_into(pv, np.append(q[0], 0.0), out)
    np.testing.assert_allclose(out[:3, :3], d["M"][0], rtol=1e-12, atol=1e-14)


def test_interior_angle_hypothesis_explains_m11_only(states):
    q, qd, qdd = states
    d = pe.derived_in_convention(ROBOT, q, qd, qdd, "interior angles π − θ")
    m_p = pe.mass_matrix_eq19_27(ROBOT, q)
    np.testing.assert_allclose(m_p[:, 0, 0], d["M"][:, 0, 0], rtol=1e-12)
    assert np.abs(m_p[:, 0, 1] - d["M"][:, 0, 1]).max() > 0.1
    assert np.abs(pe.newton_euler_eq14_16(ROBOT, q, qd, qdd)[:, 0] - d["tau"][:, 0]).max() > 0.1


def test_rest_of_printed_mass_matrix_is_in_the_standard_convention(states):
    q = states[0]
    m_p = pe.mass_matrix_eq19_27(ROBOT, q, m21_sign=+1.0)
    m_d = scaralab.mass_matrix(ROBOT, q)
    for i, k in [(0, 2), (1, 0), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2)]:
        np.testing.assert_allclose(m_p[:, i, k], m_d[:, i, k], rtol=1e-12, atol=1e-14)


def test_lagrange_wrist_torque_is_right_and_disagrees_with_newton_euler(states, table):
    q, qd, qdd = states
    tau = scaralab.inverse_dynamics(ROBOT, q, qd, qdd)
    np.testing.assert_allclose(pe.lagrange_wrist_eq43(ROBOT, q, qd, qdd), tau[:, 2], rtol=1e-10, atol=1e-12)
    assert table[("44", "n_W (16) − τ_W (43)")].printed == pytest.approx(-0.1364, abs=1e-4)
    # eq. 44 holds only after the angle map and with eq. 16's typos fixed
    ne = pe.newton_euler_eq14_16(ROBOT, q + pe.BACKWARD_LINK2_SHIFT, qd, qdd, fix_typos=True)
    np.testing.assert_allclose(ne[:, 2], pe.lagrange_wrist_eq43(ROBOT, q, qd, qdd), rtol=1e-10, atol=1e-12)


def test_v_rows_two_and_three_give_the_bias_but_row_one_has_a_sign_error(states):
    q, qd, _ = states
    vq = np.einsum("nij,nj->ni", pe.v_matrix_eq28_36(ROBOT, q, qd), qd)
    b = scaralab.bias_forces(ROBOT, q, qd)
    np.testing.assert_allclose(vq[:, 1:], b[:, 1:], rtol=1e-10, atol=1e-12)
    assert np.abs(vq[:, 0] - b[:, 0]).max() > 0.1


def test_jacobian_eq4_wrong_eq7_right_once_columns_restored(states):
    q = states[0]
    j = scaralab.jacobian(ROBOT, q)
    np.testing.assert_allclose(pe.jacobian_eq7(ROBOT, q), j[:, :2, :], atol=1e-14)
    assert np.abs(pe.jacobian_eq4_5(ROBOT, q)[:, 0, 1:] - j[:, 0, 1:]).max() > 0.1
    np.testing.assert_allclose(pe.jacobian_eq4_5(ROBOT, q)[:, 1, :], j[:, 1, :], atol=1e-14)


def test_eq47_swaps_gains_and_eq48_form_is_the_right_one():
    lam = 20.0
    np.testing.assert_allclose(pe.error_poles_eq48(lam).real, [-lam, -lam], rtol=1e-6)
    p47 = pe.error_poles_eq47(lam)
    assert p47[-1].real == pytest.approx(-0.1000, abs=1e-3)
    # Close each outer loop around an exactly decoupled axis (θ̈ = u), follow θ_d(t) = sin 3t from an initial error,
    # and compare the simulated error with the closed-form solutions of the two error equations (hand-derived):
    #   eq. 48, ë + 2λė + λ²e = 0 (double pole −λ):  e(t) = (e0 + (ė0 + λ e0) t) e^{−λt}
    #   eq. 47 as printed, ë + λ²ė + 2λe = 0 (poles p1, p2 of error_poles_eq47):
    #       e(t) = c1 e^{p1 t} + c2 e^{p2 t},  c1 = (ė0 − p2 e0)/(p1 − p2),  c2 = e0 − c1
    e0, ed0, t_end = 0.01, -0.05, 0.5

    def closed_loop_error(law):
        """Integrate θ̈ = law(θ̈_d, e, ė) by RK4 (step 1e-4 s, a tenth of eq. 47's fast time constant 2.5 ms)."""
        dt = 1e-4

        def rhs(t, x):
            e, ed = np.sin(3 * t) - x[0], 3 * np.cos(3 * t) - x[1]
            return np.array([x[1], law(-9 * np.sin(3 * t), e, ed)])

        x = np.array([-e0, 3.0 - ed0])  # θ(0) = θ_d(0) − e0, θ̇(0) = θ̇_d(0) − ė0
        for k in range(int(round(t_end / dt))):
            t = k * dt
            k1 = rhs(t, x)
            k2 = rhs(t + dt / 2, x + dt / 2 * k1)
            k3 = rhs(t + dt / 2, x + dt / 2 * k2)
            k4 = rhs(t + dt, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return np.sin(3 * t_end) - x[0]

    e48 = (e0 + (ed0 + lam * e0) * t_end) * np.exp(-lam * t_end)
    e_right = closed_loop_error(lambda qdd_d, e, ed: qdd_d + 2 * lam * ed + lam**2 * e)
    assert e_right == pytest.approx(e48, rel=1e-6)
    p1, p2 = p47.real  # both real, sorted: the slow one last
    c1 = (ed0 - p2 * e0) / (p1 - p2)
    e47 = c1 * np.exp(p1 * t_end) + (e0 - c1) * np.exp(p2 * t_end)
    e_printed = closed_loop_error(lambda qdd_d, e, ed: pe.outer_loop_eq47(qdd_d, e, ed, lam))
    assert e_printed == pytest.approx(e47, rel=1e-6)
    # the printed law leaves nearly all of the error after 0.5 s (slow pole −0.1/s); eq. 48's, under 10⁻³ of it
    assert abs(e_printed) > 0.9 * e0 and abs(e_right) < 1e-3 * e0


def test_eq46_with_v_times_theta_is_not_the_forward_dynamics():
    tau = scaralab.inverse_dynamics(ROBOT, Q, QD, QDD)
    m, c = scaralab.mass_matrix(ROBOT, Q), scaralab.coriolis_matrix(ROBOT, Q, QD)
    np.testing.assert_allclose(np.linalg.solve(m, tau - c @ QD), QDD, rtol=1e-12)
    assert np.abs(np.linalg.solve(m, tau - c @ Q) - QDD).max() > 0.5


def test_table_matches_the_numbers_quoted_in_the_doc(table):
    quoted = {
        ("19", "M11"): -0.4191,
        ("20", "M12"): -0.2672,
        ("22", "M21"): -0.4478,
        ("14", "n_S"): -1.148,
        ("15", "n_E"): -0.7278,
        ("16", "n_W"): -0.1364,
        ("4", "J[1,2] (cos for sin)"): 0.2369,
        ("28–36", "(V θ̇)₁ vs (C θ̇)₁"): -0.3415,
    }
    for key, err in quoted.items():
        assert table[key].error == pytest.approx(err, abs=6e-4), key
    assert table[("19", "M11")].explained_by == "backward link 2, interior angles π − θ"
    assert table[("20", "M12")].explained_by == "backward link 2"
    assert table[("43", "τ_W")].explained_by == "standard"


def test_v11_with_the_sign_fixed_gives_the_bias(states):
    q, qd, _ = states
    v = pe.v_matrix_eq28_36(ROBOT, q, qd)
    p = pe._P(ROBOT)
    s_e, s_ew = np.sin(q[:, 1]), np.sin(q[:, 1] + q[:, 2])
    first = (2 * p.L3 * p.R1 * p.m3 * s_ew + 2 * p.L2 * p.R1 * p.m2 * s_e + 2 * p.R1 * p.R2 * p.m3 * s_e) * qd[:, 1]
    v[:, 0, 0] -= 2 * first  # +first → −first
    vq = np.einsum("nij,nj->ni", v, qd)
    np.testing.assert_allclose(vq, scaralab.bias_forces(ROBOT, q, qd), rtol=1e-10, atol=1e-12)
