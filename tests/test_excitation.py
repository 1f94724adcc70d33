"""Excitation trajectories for identification: the Fourier series, the optimal design, scenario files, the CLI."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from scaralab.cli.app import app
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.io import load_scenario, scenario_from_dict
from scaralab.io.excitation_file import fourier_of, save_excitation
from scaralab.model import inverse_dynamics, paper_robot
from scaralab.model.regressor import N_BASE, base_parameters, base_regressor
from scaralab.trajectory import FourierTrajectory
from scaralab.trajectory.excitation import (
    ConditionScaling,
    design_excitation,
    excitation_utilisation,
    regressor_condition,
)
from scaralab.trajectory.fourier import rest_basis

ROBOT = paper_robot()
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "robots" / "paper.toml"
runner = CliRunner()


def _random_series(seed=1, n=5, base_hz=0.5, periods=2):
    rng = np.random.default_rng(seed)
    ba, bb = rest_basis(n)
    a = rng.normal(size=(4, n - 1)) @ ba.T
    b = rng.normal(size=(4, n - 1)) @ bb.T
    return FourierTrajectory([0.1, -0.2, 0.3, 0.15], a, b, base_hz=base_hz, periods=periods)


@pytest.fixture(scope="module")
def small():
    """A quick design: 2 s period, 3 harmonics."""
    return design_excitation(ROBOT, duration=2.0, harmonics=3, seed=0)


@pytest.fixture(scope="module")
def default():
    """The default design of the paper robot (10 s, 5 harmonics, margin 0.9)."""
    return design_excitation(ROBOT)


# ---- the trajectory ------------------------------------------------------------------------------------------
def test_analytic_derivatives_match_finite_differences():
    traj = _random_series()
    t = np.linspace(0.0, traj.duration, 401)[1:-1]
    h = 1e-6
    s, p, m = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    for lo, hi, d in (("q", "qd", 1), ("qd", "qdd", 2), ("qdd", "qddd", 3)):
        fd = (getattr(p, lo) - getattr(m, lo)) / (2 * h)
        exact = getattr(s, hi)
        assert np.abs(fd - exact).max() <= 1e-6 * max(1.0, np.abs(exact).max()), (lo, hi)


def test_rest_at_start_end_and_every_period_boundary_and_periodic():
    traj = _random_series(periods=3)
    assert traj.duration == pytest.approx(6.0) and traj.period == pytest.approx(2.0)
    bounds = traj.sample(np.array([0.0, 2.0, 4.0, 6.0]))
    assert np.abs(bounds.qd).max() < 1e-12 and np.abs(bounds.qdd).max() < 1e-12
    np.testing.assert_allclose(bounds.q, np.broadcast_to(traj.start, (4, 4)), atol=1e-12)
    np.testing.assert_array_equal(traj.end, traj.start)
    t = np.linspace(0.0, 2.0, 101)
    a, b = traj.sample(t), traj.sample(t + 2.0)
    for name in ("q", "qd", "qdd", "qddd"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-11)
    # the mean position over a period is q0; the start is q0 − Σ b_k/(kω)
    dense = traj.sample(np.arange(4000) / 4000 * 2.0)
    np.testing.assert_allclose(dense.q.mean(0), traj.q0, atol=1e-12)
    k = np.arange(1, traj.harmonics + 1)
    np.testing.assert_allclose(traj.start, traj.q0 - (traj.b / (k * 2 * np.pi * traj.base_hz)).sum(1), atol=1e-15)
    # outside [0, T] the end state is held at rest; one segment per period
    out = traj.sample(np.array([-1.0, 7.0]))
    assert not out.qd.any() and not out.qdd.any() and not out.qddd.any()
    assert [s.label for s in traj.segments] == [f"excitation period {i}" for i in (1, 2, 3)]
    assert traj.sample(1.0).q.shape == (4,) and traj.sample(t).q.shape == (101, 4)


def test_trajectory_is_immutable():
    traj = _random_series()
    with pytest.raises(AttributeError):
        traj._base_hz = 2.0
    with pytest.raises(ValueError):
        traj.a[0, 0] = 1.0


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"base_hz": 0.0}, ["base_hz", "0.0", "> 0"]),
        ({"base_hz": float("nan")}, ["base_hz", "nan"]),
        ({"base_hz": "fast"}, ["base_hz", "'fast'"]),
        ({"periods": 0}, ["periods", "0", ">= 1"]),
        ({"periods": 1.5}, ["periods", "1.5", "integer"]),
        ({"periods": True}, ["periods", "True"]),
        ({"q0": [0.0, 0.0, 0.0]}, ["q0", "4 numbers"]),
        ({"a": [[1.0, -1.0]] * 3}, ["a", "shape (3, 2)"]),
        ({"b": [[0.5, -0.25, 0.0]] * 4}, ["b", "3 harmonics", "a has 2"]),
        ({"a": [[1.0, -0.5]] * 4}, ["a.0", "Σ a_k = 0.5", "rest"]),
        ({"b": [[1.0, 0.0]] * 4}, ["b.0", "Σ k·b_k = 1", "rest"]),
        ({"a": [[float("inf"), 0.0]] * 4}, ["a.0.0", "inf", "finite"]),
    ],
)
def test_bad_trajectory_inputs_name_quantity_value_and_rule(kwargs, words):
    args = {"q0": [0.0, 0.0, 0.0, 0.1], "a": [[1.0, -1.0]] * 4, "b": [[0.5, -0.25]] * 4, "base_hz": 1.0}
    args.update(kwargs)
    q0, a, b = args.pop("q0"), args.pop("a"), args.pop("b")
    with pytest.raises(ParameterError) as exc:
        FourierTrajectory(q0, a, b, **args)
    for w in words:
        assert w in str(exc.value)


# ---- the design ----------------------------------------------------------------------------------------------
def _stacked(robot, traj, n=4000):
    t = np.arange(n) / n * traj.period
    s = traj.sample(t)
    return base_regressor(robot, s.q, s.qd, s.qdd), s


@pytest.mark.parametrize("which", ["small", "default"])
def test_design_lowers_the_condition_number_and_has_full_rank(which, request):
    d = request.getfixturevalue(which)
    assert np.isfinite(d.condition) and np.isfinite(d.condition_raw)
    assert d.condition < 0.5 * d.initial_condition
    assert d.success, d.status
    y, _ = _stacked(ROBOT, d.trajectory)
    assert y.shape == (4000, 4, N_BASE)
    assert np.linalg.matrix_rank(y.reshape(-1, N_BASE)) == N_BASE
    # the optimiser's coarse grid and a dense one agree on the condition number
    dense = regressor_condition(y, d.row_scales, d.column_scales)
    assert dense == pytest.approx(d.condition, rel=0.05)


@pytest.mark.parametrize("which", ["small", "default"])
def test_design_stays_within_every_limit_on_a_dense_grid(which, request):
    d = request.getfixturevalue(which)
    assert d.within_margin and d.within_limits
    traj = d.trajectory
    t = np.linspace(0.0, traj.duration, 20001)
    s = traj.sample(t)
    # torque = rigid body (inverse_dynamics) + viscous + Coulomb friction, computed independently of the regressor
    fr = [dr.friction for dr in ROBOT.drives.as_tuple()]
    fv = np.array([f.viscous for f in fr])
    fc = np.array([f.coulomb for f in fr])
    vs = np.array([f.smoothing_velocity for f in fr])
    tau = inverse_dynamics(ROBOT, s.q, s.qd, s.qdd) + fv * s.qd + fc * np.tanh(s.qd / vs)
    np.testing.assert_allclose(base_regressor(ROBOT, s.q, s.qd, s.qdd) @ base_parameters(ROBOT), tau, atol=1e-9)
    tol = 1 + 1e-6
    for j, lim in enumerate(ROBOT.limits.as_tuple()):
        lo, hi = lim.position
        mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        assert np.abs(s.q[:, j] - mid).max() <= d.margin * half * tol
        assert np.abs(s.qd[:, j]).max() <= d.margin * lim.velocity * tol
        assert np.abs(s.qdd[:, j]).max() <= d.margin * lim.acceleration * tol
        assert np.abs(tau[:, j]).max() <= d.margin * lim.effort * tol
    util = excitation_utilisation(ROBOT, traj)
    assert util == d.utilisation
    assert set(util) == {"position", "velocity", "acceleration", "torque"}


def test_design_is_deterministic_per_seed(small):
    again = design_excitation(ROBOT, duration=2.0, harmonics=3, seed=0)
    np.testing.assert_array_equal(again.trajectory.a, small.trajectory.a)
    np.testing.assert_array_equal(again.trajectory.b, small.trajectory.b)
    assert again.condition == small.condition
    other = design_excitation(ROBOT, duration=2.0, harmonics=3, seed=1)
    assert not np.array_equal(other.trajectory.a, small.trajectory.a)


def test_design_options_centre_periods_base_hz_and_raw_objective(small):
    d = design_excitation(ROBOT, base_hz=0.5, harmonics=3, periods=2, center=[0.5, 1.0, -0.5, 0.1], seed=0, starts=1)
    traj = d.trajectory
    assert traj.base_hz == 0.5 and traj.periods == 2 and traj.duration == pytest.approx(4.0)
    np.testing.assert_array_equal(traj.q0, [0.5, 1.0, -0.5, 0.1])
    assert d.within_margin
    raw = design_excitation(ROBOT, duration=2.0, harmonics=3, seed=0, scaling=ConditionScaling.RAW, starts=1)
    assert raw.scaling is ConditionScaling.RAW and raw.objective == raw.condition_raw
    assert raw.condition_raw < raw.initial_condition_raw


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"harmonics": 1}, ["harmonics", "1", ">= 2"]),
        ({"harmonics": 2.5}, ["harmonics", "2.5"]),
        ({"periods": 0}, ["periods", "0"]),
        ({"margin": 0.0}, ["margin", "0.0", "> 0"]),
        ({"margin": 1.5}, ["margin", "1.5", "<= 1"]),
        ({"duration": -1.0}, ["duration", "-1.0", "s"]),
        ({"base_hz": float("inf")}, ["base_hz", "inf", "Hz"]),
        ({"samples": 3}, ["samples", "3", ">="]),
        ({"seed": -1}, ["seed", "-1"]),
        ({"center": [0.0, 0.0, 0.0]}, ["center", "4 finite numbers"]),
        ({"center": [0.0, 0.0, 0.0, 0.34]}, ["center.3", "z", "0.34", "(0.0175, 0.3325) m"]),
        ({"scaling": "raw"}, ["scaling", "ConditionScaling"]),
    ],
)
def test_bad_design_inputs_name_quantity_value_and_limit(kwargs, words):
    with pytest.raises(ParameterError) as exc:
        design_excitation(ROBOT, **kwargs)
    for w in words:
        assert w in str(exc.value), str(exc.value)


# ---- scenario files ------------------------------------------------------------------------------------------
def test_scenario_round_trip_with_the_preset(small, tmp_path):
    path = save_excitation(small, tmp_path / "ex.toml")
    sc = load_scenario(path)
    assert isinstance(sc.trajectory, FourierTrajectory)
    assert sc.duration == pytest.approx(small.trajectory.duration)
    assert sc.servo.law == "decoupled_feedforward"
    t = np.linspace(-0.1, small.trajectory.duration + 0.1, 777)
    a, b = small.trajectory.sample(t), sc.trajectory.sample(t)
    for name in ("q", "qd", "qdd", "qddd"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=0, atol=1e-12)
    assert path.read_text().startswith("# Excitation trajectory")


def test_scenario_round_trip_with_a_robot_file(small, tmp_path):
    robots = tmp_path / "robots"
    robots.mkdir()
    shutil.copy(EXAMPLE, robots / "paper.toml")
    path = save_excitation(small, tmp_path / "runs" / "ex.toml", robot_file=robots / "paper.toml")
    assert 'file = "../robots/paper.toml"' in path.read_text()
    sc = load_scenario(path)
    np.testing.assert_array_equal(sc.trajectory.a, small.trajectory.a)
    np.testing.assert_array_equal(sc.trajectory.b, small.trajectory.b)


def test_save_refuses_what_it_cannot_write_faithfully(small, tmp_path):
    with pytest.raises(ValueError, match="is .toml"):
        save_excitation(small, tmp_path / "ex.yaml")
    with pytest.raises(ValueError, match="controller = 'pid'"):
        save_excitation(small, tmp_path / "ex.toml", controller="pid")
    other = ROBOT.with_payload(None).model_copy(update={"name": "other"})
    d = type(small)(**{**small.__dict__, "robot": other})
    with pytest.raises(ValueError, match="built-in paper robot"):
        save_excitation(d, tmp_path / "ex.toml")


#: within the paper robot's limits (the loader refuses a series beyond them: Z at most 0.5 m/s)
_SPEC = {
    "kind": "fourier",
    "base_hz": 2.0,
    "q0": [0.0, 0.0, 0.0, 0.1],
    "a": [[0.5, -0.5]] * 3 + [[0.05, -0.05]],
    "b": [[0.2, -0.1]] * 3 + [[0.02, -0.01]],
}


@pytest.mark.parametrize(
    "change, words",
    [
        ({"speed": 1}, ["trajectory.speed", "not a known key"]),
        ({"a": None}, ["trajectory.a", "required"]),
        ({"base_hz": -1}, ["trajectory.base_hz", "-1", "> 0 Hz"]),
        ({"periods": 2.0}, ["trajectory.periods", "2.0", "integer"]),
        ({"q0": [0, 0, 0]}, ["trajectory.q0", "4 numbers"]),
        ({"a": [[0.5, -0.5]] * 3}, ["trajectory.a", "4 lists"]),
        ({"a": [[0.5, "x"]] * 4}, ["trajectory.a.0.1", "'x'"]),
        ({"a": [[0.5, -0.5], [0.5, -0.5], [0.5, -0.5], [1.0]]}, ["trajectory.a", "2, 2, 2, 1 harmonics"]),
        ({"a": [[0.5, -0.4]] * 4}, ["trajectory.a.0", "Σ a_k", "rest"]),
        ({"q0": [0.0, 3.0, 0.0, 0.1]}, ["elbow moves over", "[-3.05, 3.05] rad"]),
    ],
)
def test_fourier_table_errors_name_the_key(change, words):
    spec = {**_SPEC, **change}
    spec = {k: v for k, v in spec.items() if v is not None}
    with pytest.raises(ParameterError) as exc:
        fourier_of(spec, ROBOT)
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_scenario_file_dispatches_fourier_and_lists_it_as_a_kind(tmp_path):
    import tomli_w

    data = {"robot": {"preset": "paper"}, "trajectory": {**_SPEC, "periods": 3}}
    path = tmp_path / "s.toml"
    path.write_text(tomli_w.dumps(data))
    sc = load_scenario(path)
    assert isinstance(sc.trajectory, FourierTrajectory) and sc.trajectory.duration == pytest.approx(1.5)
    data["trajectory"] = {"kind": "spline"}
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(ConfigFileError, match='"fourier"'):
        load_scenario(path)


@pytest.mark.parametrize(
    "change, words",
    [
        (
            {"a": [[0.5, -0.5]] * 4, "b": [[0.2, -0.1]] * 4},
            "z's velocity reaches 1.03156 m/s, beyond its limit 0.5 m/s",
        ),
        ({"base_hz": 40.0}, "shoulder's acceleration reaches"),
        ({"base_hz": 1e300}, "beyond its limit 30 rad/s² (limits.shoulder.acceleration)"),  # no overflow warning
    ],
)
def test_a_series_beyond_the_speed_or_acceleration_limits_is_refused(change, words):
    import warnings

    from helpers import assert_clean_message

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ParameterError) as err:
            scenario_from_dict({"robot": {"preset": "paper"}, "trajectory": {**_SPEC, **change}})
    assert words in str(err.value), str(err.value)
    assert_clean_message(str(err.value), units=True)


# ---- the command ---------------------------------------------------------------------------------------------
def test_cli_excite_writes_a_scenario_that_simulate_runs(tmp_path):
    out = tmp_path / "ex.toml"
    args = ["excite", "paper", "--out", str(out), "--duration", "2", "--harmonics", "3", "--seed", "0"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "condition number" in res.output and "→" in res.output and "peak / limit" in res.output
    for word in ("position", "velocity", "acceleration", "torque", "shoulder", "z"):
        assert word in res.output
    again = runner.invoke(app, args)
    assert again.exit_code == 2 and "exists (--force overwrites it)" in again.output
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0
    sim = runner.invoke(app, ["simulate", str(out)])
    assert sim.exit_code == 0, sim.output
    assert "max |e|" in sim.output


def test_cli_excite_with_a_robot_file_and_bad_inputs(tmp_path):
    out = tmp_path / "ex.toml"
    res = runner.invoke(app, ["excite", str(EXAMPLE), "--out", str(out), "--duration", "2", "--harmonics", "2"])
    assert res.exit_code == 0, res.output
    assert load_scenario(out).spec["robot"]["file"].endswith("examples/robots/paper.toml")
    bad = runner.invoke(app, ["excite", "paper", "--out", str(tmp_path / "x.toml"), "--margin", "1.5"])
    assert bad.exit_code == 2 and "margin = 1.5" in bad.output
    bad = runner.invoke(app, ["excite", "paper", "--out", str(tmp_path / "x.csv")])
    assert bad.exit_code == 2 and ".toml" in bad.output
    bad = runner.invoke(app, ["excite", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "x.toml")])
    assert bad.exit_code == 2 and "no such file" in bad.output
