"""A saved run exported to Parquet and CSV and read back, and the ``plot`` and ``export result`` commands."""

from __future__ import annotations

import csv
import itertools

import numpy as np
import pytest
from typer.testing import CliRunner

import scaralab
from scaralab.cli.app import app
from scaralab.control.servo import ServoConfig
from scaralab.model.presets import paper_robot
from scaralab.sim import AxisSafety, Conditions, Safety, Scenario, simulate
from scaralab.sim.result import SAFETY_SERIES, SERIES
from scaralab.trajectory import joint_move

runner = CliRunner()
ROBOT = paper_robot()


def _run(safety=None):
    traj = joint_move(ROBOT, [0.0, 0.5, 0.0, 0.1], [0.4, 0.2, 0.1, 0.12])
    sc = Scenario(
        robot=ROBOT,
        trajectory=traj,
        servo=ServoConfig(ideal_current_loop=True),
        conditions=Conditions(friction=False, ideal_sensors=True),
        safety=safety,
        name="export-test",
    )
    return simulate(sc)


@pytest.fixture(scope="module")
def plain():
    return _run()


@pytest.fixture(scope="module")
def braked():
    return _run(Safety(quick_stop_time=0.1, z=AxisSafety(brake=True)))


def _same(a, b):
    for name in SERIES:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in SAFETY_SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.events == b.events
    assert a.metadata == b.metadata


@pytest.mark.parametrize("which", ["plain", "braked"])
def test_parquet_round_trip_keeps_every_bit_the_events_and_the_metadata(which, plain, braked, tmp_path):
    res = plain if which == "plain" else braked
    path = res.to_parquet(tmp_path / "run.parquet")
    _same(scaralab.load_result(path), res)
    assert not list(tmp_path.glob("*.part"))
    if which == "braked":
        assert any(e.kind == "brake_engaged" for e in res.events)


def test_csv_holds_every_series_to_the_last_bit(braked, tmp_path):
    path = braked.to_csv(tmp_path / "run.csv")
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    cols = braked.columns()
    assert header == list(cols)
    assert header[:3] == ["t", "q_ref.shoulder", "q_ref.elbow"] and "drive_state.z" in header
    assert body.shape == (braked.t.size, len(header))
    for k, name in enumerate(header):
        np.testing.assert_array_equal(body[:, k], cols[name], err_msg=name)


def test_export_result_command_writes_parquet_and_csv(plain, tmp_path):
    src = plain.save(tmp_path / "result.npz")
    res = runner.invoke(app, ["export", "result", str(src), "--out", str(tmp_path / "out" / "run.parquet")])
    assert res.exit_code == 0, res.output
    _same(scaralab.load_result(tmp_path / "out" / "run.parquet"), scaralab.load_result(src))
    res = runner.invoke(app, ["export", "result", str(src), "--out", str(tmp_path / "run.csv")])
    assert res.exit_code == 0 and (tmp_path / "run.csv").stat().st_size > 0
    assert "columns" in res.output


@pytest.mark.parametrize(
    "args, words",
    [
        (["--out", "run.txt"], "must name a .parquet or .csv file"),
        ([], "Missing option '--out'"),  # required: `--help` marks it so
    ],
)
def test_export_result_refuses_a_bad_output_naming_it(plain, tmp_path, args, words):
    src = plain.save(tmp_path / "result.npz")
    res = runner.invoke(
        app, ["export", "result", str(src), *[str(tmp_path / a) if a.endswith(".txt") else a for a in args]]
    )
    assert res.exit_code == 2 and words in res.output and "Traceback" not in res.output


@pytest.mark.parametrize(
    "command, first",
    [
        ("result", "run.npz"),
        ("urdf", "paper"),
        ("mjcf", "paper"),
        ("c", "examples/scenarios/shoulder_180_independent.toml"),
    ],
)
def test_every_export_marks_its_required_out_so_in_help(command, first):
    """`--help` says what the command needs: each export refuses to run without --out, and its help marks it
    [required] (before issue 23 the help of result, urdf and mjcf showed it as optional)."""
    shown = runner.invoke(app, ["export", command, "--help"])
    assert shown.exit_code == 0
    rows = shown.output.splitlines()
    k = next(i for i, row in enumerate(rows) if "--out" in row)
    entry = [rows[k], *(row for row in itertools.takewhile(lambda r: r.startswith("    "), rows[k + 1 :]))]
    assert "[required]" in " ".join(entry), entry
    res = runner.invoke(app, ["export", command, first])
    assert res.exit_code == 2 and "Missing option '--out'" in res.output


def test_export_result_refuses_a_file_that_is_not_a_result(tmp_path):
    bad = tmp_path / "notes.parquet"
    bad.write_bytes(b"not parquet at all")
    res = runner.invoke(app, ["export", "result", str(bad), "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "notes.parquet" in res.output and "not a readable scaralab result" in res.output


def test_plot_command_draws_the_standard_figures(braked, tmp_path):
    src = braked.to_parquet(tmp_path / "braked.parquet")
    res = runner.invoke(app, ["plot", str(src), "--out", str(tmp_path / "figs")])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    expected = [f"braked_{s}.{ext}" for s in ("currents", "errors", "torques") for ext in ("png", "svg")]
    assert names == sorted(expected)
    assert all((tmp_path / "figs" / n).stat().st_size > 1000 for n in names)
    res = runner.invoke(app, ["plot", str(tmp_path / "missing.npz")])
    assert res.exit_code == 2 and "missing.npz: no such file" in res.output


def test_plot_drive_signals_refuses_an_unknown_signal(plain):
    from scaralab.viz import plot_drive_signals

    with pytest.raises(ValueError, match="signal = 'voltage'"):
        plot_drive_signals(plain, signal="voltage")
    fig = plot_drive_signals(plain, signal="torque", axes=("z",))
    assert len(fig.axes) == 1 and fig.axes[0].get_ylabel() == "z torque [N]"


def test_new_robot_writes_a_commented_template_that_loads_as_the_paper_robot(tmp_path):
    from scaralab.io import load_robot
    from scaralab.model.records import replace

    out = tmp_path / "mine.toml"
    res = runner.invoke(app, ["new", "robot", "my arm", "--out", str(out)])
    assert res.exit_code == 0, res.output
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# A scaralab robot file") and "torque_constant = 3.0  # K_t [N·m/A; N/A on z]" in text
    assert load_robot(out) == replace(ROBOT, name="my arm")
    # an existing file is kept unless --force; a bad name or suffix is refused naming it
    again = runner.invoke(app, ["new", "robot", "other", "--out", str(out)])
    assert again.exit_code == 2 and "exists (--force overwrites it)" in again.output
    assert load_robot(out).name == "my arm"
    assert runner.invoke(app, ["new", "robot", "other", "--out", str(out), "--force"]).exit_code == 0
    assert load_robot(out).name == "other"
    bad = runner.invoke(app, ["new", "robot", " padded", "--out", str(tmp_path / "x.toml")])
    assert bad.exit_code == 2 and "must not start or end with white space" in bad.output
    yaml = runner.invoke(app, ["new", "robot", "y", "--out", str(tmp_path / "x.yaml")])
    assert yaml.exit_code == 2 and "must be a .toml file" in yaml.output
