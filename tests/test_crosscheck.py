"""The URDF and MJCF exports, loaded in Pinocchio and MuJoCo: their mass matrix, inverse and forward dynamics and
forward kinematics equal scaralab's to 1e-12, over random robots (payloads, rotor inertias, gravity) and states.

Two independent rigid-body engines reading the exported files is the check that the files say what scaralab's
model says: a wrong origin, a misplaced centroid, a rotor inertia left out or put in the wrong place, a lost
payload, a carriage mass off by the forcer or a joint order mixed up each shows as an error far above 1e-12.
Without the optional extra (``pip install -e ".[crosscheck]"``) these tests skip, saying so.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from robots import random_robot
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.io.robot_export import EXPORT_JOINTS, rigid_bodies, save_mjcf, save_urdf, to_mjcf, to_urdf
from scaralab.model import Payload, replace
from scaralab.model.params import P_MZ, pack

TOL = 1e-12
#: scaralab's q = (θS, θE, θW, z); the exported tree orders z, shoulder, elbow, wrist: tree index of scaralab axis j
PERM = [1, 2, 3, 0]
N_ROBOTS = 12
N_STATES = 20


def _to_tree(v: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    out[PERM] = v
    return out


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1.0))


def _robots() -> list[scaralab.Robot]:
    """Random robots with drives (random rotor inertias and Z forcer mass), with and without payloads."""
    rng = np.random.default_rng(20261217)
    paper = scaralab.paper_robot()
    out = [paper, paper.with_payload(Payload.wafer(offset=0.15))]
    for _ in range(N_ROBOTS - 2):
        r = random_robot(rng)
        drives = paper.drives.to_dict()
        for name, rotor in zip(EXPORT_JOINTS[1:] + ("z",), [*rng.uniform(0.0, 0.01, 3), rng.uniform(0.0, 5.0)]):
            drives[name]["motor"]["rotor_inertia"] = float(rotor)
        out.append(replace(r, limits=paper.limits.to_dict(), drives=drives))
    return out


def _states(robot: scaralab.Robot, rng: np.random.Generator, n: int):
    """Random states inside the joint limits (so MuJoCo's limit constraints stay inactive)."""
    lo = np.array([lim.position[0] for lim in robot.limits.as_tuple()])
    hi = np.array([lim.position[1] for lim in robot.limits.as_tuple()])
    q = rng.uniform(lo, hi, (n, 4))
    qd = rng.uniform(-5.0, 5.0, (n, 4)) * [1, 1, 1, 0.1]
    qdd = rng.uniform(-40.0, 40.0, (n, 4)) * [1, 1, 1, 0.1]
    return q, qd, qdd


ROBOTS = _robots()


# ---- the files themselves (no extra needed) -------------------------------------------------------------------
def test_the_tree_carries_every_mass_scaralab_moves_on_the_z_axis():
    for robot in ROBOTS:
        bodies = rigid_bodies(robot)
        assert sum(b.mass for b in bodies) == pytest.approx(pack(robot)[P_MZ], rel=1e-14)
        assert [b.joint_name for b in bodies if b.joint != "fixed"] == list(EXPORT_JOINTS)
        assert ("payload" in [b.name for b in bodies]) == (not robot.payload.is_empty)


def test_urdf_is_well_formed_with_named_joints_limits_and_exact_numbers():
    robot = ROBOTS[2]
    root = ET.fromstring(to_urdf(robot))
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert [n for n in joints if joints[n].get("type") != "fixed"] == list(EXPORT_JOINTS)
    assert joints["z"].get("type") == "prismatic"
    for name in EXPORT_JOINTS:
        lim = joints[name].find("limit")
        spec = getattr(robot.limits, name)
        assert float(lim.get("lower")) == spec.position[0] and float(lim.get("upper")) == spec.position[1]
        assert float(lim.get("effort")) == spec.effort and float(lim.get("velocity")) == spec.velocity
    # the numbers read back to the same doubles: the rotor inertia is in the link's izz, bit for bit
    links = {link.get("name"): link for link in root.iter("link")}
    izz = float(links["forearm"].find("inertial/inertia").get("izz"))
    assert izz == robot.links.elbow.inertia + robot.drives.elbow.motor.rotor_inertia


def test_mjcf_is_well_formed_with_motors_gravity_and_a_tool_site():
    robot = ROBOTS[3]
    root = ET.fromstring(to_mjcf(robot, timestep=1e-4))
    assert root.find("option").get("timestep") == "0.0001"
    assert float(root.find("option").get("gravity").split()[2]) == -robot.gravity
    assert [m.get("joint") for m in root.iter("motor")] == list(EXPORT_JOINTS)
    assert [s.get("name") for s in root.iter("site")] == ["tool"]


@pytest.mark.parametrize(
    ("change", "path"),
    [
        ({"z_axis": {"moving_mass": 6.32 + 5.51 + 1.37, "stroke": 0.35}}, "z_axis.moving_mass"),
        ({"links": {"elbow": {"length": 0.25, "com": 0.09, "inertia": 0.0, "mass": 5.51}}}, "links.elbow.inertia"),
    ],
)
def test_mjcf_refuses_a_moving_body_mujoco_cannot_hold_naming_the_value(change, path):
    paper = scaralab.paper_robot(drives=False)
    data = paper.to_dict()
    for key, value in change.items():
        data[key] = {**data[key], **value}
    robot = scaralab.Robot.from_dict(data)
    to_urdf(robot)  # URDF and Pinocchio take it
    with pytest.raises(ParameterError, match=path.replace(".", r"\.")):
        to_mjcf(robot)


def test_save_refuses_an_unknown_suffix_and_writes_atomically(tmp_path):
    robot = ROBOTS[0]
    with pytest.raises(ConfigFileError, match="must end in .urdf or .xml"):
        save_urdf(robot, tmp_path / "robot.txt")
    assert save_urdf(robot, tmp_path / "r.urdf").read_text() == to_urdf(robot)
    assert save_mjcf(robot, tmp_path / "r.xml").read_text() == to_mjcf(robot)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.urdf", "r.xml"]


def test_export_commands_write_the_files(tmp_path):
    runner = CliRunner()
    robot_file = tmp_path / "robot.toml"
    scaralab.save_robot(ROBOTS[4], robot_file)
    res = runner.invoke(app, ["export", "urdf", str(robot_file), "--out", str(tmp_path / "out" / "r.urdf")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / "r.urdf").read_text() == to_urdf(ROBOTS[4])
    res = runner.invoke(app, ["export", "mjcf", "paper", "--out", str(tmp_path / "p.xml"), "--timestep", "2.5e-4"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "p.xml").read_text() == to_mjcf(scaralab.paper_robot(), timestep=2.5e-4)
    res = runner.invoke(app, ["export", "mjcf", "paper", "--out", str(tmp_path / "p.txt")])
    assert res.exit_code == 2 and "must name a .xml or .mjcf file" in res.output
    res = runner.invoke(app, ["export", "urdf", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "m.urdf")])
    assert res.exit_code == 2 and "missing.toml" in res.output and not (tmp_path / "m.urdf").exists()


# ---- Pinocchio --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pin():
    return pytest.importorskip(
        "pinocchio", reason='the crosscheck extra is not installed (pip install ".[crosscheck]")'
    )


@pytest.fixture(scope="module")
def mujoco():
    return pytest.importorskip("mujoco", reason='the crosscheck extra is not installed (pip install ".[crosscheck]")')


def _pin_model(pin, robot):
    model = pin.buildModelFromXML(to_urdf(robot))
    model.gravity.linear = np.array([0.0, 0.0, -robot.gravity])
    return model, model.createData()


@pytest.mark.parametrize("k", range(N_ROBOTS))
def test_pinocchio_agrees_on_mass_matrix_dynamics_and_kinematics(pin, k):
    robot = ROBOTS[k]
    model, data = _pin_model(pin, robot)
    assert [model.names[i] for i in range(1, model.njoints)] == list(EXPORT_JOINTS)
    tool = model.getFrameId("tool")
    rng = np.random.default_rng(k)
    q, qd, qdd = _states(robot, rng, N_STATES)
    tau = scaralab.inverse_dynamics(robot, q, qd, qdd)
    M = scaralab.mass_matrix(robot, q)
    fk = scaralab.forward_kinematics(robot, q)
    for i in range(N_STATES):
        qp, vp, ap = _to_tree(q[i]), _to_tree(qd[i]), _to_tree(qdd[i])
        Mp = pin.crba(model, data, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T  # crba fills the upper triangle
        assert _rel(Mp[np.ix_(PERM, PERM)], M[i]) < TOL
        assert _rel(pin.rnea(model, data, qp, vp, ap)[PERM], tau[i]) < TOL
        acc = pin.aba(model, data, qp, vp, _to_tree(tau[i]))[PERM]
        assert _rel(acc, qdd[i]) < TOL
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pose = data.oMf[tool]
        x, y, phi, z = fk[i]
        assert np.abs(pose.translation - [x, y, z]).max() < TOL
        rot = pose.rotation
        assert abs(np.angle(np.exp(1j * (np.arctan2(rot[1, 0], rot[0, 0]) - phi)))) < TOL


# ---- MuJoCo -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("k", range(N_ROBOTS))
def test_mujoco_agrees_on_mass_matrix_dynamics_and_kinematics(mujoco, k):
    robot = ROBOTS[k]
    model = mujoco.MjModel.from_xml_string(to_mjcf(robot))
    data = mujoco.MjData(model)
    assert [model.joint(i).name for i in range(model.njnt)] == list(EXPORT_JOINTS)
    rng = np.random.default_rng(100 + k)
    q, qd, qdd = _states(robot, rng, N_STATES)
    tau = scaralab.inverse_dynamics(robot, q, qd, qdd)
    M = scaralab.mass_matrix(robot, q)
    fk = scaralab.forward_kinematics(robot, q)
    Mm = np.zeros((4, 4))
    for i in range(N_STATES):
        data.qpos[:], data.qvel[:], data.qacc[:] = _to_tree(q[i]), _to_tree(qd[i]), _to_tree(qdd[i])
        mujoco.mj_inverse(model, data)
        assert data.nefc == 0  # inside the joint limits: no constraint force
        mujoco.mj_fullM(model, data, Mm)
        assert _rel(Mm[np.ix_(PERM, PERM)], M[i]) < TOL
        assert _rel(data.qfrc_inverse[PERM], tau[i]) < TOL
        data.qfrc_applied[:] = _to_tree(tau[i])
        mujoco.mj_forward(model, data)
        assert _rel(data.qacc[PERM], qdd[i]) < TOL
        x, y, phi, z = fk[i]
        assert np.abs(data.site_xpos[0] - [x, y, z]).max() < TOL
        rot = data.site_xmat[0].reshape(3, 3)
        assert abs(np.angle(np.exp(1j * (np.arctan2(rot[1, 0], rot[0, 0]) - phi)))) < TOL


# ---- the base-parameter regressor against Pinocchio's joint-torque regressor ------------------------------------
@pytest.mark.parametrize("k", range(4))
def test_pinocchio_torque_regressor_maps_onto_the_base_regressor(pin, k):
    # Pinocchio's regressor is linear in each body's standard parameters π (m, m·c, I about the body frame); the
    # base parameters are linear in them, β = K·π: A1 = Izz₁ + (m₂ + m₃)R1², A2 = Izz₂ + m₃R2², A3 = Izz₃,
    # h2 = m₂c₂ₓ + m₃R2, h3 = m₃c₃ₓ, m_z = Σm, F_z = g·Σm. τ = Y_pin·π = Y·β for every π, so Y_pin = Y·K column
    # for column — for m, m·cₓ and Izz; the out-of-plane moments and m·c_z leave no trace in either (vertical axes),
    # and m·c_y (a centroid off the link line) is outside scaralab's model
    from scaralab.model.regressor import N_BASE, base_regressor

    robot = ROBOTS[k]
    model, data = _pin_model(pin, robot)
    r1, r2 = robot.links.shoulder.length, robot.links.elbow.length
    g = robot.gravity
    # standard parameters per joint's body (pin order z, shoulder, elbow, wrist): [m, mcx, mcy, mcz, Ixx, Ixy,
    # Iyy, Ixz, Iyz, Izz]; K (40, 15) maps them to β
    kmat = np.zeros((40, N_BASE))
    for body in range(4):
        kmat[10 * body + 0, 5] = 1.0  # every mass rides the Z axis
        kmat[10 * body + 0, 6] = g
    kmat[10 * 2 + 0, 0] = r1**2  # forearm mass at R1 from the shoulder
    kmat[10 * 3 + 0, 0] = r1**2  # blade (and payload) mass too
    kmat[10 * 3 + 0, 1] = r2**2  # and at R2 from the elbow
    kmat[10 * 3 + 0, 3] = r2
    kmat[10 * 1 + 9, 0] = 1.0  # Izz of each rotary body about its joint
    kmat[10 * 2 + 9, 1] = 1.0
    kmat[10 * 3 + 9, 2] = 1.0
    kmat[10 * 2 + 1, 3] = 1.0  # first moments along the links
    kmat[10 * 3 + 1, 4] = 1.0
    rng = np.random.default_rng(k)
    q, qd, qdd = _states(robot, rng, 10)
    y = base_regressor(robot, q, qd, qdd)[..., :7]  # the rigid-body columns (friction is not Pinocchio's)
    used = [10 * b + c for b in range(4) for c in (0, 1, 9)]
    silent = [10 * b + c for b in range(4) for c in (3, 4, 5, 6, 7, 8)]
    for i in range(10):
        yp = pin.computeJointTorqueRegressor(model, data, _to_tree(q[i]), _to_tree(qd[i]), _to_tree(qdd[i]))[PERM]
        expected = y[i] @ kmat[:, :7].T  # (4, 40)
        scale = max(np.abs(yp).max(), 1.0)
        assert np.abs(yp[:, used] - expected[:, used]).max() <= TOL * scale
        assert np.abs(yp[:, silent]).max() <= TOL * scale
