"""Drives in the robot model: validation, rotor inertias in the dynamics, and the three derivations with drives."""

import numpy as np
import pytest

import scaralab
from scaralab.model.lagrange import derive
from scaralab.model.selfcheck import dynamics_self_check


def test_rotor_inertias_add_to_their_links():
    with_drives = scaralab.paper_robot()
    bare = scaralab.paper_robot(drives=False)
    j1, j2, j3, jz = with_drives.rotor_inertias()
    assert (j1, j2, j3, jz) == (0.004, 0.002, 0.0004, 0.0)
    q = np.array([0.3, 1.2, -0.7, 0.1])
    d = scaralab.mass_matrix(with_drives, q) - scaralab.mass_matrix(bare, q)
    # a rotor turning with link i adds J_i to every entry M_kl with k, l ≤ i (absolute rate of link i)
    expected = np.array([[j1 + j2 + j3, j2 + j3, j3, 0], [j2 + j3, j2 + j3, j3, 0], [j3, j3, j3, 0], [0, 0, 0, jz]])
    np.testing.assert_allclose(d, expected, atol=1e-15)


def test_three_derivations_agree_with_drives():
    res = dynamics_self_check(scaralab.paper_robot(), n_states=50, seed=3, model=derive())
    assert res.passed, res


def _motor(**kw):
    base = dict(
        torque_constant=1.0,
        back_emf=1.0,
        resistance=1.0,
        inductance=1e-3,
        peak_current=10.0,
        continuous_current=5.0,
        bus_voltage=300.0,
    )
    base.update(kw)
    return scaralab.Motor(**base)


def test_motor_validation_messages():
    with pytest.raises(scaralab.ParameterError, match=r"continuous_current = 12.0 A exceeds peak_current = 10.0 A"):
        _motor(continuous_current=12.0)
    with pytest.raises(scaralab.ParameterError, match=r"inductance = 0.0 H: must be > 0"):
        _motor(inductance=0.0)
    with pytest.raises(scaralab.ParameterError, match=r"counts = -5.0: must be > 0"):
        scaralab.Encoder(counts=-5.0)


def test_effort_limit_beyond_motor_peak_torque_is_refused():
    data = scaralab.paper_robot().model_dump()
    data["drives"]["elbow"]["motor"].update(peak_current=20.0, continuous_current=8.0)
    with pytest.raises(
        scaralab.ParameterError, match=r"limits.elbow.effort = 24.0 N·m exceeds what drives.elbow.motor can give"
    ):
        scaralab.Robot(**data)


def test_encoder_quantum():
    assert scaralab.Encoder(counts=4e6).quantum(rotary=True) == pytest.approx(2 * np.pi / 4e6)  # 1.571 µrad
    assert scaralab.Encoder(counts=1e7).quantum(rotary=False) == pytest.approx(1e-7)


def test_link_without_inertia_about_its_joint_is_refused():
    data = scaralab.paper_robot(drives=False).model_dump()
    data["links"]["wrist"].update(com=0.0, inertia=0.0)
    with pytest.raises(
        scaralab.ParameterError, match=r"links.wrist.inertia = 0.0 kg·m² with com = 0.0 m .* mass matrix is singular"
    ):
        scaralab.Robot(**data)
