"""The ``scaralab`` command through typer's CliRunner (in process, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.model import lagrange, selfcheck

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "robots" / "paper.toml"
runner = CliRunner()


@pytest.fixture(scope="session")
def simplified_model() -> lagrange.LagrangeModel:
    """``derive(simplify=True)``, the model ``scaralab derive`` prints (derived once)."""
    return lagrange.derive(simplify=True)


@pytest.fixture
def fast_derive(monkeypatch, lagrange_model, simplified_model):
    """Give the commands the session's derivations instead of deriving again on every call."""
    monkeypatch.setattr(selfcheck, "derive", lambda **kw: lagrange_model)
    monkeypatch.setattr(lagrange, "derive", lambda **kw: simplified_model if kw.get("simplify") else lagrange_model)


def test_info_default_robot_passes_self_check(fast_derive):
    result = runner.invoke(app, ["info"])
    assert result.exit_code == 0, result.output
    out = result.output
    assert "robot paper-table3" in out and "reach 0.750 m" in out
    assert "PASS" in out and "FAIL" not in out
    assert "values from the paper" in out and "assumptions (not given by the paper)" in out


def test_info_with_robot_file(fast_derive):
    result = runner.invoke(app, ["info", "--robot", str(EXAMPLE)])
    assert result.exit_code == 0, result.output
    assert "PASS" in result.output
    assert "values from the paper" not in result.output  # provenance is printed for the preset only


def test_info_without_check_does_not_derive(monkeypatch):
    def boom(**kw):
        raise AssertionError("derive must not run with --no-check")

    monkeypatch.setattr(selfcheck, "derive", boom)
    result = runner.invoke(app, ["info", "--no-check"])
    assert result.exit_code == 0, result.output
    assert "self-check" not in result.output


def test_info_missing_robot_file(tmp_path):
    missing = tmp_path / "missing.toml"
    result = runner.invoke(app, ["info", "--robot", str(missing)])
    assert result.exit_code == 2
    assert f"error: {missing}: no such file" in " ".join(result.output.split())
    assert "Traceback" not in result.output


def test_info_invalid_robot_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE.read_text().replace("mass = 5.51", "mass = -5.51"))
    result = runner.invoke(app, ["info", "-r", str(bad)])
    assert result.exit_code == 2
    assert "links.elbow.mass = -5.51 kg: must be > 0" in " ".join(result.output.split())


def test_derive_prints_equations_and_agrees(fast_derive):
    result = runner.invoke(app, ["derive"])
    assert result.exit_code == 0, result.output
    out = result.output
    assert "agree" in out and "DISAGREE" not in out
    assert "M_SS = " in out and "M_zz = " in out and "G_z = g*(m1 + m2 + m3 + m_c + m_p)" in out


def test_derive_latex(fast_derive):
    result = runner.invoke(app, ["derive", "--latex"])
    assert result.exit_code == 0, result.output
    assert "agree" in result.output
    assert "\\cos{\\left(q_{E} \\right)}" in result.output


def test_simplified_model_equals_the_plain_one(lagrange_model, simplified_model):
    # the printed (trig-simplified) M is the same function as the one the checks evaluate
    rng = np.random.default_rng(0)
    pv = lagrange.param_values(scaralab.paper_robot())
    f_plain = sp.lambdify((lagrange_model.params, lagrange_model.q), list(lagrange_model.M))
    f_simple = sp.lambdify((simplified_model.params, simplified_model.q), list(simplified_model.M))
    for q in rng.uniform(-3, 3, (5, 4)):
        np.testing.assert_allclose(f_simple(pv, q), f_plain(pv, q), rtol=1e-13, atol=1e-15)
    # and it is simplified: no sines, no shoulder angle, every entry in cos(q_E), cos(q_W), cos(q_E + q_W) only
    q_s, q_e, q_w = simplified_model.q[:3]
    allowed = {sp.cos(q_e), sp.cos(q_w), sp.cos(q_e + q_w)}
    for e in simplified_model.M:
        assert not e.has(sp.sin) and q_s not in e.free_symbols
        assert e.atoms(sp.cos) <= allowed


def test_version_and_no_arguments():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.output.strip() == scaralab.__version__
    result = runner.invoke(app, [])
    assert "info" in result.output and "derive" in result.output


def test_errata_command_prints_the_table():
    result = CliRunner().invoke(app, ["errata"])
    assert result.exit_code == 0, result.output
    assert "| 19 |" in result.output and "not positive definite" in result.output
