"""``scaralab compare`` and ``scaralab.analysis.compare_runs`` on short saved runs."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from typer.testing import CliRunner

import scaralab
from scaralab.analysis import compare_runs, run_metrics
from scaralab.analysis.compare import ResultFileError
from scaralab.cli.app import app

SCENARIOS = Path(__file__).resolve().parents[1] / "examples" / "scenarios"
runner = CliRunner()
WIDE = {"COLUMNS": "250"}  # rich's table would shorten the labels on an 80-column terminal


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    """Two short saved runs of the paper's shoulder move: independent and decoupled feedforward."""
    folder = tmp_path_factory.mktemp("runs")
    out = {}
    for kind in ("independent", "decoupled_feedforward"):
        sc = scaralab.load_scenario(SCENARIOS / f"shoulder_180_{kind}.toml")
        out[kind] = scaralab.simulate(dataclasses.replace(sc, duration=0.3)).save(folder / f"{kind}.npz")
    return out


def invoke(*args: str, **kw):
    return runner.invoke(app, ["compare", *args], env=WIDE, **kw)


def one_line(text: str) -> str:
    return " ".join(text.split())


def test_compare_two_runs_prints_both_and_writes_the_plot(saved, tmp_path):
    plot = tmp_path / "figs" / "cmp.png"
    res = invoke(str(saved["independent"]), str(saved["decoupled_feedforward"]), "--plot", str(plot))
    assert res.exit_code == 0, res.output
    out = res.output
    assert "shoulder-180-independent" in out and "shoulder-180-decoupled_feedforward" in out
    for head in ("peak |e|", "rms e", "counts", "peak at tool [µm]", "end e", "settling", "peak |τ|"):
        assert head in out, head
    assert "mrad" in out and "µm" in out and "N·m" in out
    assert "tool XY error peak" in out and "error ratio" in out
    assert f"saved the error plot to {plot} and {plot.with_suffix('.svg')}" in one_line(out)
    data = plot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(plot)
    assert img.shape[0] > 0 and img.shape[1] > 0
    assert plot.with_suffix(".svg").read_text().lstrip().startswith(("<?xml", "<svg"))


def test_the_table_shows_the_metrics_of_each_run(saved):
    res = invoke(str(saved["independent"]), "--no-plot")
    assert res.exit_code == 0, res.output
    m = run_metrics(scaralab.load_result(saved["independent"]))
    s = m.axes["shoulder"]
    assert f"{s.peak_error_rad * 1e3:.4g} mrad" in res.output
    assert f"{s.peak_error_counts:.4g}" in res.output
    assert f"{s.peak_error_um:.4g}" in res.output
    assert f"{s.peak_torque_nm:.4g} N·m" in res.output
    assert "saved the error plot" not in res.output and "error ratio" not in res.output


def test_default_plot_goes_to_the_current_folder(saved, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = invoke(str(saved["independent"]), str(saved["decoupled_feedforward"]), "--log")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "compare.png").is_file() and (tmp_path / "compare.svg").is_file()
    assert "compare.png" in res.output


def test_no_plot_writes_nothing(saved, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = invoke(str(saved["independent"]), "--no-plot")
    assert res.exit_code == 0, res.output
    assert list(tmp_path.iterdir()) == []


def test_settling_options_reach_the_metrics(saved):
    res = invoke(str(saved["independent"]), "--no-plot", "--settle-counts", "5000", "--settle-hold", "0.002")
    assert res.exit_code == 0, res.output
    assert "±5000 counts, hold 2 ms" in one_line(res.output)


def test_compare_runs_labels_and_metrics(saved, tmp_path):
    copy = tmp_path / "again.npz"
    shutil.copy(saved["independent"], copy)
    cmp = compare_runs([saved["independent"], saved["decoupled_feedforward"], copy], settle_counts=50)
    assert cmp.labels == (
        "shoulder-180-independent (independent)",
        "shoulder-180-decoupled_feedforward",
        "shoulder-180-independent (again)",
    )
    assert cmp.sources[1] == saved["decoupled_feedforward"]
    expected = run_metrics(scaralab.load_result(saved["decoupled_feedforward"]), settle_counts=50)
    assert cmp["shoulder-180-decoupled_feedforward"].as_dict() == expected.as_dict()
    json.dumps(cmp.as_dict(), allow_nan=False)
    r = cmp.ratios()
    assert r["shoulder-180-independent (again)"]["shoulder"] == pytest.approx(1.0)
    # decoupling feedforward cuts the peak shoulder error of this move many times over
    assert r["shoulder-180-decoupled_feedforward"]["shoulder"] > 4
    with pytest.raises(KeyError, match="no run labelled 'x'"):
        cmp["x"]


def test_compare_runs_accepts_results_in_memory(saved):
    res = scaralab.load_result(saved["independent"])
    cmp = compare_runs([res, res])
    assert cmp.labels == ("shoulder-180-independent #1", "shoulder-180-independent #2")
    assert cmp.sources == (None, None)
    bare = dataclasses.replace(res, metadata={})
    with pytest.raises(ValueError, match="robot_record"):
        compare_runs([bare])
    with pytest.raises(ValueError, match="runs is empty"):
        compare_runs([])


def test_library_errors_name_the_file(tmp_path):
    with pytest.raises(ResultFileError, match="no such file"):
        compare_runs([tmp_path / "missing.npz"])
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ResultFileError, match="foreign.npz: not a scaralab result: the arrays t, q_ref"):
        compare_runs([foreign])


def _bad_files(tmp_path: Path, saved) -> dict[str, tuple[Path, str]]:
    text = tmp_path / "notes.txt"
    text.write_text("not a result")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, t=np.zeros(3))
    # a result from before the robot record was stored: readable, but without the robot
    old = tmp_path / "old.npz"
    res = scaralab.load_result(saved["independent"])
    meta = {k: v for k, v in res.metadata.items() if k != "robot_record"}
    dataclasses.replace(res, metadata=meta).save(old)
    return {
        "missing": (tmp_path / "missing.npz", "missing.npz: no such file"),
        "text": (text, "notes.txt: not an .npz or .parquet file"),
        "garbage": (garbage, "garbage.npz: not a NumPy .npz archive"),
        "foreign": (foreign, "foreign.npz: not a scaralab result: the arrays q_ref"),
        "old": (old, "old.npz: not a usable scaralab result: result.metadata has no 'robot_record'"),
        "folder": (tmp_path, "is a folder"),
    }


@pytest.mark.parametrize("case", ["missing", "text", "garbage", "foreign", "old", "folder"])
def test_bad_input_exits_2_with_one_clear_line(case, saved, tmp_path):
    path, text = _bad_files(tmp_path, saved)[case]
    res = invoke(str(saved["independent"]), str(path), "--no-plot")
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: ") and text in lines[0], lines[0]


@pytest.mark.parametrize("opt, value", [("--settle-counts", "-1"), ("--settle-hold", "0"), ("--settle-hold", "nan")])
def test_bad_settling_options_exit_2(opt, value, saved):
    res = invoke(str(saved["independent"]), opt, value, "--no-plot")
    assert res.exit_code == 2
    assert f"error: {opt} = " in res.output and "must be finite and > 0" in res.output


def test_unwritable_plot_exits_2(saved, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    res = invoke(str(saved["independent"]), "--plot", str(blocker / "sub" / "plot.png"))
    assert res.exit_code == 2
    assert "cannot write the plot" in res.output and "Traceback" not in res.output


def test_compare_requires_a_file():
    res = invoke()
    assert res.exit_code == 2
