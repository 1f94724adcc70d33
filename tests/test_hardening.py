"""Bad inputs get one clear message naming the file, the key, the value and the rule — never a traceback.

One test per input class reported in the hardening issue (the cases it lists as tracebacks or silent coercions).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from scaralab.cli.app import app
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.io import load_robot, load_scenario, save_robot
from scaralab.io.robot_file import read_table
from scaralab.model import paper_robot
from scaralab.trajectory import joint_move, radial_move
from scaralab.trajectory.joint import PlanningError

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "scenarios" / "shoulder_180_computed_torque.toml"
STATIONS = ROOT / "examples" / "stations" / "fab.toml"
runner = CliRunner()


def _scenario(tmp_path: Path, old: str, new: str, name: str = "s.toml") -> Path:
    text = SCENARIO.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _fails_cleanly(args: list[str], *needles: str) -> str:
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and res.exception is None or isinstance(res.exception, SystemExit)
    for n in needles:
        assert n in res.output, res.output
    return res.output


@pytest.mark.parametrize("kind", ["file", "uncreatable"])
def test_simulate_out_is_checked_before_the_run(tmp_path, kind):
    if kind == "file":
        out = tmp_path / "afile"
        out.write_text("keep")
        needle = "exists and is not a folder"
    else:
        blocker = tmp_path / "blocker"
        blocker.write_text("")
        out = blocker / "sub"  # a folder under a file cannot be created
        needle = "cannot write there"
    text = _fails_cleanly(["simulate", str(SCENARIO), "--out", str(out)], "--out", needle)
    assert "servo samples" not in text  # refused before the run, not after it
    if kind == "file":
        assert out.read_text() == "keep"


@pytest.mark.parametrize("value, shown", [('"1.5"', "'1.5'"), ("-1.5", "-1.5"), ("true", "True"), ("0", "0")])
def test_move_time_of_the_wrong_type_or_sign_names_its_key(tmp_path, value, shown):
    path = _scenario(tmp_path, "move_time = 1.5", f"move_time = {value}")
    with pytest.raises(ConfigFileError) as err:
        load_scenario(path)
    unit = " s" if shown[0] in "-0123456789" else ""  # a number's unit (scaralab.field_units), not a string's
    assert str(err.value) == f"{path}: trajectory.move_time = {shown}{unit}: must be a finite number of seconds > 0"
    _fails_cleanly(["simulate", str(path)], "trajectory.move_time")


def test_a_file_that_is_not_text_is_named(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ConfigFileError, match=r"binary\.toml: is not a text file"):
        load_scenario(path)
    nul = tmp_path / "nul.yaml"
    nul.write_bytes(b"name: a\x00b\n")
    with pytest.raises(ConfigFileError, match=r"nul\.yaml: is not a text file: it holds NUL bytes"):
        read_table(nul)
    _fails_cleanly(["simulate", str(path)], "is not a text file")


def test_a_radial_move_outside_the_z_stroke_is_refused(tmp_path):
    robot = paper_robot()
    lo, hi = robot.limits.z.position
    with pytest.raises(PlanningError, match=rf"z = 0.5 m lies outside the Z axis's position limits \[{lo:g}, {hi:g}\]"):
        radial_move(robot, 0.0, 0.3, 0.6, z=0.5)
    with pytest.raises(PlanningError, match="z = nan m: must be a finite number"):
        radial_move(robot, 0.0, 0.3, 0.6, z=math.nan)
    radial = (ROOT / "examples" / "scenarios" / "radial_extend_decoupled_feedforward.toml").read_text()
    path = tmp_path / "radial.toml"
    path.write_text(radial.replace("z = 0.1", "z = 0.9"))
    assert "z = 0.9" in path.read_text()
    with pytest.raises(ConfigFileError, match="z = 0.9 m lies outside"):
        load_scenario(path)


@pytest.mark.parametrize("dt", ["0", "-1e-3", "nan"])
def test_plan_dt_must_be_positive(dt):
    _fails_cleanly(
        ["plan", str(STATIONS), "-s", "pick foup1:5", "--dt", dt], "--dt", "must be a finite sampling period > 0"
    )


def test_a_key_given_twice_in_yaml_is_refused_as_in_toml(tmp_path):
    stations = tmp_path / "st.yaml"
    stations.write_text("stations:\n  a: {angle: 1, radius: 0.5}\n  a: {angle: 2, radius: 0.5}\n")
    with pytest.raises(ConfigFileError, match=r"line 3: key 'a' is given twice in one table \(line 2 and line 3\)"):
        read_table(stations)
    robot = tmp_path / "robot.yaml"
    save_robot(paper_robot(), robot)
    text = robot.read_text()
    robot.write_text("name: again\n" + text)
    with pytest.raises(ConfigFileError, match="key 'name' is given twice"):
        load_robot(robot)
    toml = tmp_path / "robot.toml"
    save_robot(paper_robot(), toml)
    toml.write_text('name = "again"\n' + toml.read_text())
    with pytest.raises(ConfigFileError, match="invalid TOML"):
        load_robot(toml)


def test_brackets_in_help_and_messages_survive_the_terminal(tmp_path):
    res = runner.invoke(app, ["plan", "--help"])
    assert res.exit_code == 0
    for unit in ("[mm]", "[s]", "[kPa]"):
        assert unit in res.output, res.output
    bad = tmp_path / "st.toml"
    bad.write_text(STATIONS.read_text().replace("angle_deg = 90.0", 'angle_deg = "x"'))
    text = _fails_cleanly(["plan", str(bad), "-s", "pick foup1:5"], "stations.foup1")
    assert "'x'" in text
    empty = tmp_path / "empty.toml"
    empty.write_text("[transfer]\nlift = 0.008\n")
    _fails_cleanly(["plan", str(empty), "-s", "pick a"], "[stations.NAME]")


def test_a_robot_without_drives_names_the_file_and_the_missing_tables(tmp_path):
    save_robot(paper_robot(drives=False), tmp_path / "bare.toml")
    path = _scenario(tmp_path, 'preset = "paper"', 'file = "bare.toml"')
    text = _fails_cleanly(["simulate", str(path)], str(path), "robot.drives", "has no drives", "[drives.shoulder]")
    assert "nominal" not in text


def test_several_problems_are_reported_one_per_line(tmp_path):
    path = tmp_path / "r.toml"
    save_robot(paper_robot(), path)
    text = path.read_text().replace("mass = 6.32", "mass = -6.32", 1).replace("com = 0.09", "com = -0.09", 1)
    path.write_text(text)
    with pytest.raises(ConfigFileError) as err:
        load_robot(path)
    lines = str(err.value).splitlines()
    assert lines[0].endswith("2 problems:")
    assert lines[1].strip() == "links.shoulder.mass = -6.32 kg: must be > 0"
    assert lines[2].strip().startswith("links.elbow.com = -0.09 m lies outside the link")


@pytest.mark.parametrize(
    "old, new, key, rule",
    [
        ("mass = 6.32", 'mass = "6.32"', "links.shoulder.mass = '6.32'", "must be a number, not a string"),
        ("mass = 6.32", "mass = true", "links.shoulder.mass = True", "must be a number, not a boolean"),
        ("position = [", 'position = ["-3.05", ', "limits.shoulder.position", "must be a number, not a string"),
    ],
)
def test_numbers_are_not_coerced_from_strings_or_booleans(tmp_path, old, new, key, rule):
    path = tmp_path / "r.toml"
    save_robot(paper_robot(), path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1).replace('["-3.05", -3.05,', '["-3.05",'))
    with pytest.raises(ConfigFileError) as err:
        load_robot(path)
    assert key in str(err.value) and rule in str(err.value)


@pytest.mark.parametrize("value", ["1", '"yes"'])
def test_booleans_are_not_coerced_from_numbers_or_strings(tmp_path, value):
    path = _scenario(tmp_path, "friction = true", f"friction = {value}")
    with pytest.raises(ConfigFileError, match=r"conditions\.friction = .*: must be true or false"):
        load_scenario(path)


def test_numbers_still_take_integers_and_records_still_round_trip(tmp_path):
    path = tmp_path / "r.toml"
    save_robot(paper_robot(), path)
    path.write_text(path.read_text().replace("mass = 6.32", "mass = 6", 1))
    assert load_robot(path).links.shoulder.mass == 6.0
    with pytest.raises(ParameterError):
        type(paper_robot().links.shoulder)(length=0.25, com=0.1, inertia=0.1, mass="1")


def test_debug_shows_the_traceback(tmp_path):
    path = _scenario(tmp_path, "move_time = 1.5", 'move_time = "1.5"')
    plain = runner.invoke(app, ["simulate", str(path)])
    debug = runner.invoke(app, ["--debug", "simulate", str(path)])
    assert plain.exit_code == debug.exit_code == 2
    assert "Traceback" not in plain.output
    assert "Traceback (most recent call last)" in debug.output and "ConfigFileError" in debug.output
    assert debug.output.rstrip().endswith("must be a finite number of seconds > 0")


def test_an_angle_in_degrees_where_radians_are_expected_says_so():
    from scaralab.trajectory import joint_move

    with pytest.raises(PlanningError, match=r"shoulder = 90 lies outside .* degrees where radians are expected"):
        joint_move(paper_robot(), [0.0, 0.0, 0.0, 0.1], [90.0, 0.0, 0.0, 0.1], duration=1.0)
    with pytest.raises(PlanningError) as err:
        joint_move(paper_robot(), [0.0, 0.0, 0.0, 0.1], [3.4, 0.0, 0.0, 0.1], duration=1.0)
    assert "degrees" not in str(err.value)  # just beyond the limit, not a unit mistake


def test_a_diverged_run_is_saved_marked_partial(tmp_path):
    from scaralab.io.robot_file import read_table as read
    from scaralab.io.scenario_file import scenario_from_dict
    from scaralab.sim import SimulationDiverged, load_result, simulate

    data = read(SCENARIO)
    robot = paper_robot().to_dict()
    robot["limits"]["shoulder"]["velocity"] = 0.05  # runaway limit 20 × 0.05 rad/s, far below the move's speed
    data["robot"] = {"record": robot}
    with pytest.raises(SimulationDiverged) as err:
        simulate(scenario_from_dict(data, base=SCENARIO.parent))
    res = err.value.result
    assert res.metadata["partial"] is True and not res.completed
    saved = load_result(res.save(tmp_path / "partial.npz"))
    assert saved.metadata["partial"] is True and saved.t.size == res.t.size


def test_an_interrupted_write_leaves_the_old_file(tmp_path):
    """A write killed by a signal half-way (here: an exception from inside the writer, as KeyboardInterrupt from
    SIGINT would be) leaves the previous file whole and no temporary file behind."""
    import signal

    from scaralab._files import atomic_write_with

    path = tmp_path / "result.bin"
    path.write_bytes(b"old and whole")

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, handler)
    try:

        def slow_writer(fh):
            fh.write(b"new, half")
            signal.setitimer(signal.ITIMER_REAL, 0.01)
            import time

            time.sleep(1.0)  # the signal arrives here
            fh.write(b" and the rest")

        with pytest.raises(KeyboardInterrupt):
            atomic_write_with(path, slow_writer)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert path.read_bytes() == b"old and whole"
    assert [p.name for p in tmp_path.iterdir()] == ["result.bin"]


@pytest.mark.parametrize(
    "call, text",
    [
        (lambda r: radial_move(r, "0", 0.3, 0.6, z=0.1), "angle = '0' rad: must be a finite number, not a str"),
        (lambda r: radial_move(r, 0.0, math.nan, 0.6, z=0.1), "r_start = nan m: must be a finite number"),
        (lambda r: radial_move(r, 0.0, 0.3, -0.6, z=0.1), "r_end = -0.6 m: must be > 0"),
        (lambda r: radial_move(r, 0.0, 0.3, 0.6, z=0.1, duration=0.0), "duration = 0.0 s: must be > 0"),
        (lambda r: radial_move(r, 0.0, 0.3, 0.6, z=True), "z = True m: must be a finite number, not a bool"),
    ],
)
def test_planner_arguments_in_python_are_checked_by_name(call, text):
    with pytest.raises(PlanningError) as err:
        call(paper_robot())
    assert text in str(err.value)


def test_joint_move_duration_of_the_wrong_type():
    from scaralab.trajectory import joint_move

    with pytest.raises(PlanningError, match=r"duration = '1' s: must be a finite number, not a str"):
        joint_move(paper_robot(), [0.0, 0.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.1], duration="1")


def test_sweep_out_that_cannot_be_written_is_refused_before_any_run(tmp_path):
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    sweep_file = ROOT / "benchmarks" / "sweeps" / "ct_ideal_mass.toml"
    _fails_cleanly(["sweep", str(sweep_file), "--out", str(blocker / "sub")], "cannot write there")
    _fails_cleanly(["sweep", str(sweep_file), "--out", str(blocker)], "exists and is not a folder")


def test_an_absurd_move_time_is_refused_before_its_powers_overflow(tmp_path):
    # found by tests/test_fuzz_loaders.py: move_time = 5.6e102 s made the quintic's s⃛/T³ overflow (OverflowError)
    with pytest.raises(PlanningError, match=r"duration = 5.6e\+102 s: must be <= 86400 s"):
        joint_move(paper_robot(), [0, 0, 0, 0.1], [1, 0, 0, 0.1], duration=5.6e102)
    with pytest.raises(PlanningError, match="must be <= 86400 s"):
        radial_move(paper_robot(), 0.0, 0.3, 0.6, z=0.1, duration=1e9)


def test_a_run_too_long_to_record_is_refused_with_its_size():
    import dataclasses

    from scaralab.sim import simulate

    sc = load_scenario(Path(__file__).resolve().parents[1] / "examples/scenarios/shoulder_180_independent.toml")
    with pytest.raises(ValueError, match=r"GiB of records: at most 8 GiB"):
        simulate(dataclasses.replace(sc, duration=1e7))


# ---- round three (issue 23): a new user's bad values, each refused naming the file's own key, value and unit -----
_JOINT = {"kind": "joint", "start": [0.0, 0.5, 0.0, 0.1], "end": [1.0, 0.5, 0.0, 0.1]}
_RADIAL = {"kind": "radial", "angle_deg": 90.0, "r_start": 0.3, "r_end": 0.7, "z": 0.1}


@pytest.mark.parametrize(
    "changes, text",
    [
        # the planners' argument names (r_start, q_end, duration) said as the [trajectory] keys
        ({"trajectory": {**_RADIAL, "r_start": -1.0}}, "trajectory.r_start = -1.0 m: must be > 0"),
        ({"trajectory": {**_RADIAL, "z": 2.5}}, "trajectory.z = 2.5 m lies outside the Z axis's position limits"),
        ({"trajectory": {**_JOINT, "end": [1.0, 0.5, 0.0, 2.5]}}, "trajectory.end.3 = 2.5 m lies outside its position"),
        ({"trajectory": {**_JOINT, "start": [9.0, 0.5, 0.0, 0.1]}}, "trajectory.start.0 = 9 rad lies outside"),
        ({"trajectory": {**_JOINT, "move_time": 1e300}}, "trajectory.move_time = 1e+300 s: must be <= 86400 s"),
        # a payload's own keys under payload. (not "offset = -1.0 m")
        ({"payload": {"offset": -1.0}}, "payload.offset = -1.0 m: must be >= 0"),
        # a whole number said so, not pydantic's wording
        ({"servo": {"current_loop_ratio": 2.5}}, "servo.current_loop_ratio = 2.5: must be a whole number"),
        ({"conditions": {"delay_samples": 1e300}}, "conditions.delay_samples = 1e+300: must be a whole number (this"),
        ({"duration": 1e300}, "duration = 1e+300 s: must be <= 86400 s (a day)"),
        # an outer loop's design argument by its key's dotted path
        (
            {"servo": {"law": "computed_torque", "outer": {"elbow": {"kind": "hinf", "bandwidth_hz": -3.0}}}},
            "servo.outer.elbow.bandwidth_hz = -3.0 Hz: must be a finite number > 0",
        ),
        # a record's own rule by the dotted path of the key it refuses, the unit from the table
        ({"servo": {"servo_rate_hz": 2.5}}, "servo.velocity_filter_hz = 1500.0 Hz must be below the servo Nyquist"),
        (
            {"servo": {"law": "computed_torque", "computed_torque": {"z": {"integral": 1e9}}}},
            "servo.computed_torque.z.integral = 1000000000.0 1/s³ must be < Kp·Kd = 432000.0 1/s³",
        ),
    ],
)
def test_bad_scenario_values_name_the_files_key_the_value_and_its_unit(changes, text):
    from helpers import assert_clean_message

    from scaralab.io import scenario_from_dict

    with pytest.raises(ParameterError) as err:
        scenario_from_dict({"robot": {"preset": "paper"}, "trajectory": _JOINT, **changes})
    assert text in str(err.value), str(err.value)
    assert_clean_message(str(err.value), units=True)


def test_an_empty_design_matrix_is_refused_not_a_reshape_error(tmp_path):
    import copy

    import tomli_w
    from test_fuzz_loaders import _tree

    from scaralab.io import load_design

    tree = copy.deepcopy(_tree("design"))  # the shared valid table stays as it is
    tree["weights"]["W_S"]["D"] = []
    path = tmp_path / "d.toml"
    path.write_text(tomli_w.dumps(tree), encoding="utf-8")
    with pytest.raises(ConfigFileError, match=r"weights\.W_S\.D is empty: must be 1×1"):
        load_design(path)
    tree = copy.deepcopy(_tree("design"))
    tree["spec"]["complementary"] = 0
    path.write_text(tomli_w.dumps(tree), encoding="utf-8")
    with pytest.raises(ConfigFileError, match=r"spec\.complementary = 0: must be true or false"):
        load_design(path)
    tree = copy.deepcopy(_tree("design"))
    tree["spec"]["shift"] = -1.0
    path.write_text(tomli_w.dumps(tree), encoding="utf-8")
    with pytest.raises(ConfigFileError, match=r"spec\.shift = -1\.0 rad/s: must be a finite number ≥ 0"):
        load_design(path)


def test_an_excitation_longer_than_a_day_is_refused_before_it_is_sampled():
    from scaralab.io import scenario_from_dict

    spec = {"kind": "fourier", "base_hz": 1e-9, "q0": [0, 0, 0, 0.1], "a": [[0.1, -0.1]] * 4, "b": [[0.02, -0.01]] * 4}
    with pytest.raises(ParameterError, match=r"trajectory\.base_hz = 1e-09 Hz with periods = 1: the excitation would"):
        scenario_from_dict({"robot": {"preset": "paper"}, "trajectory": spec})
