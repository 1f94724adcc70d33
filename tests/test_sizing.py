"""Drive sizing (``scaralab.size_drives``): the rules hold, files ask for it, the CLI saves it, a sized robot tracks."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from robots import robots
from typer.testing import CliRunner

import scaralab
from scaralab import ConfigFileError, ParameterError
from scaralab.analysis import tracking_metrics
from scaralab.cli.app import app
from scaralab.control import ServoConfig
from scaralab.control.servo import TABLE2
from scaralab.io import load_robot, load_scenario, read_table, save_robot, scenario_from_dict
from scaralab.model import JOINT_NAMES, Robot, drive_checks, replace, size_drives
from scaralab.model.sizing import CURRENT_GAIN, CURRENT_LOOP_RATE_HZ, SPEED_GAIN

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "examples" / "scenarios"
PAPER = scaralab.paper_robot()
BARE = replace(PAPER, drives=None)
runner = CliRunner()


@pytest.fixture(scope="module")
def sized() -> Robot:
    return size_drives(BARE)


def _check_rules(robot: Robot, *, margin=1.2, fraction=1 / 3, headroom=0.2, counts=4e6, z_counts=1e7) -> None:
    """The rules every sized robot meets (docs/robot-file.md, "Drive sizing")."""
    assert robot.drives is not None
    Robot.from_dict(robot.to_dict())  # validates (effort <= K_t·I_peak among the cross-field rules)
    checks = drive_checks(robot)
    for name, lim, drive, check in zip(JOINT_NAMES, robot.limits.as_tuple(), robot.drives.as_tuple(), checks):
        m = drive.motor
        assert m.back_emf == m.torque_constant, name
        assert m.torque_constant * m.peak_current == pytest.approx(margin * lim.effort, rel=1e-12), name
        assert m.torque_constant * m.peak_current >= lim.effort, name
        # the voltage budget at the velocity limit and the peak current
        need = m.back_emf * lim.velocity + m.resistance * m.peak_current
        assert need <= (1 - headroom) * m.bus_voltage * (1 + 1e-12), name
        assert check.voltage_needed == pytest.approx(need, rel=1e-12)
        assert m.inductance / m.resistance == pytest.approx(2e-3, rel=1e-12), name
        assert check.current_loop_product <= 0.4 * (1 + 1e-12), name  # a well-damped sampled current loop
        if name != "z":
            assert m.continuous_current == pytest.approx(fraction * m.peak_current, rel=1e-12), name
            assert drive.encoder.counts == counts
        else:
            assert m.continuous_current >= min(m.peak_current, fraction * m.peak_current) * (1 - 1e-12)
            assert m.torque_constant * m.continuous_current >= robot.total_moving_mass * robot.gravity * (1 - 1e-12)
            assert drive.encoder.counts == z_counts
        assert drive.friction == scaralab.Friction(viscous=0.0, coulomb=0.0, stribeck=0.0)


def test_the_sizing_constants_are_the_controllers_defaults():
    servo = ServoConfig()
    assert SPEED_GAIN == TABLE2["speed_p"] == servo.cascade.shoulder.speed_p
    assert CURRENT_GAIN == TABLE2["current_p"] == servo.cascade.shoulder.current_p
    assert CURRENT_LOOP_RATE_HZ == servo.servo_rate_hz * servo.current_loop_ratio
    # the current PI's zero K_ci/K_cp is the winding pole R/L of the 2 ms time constant
    assert servo.cascade.shoulder.current_i / servo.cascade.shoulder.current_p == pytest.approx(1 / 2e-3)


def test_sized_paper_robot_meets_the_rules(sized):
    _check_rules(sized)
    assert sized.links == PAPER.links and sized.limits == PAPER.limits and sized.name == PAPER.name
    checks = drive_checks(sized)
    for c in checks[:3]:  # the speed loop sits around 500 rad/s: the geometric mean of its range over the poses
        assert math.sqrt(c.speed_crossover[0] * c.speed_crossover[1]) == pytest.approx(500.0, rel=1e-9)
        assert c.current_over_speed >= 4.0 * (1 - 1e-9)


def test_sized_drives_compare_with_the_paper_robots_assumed_drives(sized):
    """Not equal (the paper robot's drives are assumptions too), but of the same kind: each sized value within the
    factor stated in docs/robot-file.md of the paper robot's."""
    factors = {
        "torque_constant": 1.6,
        "resistance": 1.3,
        "inductance": 1.3,
        "peak_current": 1.6,
        "continuous_current": 1.6,
        "rotor_inertia": 2.2,
    }
    for name, mine, theirs in zip(JOINT_NAMES, sized.drives.as_tuple(), PAPER.drives.as_tuple()):
        assert mine.motor.bus_voltage == theirs.motor.bus_voltage == 320.0
        assert mine.encoder == theirs.encoder
        for key, factor in factors.items():
            a, b = getattr(mine.motor, key), getattr(theirs.motor, key)
            if b == 0.0:
                assert a == 0.0, (name, key)
                continue
            assert 1 / factor <= a / b <= factor, (name, key, a, b)
    # the table of docs/robot-file.md
    expected = {
        "shoulder": (3.924, 1.19, 2.379, 18.35),
        "elbow": (0.7118, 0.7812, 1.562, 40.46),
        "wrist": (0.1177, 0.7812, 1.562, 45.87),
        "z": (156.2, 2.5, 5.0, 4.608),
    }
    for name, drive in zip(JOINT_NAMES, sized.drives.as_tuple()):
        m = drive.motor
        got = (m.torque_constant, m.resistance, m.inductance * 1e3, m.peak_current)
        assert got == pytest.approx(expected[name], rel=2e-3), name


def test_sizing_ignores_drives_the_robot_already_has(sized):
    assert size_drives(PAPER) == sized
    assert size_drives(sized) == sized  # idempotent: the rotors it adds are replaced, not added twice


@given(robots())
def test_sized_random_robots_meet_the_rules_or_name_the_limit_they_cannot(robot):
    weight = robot.total_moving_mass * robot.gravity  # give Z the force to lift the drawn masses (else it says so)
    z = {**robot.limits.z.to_dict(), "effort": max(robot.limits.z.effort, 2.0 * weight)}
    robot = replace(robot, limits={**robot.limits.to_dict(), "z": z})
    try:
        out = size_drives(robot)
    except ParameterError as exc:
        for path, msg in exc.problems:
            assert path.startswith("limits."), (path, msg)
            assert ("needs at least" in msg and "V" in msg) or "cannot lift" in msg, msg
        return
    _check_rules(out)


@pytest.mark.parametrize("bus", [24.0, 48.0, 600.0])
def test_bus_voltage_override_keeps_the_budget(bus):
    try:
        out = size_drives(BARE, bus_voltage=bus)
    except ParameterError as exc:  # a bus too low for the paper robot's limits names the axes and voltages
        assert bus == 24.0 and "limits." in str(exc) and "raise bus_voltage" in str(exc)
        return
    assert all(d.motor.bus_voltage == bus for d in out.drives.as_tuple())
    _check_rules(out)


def test_overrides_are_applied():
    out = size_drives(BARE, margin=1.5, continuous_fraction=0.5, counts=2**20, z_counts=2e6, rotor_fraction=0.0)
    _check_rules(out, margin=1.5, fraction=0.5, counts=2**20, z_counts=2e6)
    for name, lim, d in zip(JOINT_NAMES, out.limits.as_tuple(), out.drives.as_tuple()):
        assert d.motor.peak_torque == pytest.approx(1.5 * lim.effort)
        assert d.motor.rotor_inertia == 0.0
        assert d.encoder.counts == (2e6 if name == "z" else 2**20)
        if name != "z":
            assert d.motor.continuous_current == pytest.approx(0.5 * d.motor.peak_current)


@pytest.mark.parametrize(
    "option, value, needle",
    [
        ("bus_voltage", 0.0, "size_drives.bus_voltage = 0.0 V: must be > 0 V"),
        ("bus_voltage", float("nan"), "size_drives.bus_voltage = nan V: must be a finite number"),
        ("margin", 0.9, "size_drives.margin = 0.9: must be >= 1"),
        ("margin", True, "size_drives.margin = True: must be a finite number"),
        ("continuous_fraction", 1.5, "size_drives.continuous_fraction = 1.5: must satisfy 0 < continuous_fraction"),
        ("continuous_fraction", 0.0, "size_drives.continuous_fraction = 0.0"),
        ("counts", -1.0, "size_drives.counts = -1.0 counts/rev: must be > 0 counts/rev"),
        ("z_counts", "1e7", "size_drives.z_counts = '1e7': must be a finite number"),
        ("speed_crossover", -5.0, "size_drives.speed_crossover = -5.0 rad/s: must be > 0 rad/s"),
        ("voltage_headroom", 1.0, "size_drives.voltage_headroom = 1.0"),
        ("resistive_share", 0.9, "size_drives.resistive_share = 0.9: with voltage_headroom = 0.2"),
        ("rotor_fraction", -0.1, "size_drives.rotor_fraction = -0.1: must be >= 0"),
    ],
)
def test_bad_overrides_name_the_option_its_value_and_the_rule(option, value, needle):
    with pytest.raises(ParameterError) as err:
        size_drives(BARE, **{option: value})
    assert needle in str(err.value)


def test_several_bad_overrides_are_listed_together():
    with pytest.raises(ParameterError) as err:
        size_drives(BARE, bus_voltage=-1.0, margin=0.5)
    assert [p for p, _ in err.value.problems] == ["size_drives.bus_voltage", "size_drives.margin"]


def test_limits_no_drive_can_meet_are_named():
    heavy = replace(BARE, limits={**BARE.limits.to_dict(), "z": {**BARE.limits.z.to_dict(), "effort": 200.0}})
    with pytest.raises(ParameterError, match=r"limits.z.effort = 200.0 N cannot lift .* \(m·g = 245.166 N\)"):
        size_drives(heavy)
    with pytest.raises(ParameterError) as err:
        size_drives(BARE, bus_voltage=12.0)
    text = str(err.value)
    assert "limits.shoulder: effort = 60.0 N·m at velocity = 6.0 rad/s needs at least" in text
    assert "bus_voltage = 12.0 V" in text and "raise bus_voltage" in text
    with pytest.raises(TypeError, match="must be a scaralab Robot"):
        size_drives(BARE.to_dict())


def test_drive_checks_need_drives():
    with pytest.raises(ValueError, match=r"has no drives: size them first \(scaralab.size_drives\(robot\)\)"):
        drive_checks(BARE)
    with pytest.raises(ParameterError, match="drive_checks.speed_gain = 0.0 A·s/rad: must be > 0"):
        drive_checks(PAPER, speed_gain=0.0)


# ---- files ------------------------------------------------------------------------------------------------------


def _bare_file(tmp_path: Path, suffix: str = ".toml", drives: str | None = None) -> Path:
    path = tmp_path / f"bare{suffix}"
    save_robot(BARE, path)
    if drives is not None:
        text = path.read_text()
        line = f'drives = "{drives}"\n' if suffix == ".toml" else f"drives: {drives}\n"
        path.write_text(line + text)
    return path


@pytest.mark.parametrize("suffix", [".toml", ".yaml"])
def test_drives_sized_in_a_robot_file_sizes_on_loading(tmp_path, sized, suffix):
    robot = load_robot(_bare_file(tmp_path, suffix, drives="sized"))
    assert robot == sized


def test_drives_with_another_string_is_refused(tmp_path):
    path = _bare_file(tmp_path, drives="auto")
    with pytest.raises(ConfigFileError) as err:
        load_robot(path)
    assert str(err.value).startswith(str(path))
    assert "drives = 'auto': must be 'sized'" in str(err.value) and "[drives.shoulder]" in str(err.value)


def test_sized_file_with_bad_limits_names_the_file(tmp_path):
    path = _bare_file(tmp_path, drives="sized")
    path.write_text(path.read_text().replace("effort = 600.0", "effort = 100.0"))
    with pytest.raises(ConfigFileError) as err:
        load_robot(path)
    assert str(err.value).startswith(f"{path}: limits.z.effort = 100.0 N cannot lift")


def test_a_scenario_with_a_robot_file_without_drives_names_the_file(tmp_path):
    robot = _bare_file(tmp_path)
    text = (SCENARIOS / "shoulder_180_independent.toml").read_text()
    scenario = tmp_path / "s.toml"
    scenario.write_text(text.replace('preset = "paper"', 'file = "bare.toml"'))
    with pytest.raises(ConfigFileError) as err:
        load_scenario(scenario)
    msg = str(err.value)
    assert msg.startswith(f"{scenario}: robot.drives: robot 'paper-table3' in {robot} has no drives")
    for needle in ("[drives.shoulder]", 'drives = "sized"', f"scaralab size-drives {robot} --out FILE"):
        assert needle in msg, msg
    # the same file with drives = "sized" simulates
    robot.write_text('drives = "sized"\n' + robot.read_text())
    assert load_scenario(scenario).robot.drives is not None


def test_the_simulators_message_says_how_to_add_drives():
    from scaralab.sim import Scenario
    from scaralab.trajectory import Hold

    with pytest.raises(ParameterError) as err:
        scaralab.simulate(Scenario(robot=BARE, trajectory=Hold(np.zeros(4) + [0, 0, 0, 0.1], 0.01)))
    msg = str(err.value)
    assert "robot 'paper-table3' has no drives" in msg
    assert "scaralab.size_drives(robot)" in msg and 'drives = "sized"' in msg and "[drives.shoulder]" in msg


# ---- the command line -----------------------------------------------------------------------------------------


def test_size_drives_prints_the_sized_values(tmp_path, sized):
    res = runner.invoke(app, ["size-drives", str(_bare_file(tmp_path))], env={"COLUMNS": "160"})
    assert res.exit_code == 0, res.output
    for fragment in ("sized drives of paper-table3", "3.924", "0.7118", "156.2", "18.35", "checks", "rules"):
        assert fragment in res.output, res.output
    assert "write them with --out FILE" in res.output
    assert "replace them" not in res.output  # the file had no drives of its own


@pytest.mark.parametrize("suffix", [".toml", ".yaml"])
def test_size_drives_out_round_trips_and_refuses_to_overwrite(tmp_path, sized, suffix):
    src = _bare_file(tmp_path)
    out = tmp_path / f"sized{suffix}"
    res = runner.invoke(app, ["size-drives", str(src), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert f"wrote {out}" in res.output
    data = read_table(out)
    assert isinstance(data["drives"], dict)  # the concrete tables, not drives = "sized"
    assert load_robot(out) == sized
    before = out.read_bytes()
    res = runner.invoke(app, ["size-drives", str(src), "--out", str(out), "--bus-voltage", "48"])
    assert res.exit_code == 2 and "exists (--force overwrites it)" in res.output, res.output
    assert out.read_bytes() == before
    res = runner.invoke(app, ["size-drives", str(src), "--out", str(out), "--bus-voltage", "48", "--force"])
    assert res.exit_code == 0, res.output
    assert load_robot(out) == size_drives(BARE, bus_voltage=48.0)


def test_size_drives_cli_errors(tmp_path):
    src = _bare_file(tmp_path)
    res = runner.invoke(app, ["size-drives", str(src), "--margin", "0.5"])
    assert res.exit_code == 2 and "size_drives.margin = 0.5: must be >= 1" in res.output, res.output
    res = runner.invoke(app, ["size-drives", str(src), "--out", str(tmp_path / "x.json")])
    assert res.exit_code == 2 and "must be a .toml, .yaml or .yml file" in res.output, res.output
    res = runner.invoke(app, ["size-drives", str(tmp_path / "missing.toml")])
    assert res.exit_code == 2 and "no such file" in res.output, res.output
    res = runner.invoke(app, ["size-drives", str(ROOT / "examples" / "robots" / "paper.toml")])
    assert res.exit_code == 0 and "replace them" in res.output, res.output


# ---- closed loop --------------------------------------------------------------------------------------------------


def _run(robot: Robot, scenario: str):
    data = read_table(SCENARIOS / f"{scenario}.toml")
    data["robot"] = {"record": robot.to_dict()}
    return scaralab.simulate(scenario_from_dict(data, base=SCENARIOS))


@pytest.mark.parametrize("scenario", ["shoulder_180_decoupled_feedforward", "shoulder_180_independent"])
def test_a_sized_robot_tracks_the_shoulder_180_move_within_its_limits(sized, scenario):
    """The paper's shoulder 0 → 180° move (1.5 s quintic, realistic sensors, 16 kHz current loops; friction on, but
    the sized drives have none) on the paper robot with sized drives, under the Table 2 gains as they are."""
    res = _run(sized, scenario)
    m = tracking_metrics(res)
    peak = np.array([d.motor.peak_current for d in sized.drives.as_tuple()])
    # within its limits: the current command never reached its limit (min(I_peak, effort/K_t)) on any axis
    assert not [e for e in res.events if e.kind == "current_limit"], res.events
    assert np.all(np.abs(res.current_cmd) < peak)
    assert np.all(np.isfinite(res.q)) and not res.metadata["partial"]  # no divergence
    assert np.max(np.abs(res.q[-1, :3] - [math.pi, 0.0, 0.0])) < 1e-4
    quantum = 2 * math.pi / 4e6  # one encoder count, 1.571 µrad
    # in position at the end (1.5 s after the move): within 2 counts on every rotary axis
    assert np.all(np.abs(m.final_error[:3]) <= 2 * quantum), m.final_error
    if scenario.endswith("decoupled_feedforward"):
        # the tip stays within 0.1 mm of its path (a wafer handler's placement accuracy) on every axis at the
        # 0.75 m reach: |e| <= 0.1 mm / 0.75 m = 133 µrad
        assert np.all(np.abs(m.max_error[:3]) <= 1e-4 / sized.reach), m.max_error
    else:
        # the baseline cascade's error is set by the Table 2 gains: no worse than 2 × the paper robot's drives give
        ref = tracking_metrics(_run(PAPER, scenario))
        assert np.all(np.asarray(m.max_error[:3]) <= 2 * np.asarray(ref.max_error[:3])), (m.max_error, ref.max_error)
