"""Identification from drive logs: the regressor, base parameters recovered, consistency, logs, CLI, the loop closed.

Reference values are the true robots' own base parameters (``base_parameters``), computed from their records; the
regressor is checked against the compiled inverse dynamics, which the cross-derivation tests check against
Newton–Euler and Lagrange.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from robots import random_robot, robots
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.control import ServoConfig
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.experiments.identification import close_the_loop, wrong_model
from scaralab.identification import DriveLog, identified_robot, identify, log_from_result, validate
from scaralab.io.drive_log import load_drive_log
from scaralab.model.regressor import BASE_PARAMETERS, N_BASE, base_parameters, base_regressor
from scaralab.sim import Conditions, Scenario

PAPER = scaralab.paper_robot()


def _no_stribeck(robot):
    """``robot`` with its Stribeck terms off: the friction the linear model holds (viscous + smoothed Coulomb)."""
    drives = robot.drives.to_dict()
    for d in drives.values():
        d["friction"]["stribeck"] = 0.0
    return scaralab.replace(robot, drives=drives)


TRUE = _no_stribeck(PAPER)


def _friction(robot, qd):
    out = np.zeros(qd.shape)
    for j, d in enumerate(robot.drives.as_tuple()):
        f = d.friction
        out[..., j] = f.viscous * qd[..., j] + f.coulomb * np.tanh(qd[..., j] / f.smoothing_velocity)
    return out


class Fourier:
    """A periodic excitation: five harmonics per axis, seeded amplitudes and phases, around a mid pose."""

    def __init__(self, period=5.0, periods=3, seed=0, amplitude=(1.0, 1.0, 1.0, 0.05)):
        rng = np.random.default_rng(seed)
        self.period, self.duration = period, period * periods
        self.terms = [
            (j, k, amplitude[j] * rng.uniform(0.1, 0.3) / k, rng.uniform(0, 2 * np.pi))
            for j in range(4)
            for k in range(1, 6)
        ]

    def sample(self, t):
        t = np.asarray(t, float)
        w = 2 * np.pi / self.period
        q = np.zeros(t.shape + (4,))
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
        for j, k, a, ph in self.terms:
            s, c = np.sin(k * w * t + ph), np.cos(k * w * t + ph)
            q[..., j] += a * s
            qd[..., j] += a * k * w * c
            qdd[..., j] -= a * (k * w) ** 2 * s
        q[..., 3] += 0.17
        return SimpleNamespace(q=q, qd=qd, qdd=qdd)


def _synthetic_log(robot, traj, rate=4000.0):
    t = np.arange(int(round(traj.duration * rate))) / rate
    s = traj.sample(t)
    tau = scaralab.inverse_dynamics(robot, s.q, s.qd, s.qdd) + _friction(robot, s.qd)
    return DriveLog(t, s.q, tau, name="synthetic")


# ---- the regressor ----------------------------------------------------------------------------------------------
def test_regressor_times_base_parameters_is_the_inverse_dynamics_plus_friction():
    rng = np.random.default_rng(7)
    for k in range(8):
        robot = random_robot(rng)
        drives = scaralab.paper_robot(friction="smoothed").drives.to_dict()  # the regressor's friction model
        for d in drives.values():
            d["motor"]["rotor_inertia"] = float(rng.uniform(0.0, 0.01))
            d["friction"].update(viscous=float(rng.uniform(0, 1)), coulomb=float(rng.uniform(0, 2)), stribeck=0.0)
        robot = scaralab.replace(robot, limits=PAPER.limits.to_dict(), drives=drives)
        q = rng.uniform(-2 * np.pi, 2 * np.pi, (50, 4))
        qd, qdd = rng.uniform(-5, 5, (50, 4)), rng.uniform(-40, 40, (50, 4))
        expected = scaralab.inverse_dynamics(robot, q, qd, qdd) + _friction(robot, qd)
        got = base_regressor(robot, q, qd, qdd) @ base_parameters(robot)
        assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max(), k


@settings(max_examples=60, deadline=None, derandomize=True)
@given(robot=robots(), data=st.data())
def test_regressor_property_over_random_robots_and_states(robot, data):
    vec = st.lists(st.floats(-20.0, 20.0, allow_nan=False), min_size=4, max_size=4)
    q, qd, qdd = (np.array(data.draw(vec)) for _ in range(3))
    expected = scaralab.inverse_dynamics(robot, q, qd, qdd)  # no drives: no friction, no rotor inertia
    got = base_regressor(robot, q, qd, qdd) @ base_parameters(robot)
    assert np.abs(got - expected).max() <= 1e-12 * max(np.abs(expected).max(), 1.0)


def test_the_base_parameters_are_identifiable_from_a_rich_motion():
    s = Fourier().sample(np.linspace(0, 5, 400, endpoint=False))
    y = base_regressor(PAPER, s.q, s.qd, s.qdd).reshape(-1, N_BASE)
    assert np.linalg.matrix_rank(y) == N_BASE == len(BASE_PARAMETERS) == 15


def test_the_regressor_checks_its_inputs():
    with pytest.raises(ValueError, match="all four axes"):
        base_regressor(PAPER, np.zeros(3), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="smoothing"):
        base_regressor(PAPER, np.zeros(4), np.zeros(4), np.zeros(4), smoothing=[1e-3, 0, 1e-3, 1e-3])


# ---- recovery ---------------------------------------------------------------------------------------------------
def test_noise_free_log_recovers_the_base_parameters_to_1e_6():
    traj = Fourier(periods=2)
    wrong = wrong_model(TRUE, 0.2)
    ident = identify(_synthetic_log(TRUE, traj), wrong, period=traj.period)
    truth = base_parameters(TRUE)
    assert np.max(np.abs(ident.beta - truth) / np.abs(truth)) < 1e-6  # measured: 3e-12
    # the identified robot's own dynamics are the identified model, whatever the unseparable values it keeps
    s = traj.sample(np.linspace(0, 5, 50))
    tau = scaralab.inverse_dynamics(ident.robot, s.q, s.qd, s.qdd) + _friction(ident.robot, s.qd)
    np.testing.assert_allclose(tau, base_regressor(TRUE, s.q, s.qd, s.qdd) @ ident.beta, rtol=0, atol=1e-9)
    assert ident.robot.name.endswith("-identified") and ident.active_constraints == ()


@pytest.fixture(scope="module")
def excitation_run():
    """The excitation on the true robot (no Stribeck: the model's friction class), realistic sensors, a 20 %
    wrong model in the decoupled controller."""
    traj = Fourier(periods=3)
    wrong = wrong_model(TRUE, 0.2)
    sc = Scenario(
        robot=TRUE,
        trajectory=traj,
        servo=ServoConfig(law="decoupled_feedforward"),
        conditions=Conditions(delay_samples=1),
        nominal=wrong,
        duration=traj.duration,
    )
    return traj, wrong, scaralab.simulate(sc)


def test_with_quantised_encoders_and_current_noise_the_estimate_lies_within_its_standard_deviations(excitation_run):
    traj, wrong, res = excitation_run
    truth = base_parameters(TRUE)
    z = []
    for seed in range(4):
        log = log_from_result(res, wrong, current_noise=0.05, rng=np.random.default_rng(seed))
        ident = identify(log, wrong, period=traj.period, skip=traj.period)
        z.append((ident.beta - truth) / ident.std)
        assert np.all(ident.std > 0)
    z = np.array(z)
    assert np.max(np.abs(z)) < 4.0, np.round(z, 2)  # measured: |z| ≤ 2.6 over these seeds
    # measured 1.19: the standard deviations are honest, neither inflated (≪ 1) nor too small (≫ 1)
    assert np.sqrt(np.mean(z**2)) < 1.6


def test_an_infeasible_nominal_keeps_a_physical_robot_by_moving_the_masses_least(excitation_run):
    traj, wrong, res = excitation_run
    log = log_from_result(res, wrong, current_noise=0.05, rng=np.random.default_rng(1))
    ident = identify(log, wrong, period=traj.period, skip=traj.period)
    # the wrong masses (20 % high) with the true A1 leave no room for the shoulder's inertia: they move, least
    robot = ident.robot
    assert all(link.inertia >= 0 and 0 <= link.com <= link.length for link in robot.links.as_tuple())
    ratio = [r.mass / w.mass for r, w in zip(robot.links.as_tuple(), wrong.links.as_tuple())]
    assert all(0.7 < r < 1.05 for r in ratio) and min(ratio) < 0.999, ratio
    with pytest.raises(ParameterError, match="identified"):
        identified_robot(wrong, ident.beta)  # with the wrong masses kept, no physical robot


def test_negative_friction_is_refused_by_the_constrained_estimate():
    traj = Fourier(periods=1)
    log = _synthetic_log(TRUE, traj)
    tau = log.tau.copy()
    zd = traj.sample(log.t).qd[:, 3]
    tau[:, 3] -= 15.0 * np.tanh(zd / 1e-3) + 8.0 * zd  # more than the true z friction (10 N, 5 N·s/m)
    ident = identify(DriveLog(log.t, log.q, tau, name="bad"), TRUE, period=traj.period)
    assert ident.least_squares[14] < 0 and ident.least_squares[10] < 0  # fc_z, fv_z
    assert ident.beta[14] >= 0 and ident.beta[10] >= 0
    assert any("fc_z" in c or "fv_z" in c for c in ident.active_constraints)


def test_a_log_that_does_not_move_an_axis_is_refused_naming_the_parameters():
    traj = Fourier(periods=1, amplitude=(1.0, 1.0, 1.0, 0.0))
    with pytest.raises(ParameterError, match="does not excite .*m_z"):
        identify(_synthetic_log(TRUE, traj), TRUE, period=traj.period)


def test_validation_on_a_second_trajectory():
    traj, other = Fourier(periods=1), Fourier(periods=1, seed=5)
    ident = identify(_synthetic_log(TRUE, traj), TRUE, period=traj.period)
    v = validate(ident, _synthetic_log(TRUE, other), period=other.period)
    assert np.all(v.percent < 1e-6) and np.all(v.rms_torque > 0)
    v_bad = validate(identify(_synthetic_log(PAPER, traj), TRUE, period=traj.period), _synthetic_log(TRUE, other))
    assert np.all(np.isfinite(v_bad.percent))


# ---- logs and the command ---------------------------------------------------------------------------------------
def _write_csv(path, log, *, current_kt=None):
    names = ["t", *(f"q_{a}" for a in scaralab.JOINT_NAMES)]
    cols = [log.t, *log.q.T]
    if current_kt is None:
        names += [f"tau_{a}" for a in scaralab.JOINT_NAMES]
        cols += list(log.tau.T)
    else:
        names += [f"current_{a}" for a in scaralab.JOINT_NAMES]
        cols += list((log.tau / current_kt).T)
    data = np.column_stack(cols)
    lines = [",".join(names)] + [",".join(f"{v:.17g}" for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")


def test_logs_read_from_csv_parquet_and_results(tmp_path, excitation_run):
    log = _synthetic_log(TRUE, Fourier(periods=1))
    kt = np.array([d.motor.torque_constant for d in TRUE.drives.as_tuple()])
    _write_csv(tmp_path / "tau.csv", log)
    _write_csv(tmp_path / "cur.csv", log, current_kt=kt)
    for name, source in (("tau.csv", "tau"), ("cur.csv", "current")):
        got = load_drive_log(tmp_path / name, TRUE)
        np.testing.assert_allclose(got.tau, log.tau, rtol=1e-14, atol=1e-12)
        assert got.source == (source,) * 4
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {"t": log.t, **{f"q_{a}": log.q[:, j] for j, a in enumerate(scaralab.JOINT_NAMES)}}
    cols.update({f"tau_{a}": log.tau[:, j] for j, a in enumerate(scaralab.JOINT_NAMES)})
    pq.write_table(pa.table(cols), tmp_path / "log.parquet")
    np.testing.assert_array_equal(load_drive_log(tmp_path / "log.parquet", TRUE).tau, log.tau)
    _, wrong, res = excitation_run
    res.save(tmp_path / "run.npz")
    got = load_drive_log(tmp_path / "run.npz", wrong)
    np.testing.assert_array_equal(got.q, res.q_meas)
    np.testing.assert_allclose(got.tau, res.current * kt)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("t,q_shoulder,q_elbow,q_wrist\n0,0,0,0\n", "missing column(s) q_z"),
        ("t,q_shoulder,q_elbow,q_wrist,q_z\n" + "0,0,0,0,0\n" * 20, "needs a column tau_shoulder"),
    ],
)
def test_bad_logs_are_refused_naming_the_file_and_the_column(tmp_path, content, words):
    (tmp_path / "bad.csv").write_text(content)
    with pytest.raises(ConfigFileError, match="bad.csv") as info:
        load_drive_log(tmp_path / "bad.csv", TRUE)
    assert words in str(info.value)


def test_a_non_uniform_or_non_finite_log_is_refused():
    t = np.arange(40) * 1e-3
    q = np.zeros((40, 4))
    with pytest.raises(ParameterError, match="uniformly"):
        DriveLog(np.r_[t[:20], t[20:] + 1e-4], q, q)
    q2 = q.copy()
    q2[5, 1] = np.nan
    with pytest.raises(ParameterError, match="q_elbow"):
        DriveLog(t, q2, q)


def test_identify_command_writes_the_robot_and_the_report(tmp_path):
    traj = Fourier(periods=1)
    _write_csv(tmp_path / "log.csv", _synthetic_log(TRUE, traj))
    _write_csv(tmp_path / "other.csv", _synthetic_log(TRUE, Fourier(periods=1, seed=3)))
    scaralab.save_robot(wrong_model(TRUE, 0.1), tmp_path / "nominal.toml")
    out = tmp_path / "identified.toml"
    args = ["identify", str(tmp_path / "log.csv"), "--robot", str(tmp_path / "nominal.toml"), "--out", str(out)]
    args += ["--period", "5", "--report", str(tmp_path / "rep"), "--validate", str(tmp_path / "other.csv")]
    runner = CliRunner()
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    robot = scaralab.load_robot(out)
    np.testing.assert_allclose(base_parameters(robot), base_parameters(TRUE), rtol=1e-6)
    for name in ("report.html", "report.md", "parameters.json", "parameters.csv", "figures/torque_fit.png"):
        assert (tmp_path / "rep" / name).is_file(), name
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Validation on a second trajectory" in md
    # the excitation's measures beside their limits, in the page and in parameters.json
    doc = json.loads((tmp_path / "rep" / "parameters.json").read_text())
    assert 1.0 <= doc["condition"] < doc["condition_limit"] == 15.0
    assert f"condition number (each column scaled to unit norm) is {doc['condition']:.3g}" in md
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "exists (--force overwrites it)" in res.output


# ---- the loop closed --------------------------------------------------------------------------------------------
def test_identification_brings_decoupling_back_to_the_exact_model_figure():
    # shortened: the shoulder move only, 0.3 s of settling; the true robot is the paper's (Stribeck included)
    moves = scaralab.experiments.paper_moves(PAPER, settle_time=0.3)[1:]
    lc = close_the_loop(PAPER, Fourier(periods=3), period=5.0, periods=3, moves=moves)
    wrong, ident, exact = (lc.peak_error["shoulder_0_180"][m][:3] for m in ("wrong", "identified", "exact"))
    # measured: wrong 23.4/10.5/8.4 µrad, identified 17.5/6.7/6.6, exact 17.5/6.5/6.1
    assert np.all(ident < wrong)
    assert np.all(ident < 1.2 * exact)
    assert np.all(lc.ratio["shoulder_0_180"]["identified"][:3] > 0.8 * lc.ratio["shoulder_0_180"]["exact"][:3])
