"""H∞ designs from the command line and from scenario files: ``scaralab design hinf``, ``[servo.outer.<axis>]``
tables (kind = "pd", "statespace", "hinf"), and bandwidth-matched designs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.synthesis import design_hinf, outer_loop
from scaralab.synthesis.matching import matched_hinf

runner = CliRunner()
ROBOT = scaralab.paper_robot()

SCENARIO = """
name = "outer-loops"
duration = 0.4
seed = 1
[robot]
preset = "paper"
[trajectory]
kind = "joint"
start = [0.0, 0.0, 0.0, 0.1]
end = [20.0, 0.0, 0.0, 0.1]
angle_unit = "deg"
law = "quintic"
move_time = 0.3
[servo]
law = "computed_torque"
{outer}
[conditions]
delay_samples = 1
"""


def _scenario(tmp_path: Path, outer: str) -> Path:
    p = tmp_path / "sc.toml"
    p.write_text(SCENARIO.format(outer=outer))
    return p


def test_design_hinf_command_writes_a_design_that_scenarios_can_run(tmp_path):
    out = tmp_path / "designs" / "elbow.toml"
    result = runner.invoke(app, ["design", "hinf", "paper", "--axis", "elbow", "--bandwidth", "20", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "γ (achieved)" in result.output and "phase margin" in result.output and "stable" in result.output
    assert out.is_file() and out.with_suffix(".png").is_file() and out.with_suffix(".svg").is_file()
    design = scaralab.io.load_design(out)
    direct = design_hinf(ROBOT, "elbow", bandwidth_hz=20.0)
    np.testing.assert_allclose(design.controller.A, direct.controller.A, rtol=1e-12, atol=1e-9)
    assert design.gamma == pytest.approx(direct.gamma, rel=1e-12)
    # the file as a scenario's outer loop, the same design inline as kind = "hinf", and a PD block
    sc_path = _scenario(
        tmp_path,
        f'[servo.outer.elbow]\nkind = "statespace"\nfile = "{out.relative_to(tmp_path)}"\n'
        '[servo.outer.shoulder]\nkind = "hinf"\nbandwidth_hz = 20.0\npose = [0.0, 0.0, 0.0, 0.1]\n'
        '[servo.outer.wrist]\nkind = "pd"\nnatural_frequency = 60.0\nintegral = 36000.0\n',
    )
    sc = scaralab.load_scenario(sc_path)
    outer = sc.servo.outer
    assert outer.elbow.label == "statespace" and outer.elbow.order == 10
    assert outer.shoulder.label == "hinf" and outer.wrist.label == "pid" and outer.z is None
    expected = outer_loop(direct.controller, sc.servo.servo_period)
    np.testing.assert_allclose(np.array(outer.elbow.a), np.array(expected.a), rtol=1e-12, atol=1e-12)
    res = scaralab.simulate(sc)
    assert res.completed and np.abs(res.error[:, :3]).max() < 1e-3


def test_design_hinf_command_refuses_bad_input(tmp_path):
    result = runner.invoke(app, ["design", "hinf", "paper", "--axis", "knee", "--out", str(tmp_path / "d.toml")])
    assert result.exit_code == 2 and "axis = 'knee'" in result.output
    result = runner.invoke(app, ["design", "hinf", "paper", "--bandwidth", "500", "--out", str(tmp_path / "d.toml")])
    assert result.exit_code == 2 and "bandwidth_hz = 500.0 Hz: must be ≤" in result.output
    result = runner.invoke(app, ["design", "hinf", "paper", "--pose", "a,b", "--out", str(tmp_path / "d.toml")])
    assert result.exit_code == 2 and "--pose" in result.output
    result = runner.invoke(app, ["design", "hinf", "paper", "--out", str(tmp_path / "d.txt")])
    assert result.exit_code == 2 and ".toml" in result.output


@pytest.mark.parametrize(
    "outer, message",
    [
        ('[servo.outer.elbow]\nkind = "lqr"\n', "servo.outer.elbow.kind = 'lqr': must be one of pd, block, statespace"),
        ('[servo.outer.elbow]\nkind = "hinf"\nbandwidth = 20.0\n', "servo.outer.elbow.bandwidth"),
        ('[servo.outer.elbow]\nkind = "hinf"\nbandwidth_hz = 900.0\n', "bandwidth_hz = 900.0 Hz"),
        ('[servo.outer.elbow]\nkind = "statespace"\na = [[0.5]]\n', "missing: b, c, d"),
        ('[servo.outer.knee]\nkind = "pd"\n', "servo.outer.knee"),
        ('[servo.outer.elbow]\nkind = "pd"\nnatural_frequency = -1.0\n', "natural_frequency = -1.0"),
    ],
)
def test_outer_loop_tables_are_validated(tmp_path, outer, message):
    with pytest.raises(scaralab.ConfigFileError, match=message.replace("(", "\\(").replace(")", "\\)")):
        scaralab.load_scenario(_scenario(tmp_path, outer))


def test_inline_state_space_block_in_a_scenario(tmp_path):
    # a continuous lead filter as matrices: 3600·(1 + s/30)/(1 + s/3000) = 360000 − 1.0692e9/(s + 3000), by Tustin
    sc = scaralab.load_scenario(
        _scenario(
            tmp_path,
            '[servo.outer.elbow]\nkind = "statespace"\na = [[-3000.0]]\nb = [[1.0]]\n'
            "c = [[-1.0692e9]]\nd = [[360000.0]]\n",
        )
    )
    assert sc.servo.outer.elbow.order == 1
    a = sc.servo.outer.elbow.a[0][0]
    assert a == pytest.approx((1 - 3000 * 1.25e-4) / (1 + 3000 * 1.25e-4), rel=1e-12)  # Tustin pole


def test_matched_hinf_reaches_the_target_bandwidth():
    for axis, target in (("shoulder", 152.4), ("wrist", 139.6)):
        d = matched_hinf(ROBOT, axis, target)
        assert d.stable and d.margins.phase_margin > 30
        assert abs(math.log(d.margins.bandwidth / target)) < math.log(1.2)
    with pytest.raises(ValueError, match="bandwidth = -1.0 rad/s"):
        matched_hinf(ROBOT, "elbow", -1.0)


def test_an_inline_hinf_loop_is_designed_on_the_nominal_robot(tmp_path):
    """kind = "hinf" under a model mismatch: the design is the one on the robot the controller holds (the
    scenario's nominal robot, drawn as simulate draws it), not on the true robot."""
    from scaralab.sim.conditions import nominal_robot
    from scaralab.synthesis import matched_hinf  # documented at scaralab.synthesis

    assert callable(matched_hinf)
    table = '[servo.outer.shoulder]\nkind = "hinf"\nbandwidth_hz = 20.0\npose = [0.0, 0.0, 0.0, 0.1]\n'
    sc = scaralab.load_scenario(_scenario(tmp_path, table + "[mismatch]\ninertia = 1.3\n"))
    dt = sc.servo.servo_period
    nominal = nominal_robot(sc.robot, sc.mismatch, np.random.default_rng(sc.seed))

    def block(robot):
        d = design_hinf(robot, "shoulder", bandwidth_hz=20.0, pose=[0.0, 0.0, 0.0, 0.1], dt=dt, delay_samples=1)
        return np.array(outer_loop(d.controller, dt).a)

    got = np.array(sc.servo.outer.shoulder.a)
    np.testing.assert_allclose(got, block(nominal), rtol=1e-12, atol=1e-12)
    # and the nominal robot is not the true one here (the design's input differs)
    assert nominal.links.shoulder.inertia == pytest.approx(1.3 * sc.robot.links.shoulder.inertia, rel=1e-12)
