"""The loop analysis' second evaluation: the friction linearised at rest, and the "stable only because of friction"
flag (LoopAnalysis.friction_held), where the tables show it, and that it says what a simulation shows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import scaralab
from scaralab.analysis.loops import default_frequencies, loop_analysis, rest_friction
from scaralab.control.servo import AxisCascadeGains, CascadeGains, ServoConfig, Table2Reading
from scaralab.model import with_lugre_friction
from scaralab.model.records import Robot
from scaralab.sim import Scenario
from scaralab.sim.conditions import Conditions
from scaralab.trajectory import Hold

ROBOT = scaralab.paper_robot(friction="smoothed")  # the model whose damping at rest holds a loop (the flag's case)
SMOOTHED_FILE = Path(__file__).resolve().parents[1] / "examples" / "robots" / "paper_smoothed.toml"
REALISTIC = Conditions(ideal_sensors=False, ideal_velocity=False, friction=True, delay_samples=1)
GRID = default_frequencies(ServoConfig(), 200)


def _table2(speed_scale: float = 1.0) -> ServoConfig:
    """Table 2 as the project reads it (SI, series), the speed-loop P scaled on every axis."""
    g = AxisCascadeGains.table2(Table2Reading.SERIES)
    a = AxisCascadeGains(**{**g.model_dump(), "speed_p": g.speed_p * speed_scale})
    return ServoConfig(law="independent", cascade=CascadeGains(shoulder=a, elbow=a, wrist=a, z=a))


def test_table2_at_the_extended_pose_with_5_percent_more_speed_gain_is_friction_held():
    """Measured: Table 2 at the extended pose has a gain margin of 0.05–0.15 dB; ×1.05 on the speed P it is
    unstable (|z| = 1.011), and the smoothed friction's damping at rest (400/250/70 N·m·s/rad) makes it stable —
    the flag, in the analysis, its notes and its table."""
    la = loop_analysis(_table2(1.05), ROBOT, "extended", conditions=REALISTIC, frequencies=GRID)
    assert not la.stable and la.stable_with_rest_friction and la.friction_held
    assert np.max(np.abs(la.rest_friction_poles)) < 1.0 < la.spectral_radius
    assert any("STABLE ONLY BECAUSE OF FRICTION" in n for n in la.notes)
    assert all(r["friction_held"] and not r["stable"] for r in la.table())


def test_well_tuned_loops_and_lugre_friction_are_not_flagged():
    for cfg, pose in ((_table2(1.0), "folded"), (_table2(0.5), "extended")):  # GM 9.3 dB; 8.8 dB
        la = loop_analysis(cfg, ROBOT, pose, conditions=REALISTIC, frequencies=GRID)
        assert la.stable and la.stable_with_rest_friction and not la.friction_held
        assert not any(r["friction_held"] for r in la.table())
    # LuGre at rest is a spring σ0 and a damper σ1 (16/6/1 N·m·s/rad): it does not hold the ×1.05 loop
    la = loop_analysis(_table2(1.05), with_lugre_friction(ROBOT), "extended", conditions=REALISTIC, frequencies=GRID)
    assert not la.stable and la.stable_with_rest_friction is False and not la.friction_held
    # no friction in the conditions: no second evaluation
    la = loop_analysis(_table2(1.05), ROBOT, "extended", conditions=REALISTIC.model_copy(update={"friction": False}),
                       frequencies=GRID)  # fmt: skip
    assert la.rest_friction_poles is None and la.stable_with_rest_friction is None and not la.friction_held


def test_rest_evaluation_equals_the_friction_as_extra_viscous_damping():
    """Independent path: the smoothed friction's rest linearisation is a pure damper, so the second evaluation's
    poles equal the ordinary analysis of a robot whose viscous friction carries that damping (and no Coulomb or
    Stribeck terms)."""
    la = loop_analysis(_table2(1.05), ROBOT, "extended", conditions=REALISTIC, frequencies=GRID)
    kf, df = rest_friction(ROBOT)
    assert np.all(kf == 0.0) and df == pytest.approx([400.0, 250.0, 70.0, 15000.0])
    data = ROBOT.to_dict()
    for j, name in enumerate(("shoulder", "elbow", "wrist", "z")):
        fr = data["drives"][name]["friction"]
        fr.update(viscous=fr["viscous"] + df[j], coulomb=0.0, stribeck=0.0)
    viscous = loop_analysis(_table2(1.05), Robot.from_dict(data), "extended", conditions=REALISTIC, frequencies=GRID)
    assert viscous.rest_friction_poles is None  # nothing left to linearise
    got, want = np.sort_complex(la.rest_friction_poles), np.sort_complex(viscous.poles)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


def _hold_p2p(robot, friction: bool) -> float:
    cond = REALISTIC.model_copy(update={"friction": friction, "initial_offset": (2e-5, -2e-5, 1e-5, 0.0)})
    res = scaralab.simulate(Scenario(robot, Hold(np.zeros(4), 0.4), servo=_table2(1.05), conditions=cond,
                                     duration=0.4))  # fmt: skip
    late = res.q[res.t > 0.25, :3]
    return float(np.max(np.ptp(late, axis=0)))


def test_the_flag_says_what_the_simulation_shows():
    """The flagged loop (×1.05, extended), simulated holding still after a 20 µrad nudge: with the smoothed friction
    it settles (under 5 µrad peak to peak); without friction, and with LuGre friction (not flagged), it oscillates
    at tens to hundreds of µrad."""
    assert _hold_p2p(ROBOT, True) < 5e-6
    assert _hold_p2p(ROBOT, False) > 5e-5
    assert _hold_p2p(with_lugre_friction(ROBOT), True) > 5e-5


def test_report_and_cli_show_the_flag(tmp_path):
    from typer.testing import CliRunner

    from scaralab.cli.app import app
    from scaralab.report.reproduction import _margin_cells

    assert _margin_cells({"stable": False, "friction_held": True, "gm": 1.0}, ("gm",)) == ["unstable (friction-held)"]
    assert _margin_cells({"stable": False, "friction_held": False, "gm": 1.0}, ("gm",)) == ["unstable"]
    scen = tmp_path / "held.toml"
    speed_p = 80.0 * 1.05
    axes = "".join(f"[servo.cascade.{a}]\nspeed_p = {speed_p}\n" for a in ("shoulder", "elbow", "wrist", "z"))
    scen.write_text(
        f'name = "held"\nduration = 0.1\n[robot]\nfile = "{SMOOTHED_FILE.as_posix()}"\n[trajectory]\nkind = "joint"\n'
        'start = [0.0, 0.0, 0.0, 0.1]\nend = [0.0, 0.0, 0.0, 0.1]\nlaw = "quintic"\nmove_time = 0.1\n'
        '[servo]\nlaw = "independent"\n[conditions]\nfriction = true\nideal_sensors = false\ndelay_samples = 1\n' + axes
    )
    res = CliRunner().invoke(app, ["analyze", str(scen), "--pose", "extended", "--out", str(tmp_path / "an")])
    assert res.exit_code == 0, res.output
    assert "stable only because of friction" in res.output and "STABLE ONLY BECAUSE OF FRICTION" in res.output
