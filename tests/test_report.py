"""``scaralab reproduce`` end to end (quick), and what it writes: the report pages, the figures, metrics.json and
metrics.csv against the saved runs, the atomic writes and the refusals before any run."""

from __future__ import annotations

import base64
import csv
import io
import json
import math
import re
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from typer.testing import CliRunner

import scaralab
from scaralab._files import atomic_write_bytes
from scaralab.analysis import AXIS_METRIC_FIELDS, axis_metric_name, run_metrics
from scaralab.cli.app import app
from scaralab.experiments import Feedforward, reproduce
from scaralab.model.records import JOINT_NAMES
from scaralab.viz import page

runner = CliRunner()


@pytest.fixture(scope="module")
def out(tmp_path_factory, quick_reproduction) -> tuple[Path, str]:
    """``scaralab reproduce --quick --out FOLDER``: the command's options turn into the reproduction that
    test_experiments.py checks (asserted here: the paper robot, the quick spec, the run's tuning cache), and that
    reproduction, built once per worker (conftest.py), is what the command writes and prints."""
    import scaralab.experiments as experiments

    calls = []

    def same_reproduction(robot, spec, *, quick, progress, tuning_cache):
        calls.append(spec)
        assert robot.to_dict() == scaralab.paper_robot().to_dict()
        assert spec == experiments.ReproductionSpec.quick() and quick is True and tuning_cache is True
        progress(1, 1, "the shared quick reproduction")
        return quick_reproduction

    folder = tmp_path_factory.mktemp("reproduction")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(experiments, "reproduce", same_reproduction)
        result = runner.invoke(app, ["reproduce", "--quick", "--out", str(folder)])
    assert result.exit_code == 0, result.output
    assert len(calls) == 1
    return folder, result.output


def test_the_report_lists_the_runs_events_exactly_when_there_are_any(out):
    folder, _ = out
    kinds = []
    for path in sorted((folder / "runs").rglob("*.npz")):
        res = scaralab.load_result(path)
        assert res.metadata["safety"] is None and res.drive_state is None
        kinds += [e.kind for e in res.events]
    assert set(kinds) <= {"current_limit"}  # no safety functions: only the servo's notes
    md = (folder / "report.md").read_text()
    assert ("## Drive events" in md) == bool(kinds)
    if kinds:
        assert f"{len(kinds)} events in the kept runs" in md and "none configured" in md


def test_the_drive_events_section_names_the_safety_functions_and_their_actions():
    from types import SimpleNamespace

    from scaralab.report.reproduction import _event_blocks
    from scaralab.sim import AxisSafety, Event, Safety

    safety = Safety(z=AxisSafety(brake=True))
    events = (
        Event("current_limit", 0.1, "elbow", 30.0, "current command reached its limit ±30 A (3 samples in all)"),
        Event("sto", 0.5, "z", 0.0, "safe torque off at 0 m/s: torque removed, the axis coasts"),
    )
    run = SimpleNamespace(experiment="shoulder_0_180", key="realistic_velocity_independent")
    run.result = SimpleNamespace(events=events)
    blocks = _event_blocks(SimpleNamespace(runs=[run], spec=SimpleNamespace(safety=safety)))
    heading, para, table = blocks
    assert heading.text == "Drive events"
    assert "2 events in the kept runs" in para.text and "1 of the events are their actions" in para.text
    assert [row[3] for row in table.rows] == ["current_limit", "sto"]
    assert _event_blocks(SimpleNamespace(runs=[], spec=SimpleNamespace(safety=None))) == []


def test_reproduce_applies_the_safety_functions_to_every_run():
    """Every run the reproduction plans — its main runs and every study's — gets the spec's safety functions."""
    from scaralab.control import ComputedTorqueGains, OuterLoops
    from scaralab.experiments import default_studies
    from scaralab.experiments.paper import ReproductionSpec, Setup, _main_jobs, paper_moves
    from scaralab.model import paper_robot
    from scaralab.sim import AxisSafety, Safety

    robot = paper_robot()
    safety = Safety(z=AxisSafety(brake=True))
    moves = paper_moves(robot, settle_time=0.2)

    def scenarios(spec):
        setup = Setup(robot, spec, moves, ComputedTorqueGains(), OuterLoops())
        return [j.scenario for j in _main_jobs(setup)] + [j.scenario for s in default_studies() for j in s.jobs(setup)]

    with_safety = scenarios(ReproductionSpec.quick(safety=safety))
    assert with_safety and all(sc.safety == safety for sc in with_safety)
    plain = scenarios(ReproductionSpec.quick())
    assert len(plain) == len(with_safety) and all(sc.safety is None for sc in plain)


def test_reproduce_refuses_a_safety_file_without_a_safety_table(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[safety.z]\nbrake_torque = 10.0\n", encoding="utf-8")
    result = runner.invoke(app, ["reproduce", "--quick", "--out", str(tmp_path / "o"), "--safety", str(bad)])
    assert result.exit_code == 2
    assert "bad.toml" in result.output and "safety.z" in result.output and "brake = true" in result.output
    empty = tmp_path / "empty.toml"
    empty.write_text("name = 'x'\n", encoding="utf-8")
    result = runner.invoke(app, ["reproduce", "--quick", "--out", str(tmp_path / "o"), "--safety", str(empty)])
    assert result.exit_code == 2 and "[safety] table" in result.output
    assert not (tmp_path / "o").exists()


def test_reproduce_writes_every_promised_file(out):
    folder, output = out
    for name in ("report.html", "report.md", "metrics.json", "metrics.csv", "config.json"):
        assert (folder / name).stat().st_size > 0, name
    runs = sorted((folder / "runs").rglob("*.npz"))
    # 2 moves × (realistic: 2 cascades and the observer × 2 settings + 2 computed torques; ideal: 5)
    assert len(runs) == 26
    assert sorted(p.name for p in (folder / "figures").glob("*.png")) == sorted(
        p.with_suffix(".png").name for p in (folder / "figures").glob("*.svg")
    )
    assert not list(folder.rglob("*.part"))  # no temporary file left behind
    assert "report:" in output and "report.html" in output
    assert "decoupled_feedforward" in output and "shoulder_0_180" in output and "4–20×" in output


def test_every_embedded_image_decodes(out):
    folder, _ = out
    html = (folder / "report.html").read_text()
    uris = re.findall(r'src="data:image/png;base64,([^"]+)"', html)
    assert len(uris) >= 10
    for data in uris:
        img = mpimg.imread(io.BytesIO(base64.b64decode(data)), format="png")
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    assert "http://" not in html.replace("http://www.w3.org", "") and "https://" not in html  # opens offline


def test_markdown_figures_exist_beside_the_report(out):
    folder, _ = out
    md = (folder / "report.md").read_text()
    refs = re.findall(r"\]\((figures/[^)]+)\)", md)
    assert refs and all((folder / r).is_file() for r in refs)
    for svg in (folder / "figures").glob("*.svg"):
        assert svg.read_text().lstrip().startswith("<?xml")


def _run_entries(doc):
    for exp, e in doc["experiments"].items():
        blocks = [("realistic", e["settings"][ff.value]) for ff in Feedforward] + [("ideal", e["ideal"])]
        for _, block in blocks:
            for ctrl, entry in block["controllers"].items():
                yield exp, ctrl, entry


def test_metrics_json_equals_metrics_recomputed_from_the_saved_runs(out):
    folder, _ = out
    doc = json.loads((folder / "metrics.json").read_text())
    robot = scaralab.paper_robot()
    spec = doc["spec"]
    seen = set()
    for exp, ctrl, entry in _run_entries(doc):
        res = scaralab.load_result(folder / entry["run"])
        m = run_metrics(res, robot, settle_counts=spec["settle_counts"], settle_hold=spec["settle_hold"]).as_dict()
        assert {a: {axis_metric_name(k, a): v for k, v in f.items()} for a, f in m["axes"].items()} == entry["axes"]
        assert m["tool_peak_error_um"] == entry["tool_peak_error_um"]
        peak = np.abs(res.error).max(axis=0)
        for j, a in enumerate(JOINT_NAMES):
            assert entry["axes"][a]["peak_error_m" if a == "z" else "peak_error_rad"] == peak[j]
        seen.add(entry["run"])
    assert len(seen) == 26


def test_metrics_json_layout_and_fair_ratios(out):
    folder, _ = out
    doc = json.loads((folder / "metrics.json").read_text())
    assert {"experiments", "attribution", "conditions", "versions", "studies"} <= set(doc)
    assert list(doc["studies"]) == ["model_error", "filter", "conditions", "robust", "cycle_time", "units"]
    # the prismatic axis' metrics are named in its units (m, N), a rotary axis' in rad and N·m
    z = doc["experiments"]["shoulder_0_180"]["controllers"]["independent"]["axes"]["z"]
    assert {"peak_error_m", "end_error_m", "peak_force_n", "rms_force_n"} <= set(z) and "peak_error_rad" not in z
    # a ratio beyond 10⁴ (an error at numerical zero) is written as "> 1e4", the rule of every output
    every = [v for e in doc["experiments"].values() for blk in (e, e["ideal"], *e["settings"].values())
             for r in blk["ratios"].values() for v in r.values()]  # fmt: skip
    assert all(v is None or v == "> 1e4" or (isinstance(v, float) and v <= 1e4) for v in every)
    for name in ("shoulder_0_180", "folded_to_extended"):
        e = doc["experiments"][name]
        assert set(e["controllers"]) >= {"independent", "decoupled_feedforward", "computed_torque"}
        for c, entry in e["controllers"].items():
            assert set(entry["axes"]) == set(JOINT_NAMES)
            assert {"peak_error_rad", "rms_error_rad", "end_error_rad", "settling_time_s", "peak_torque_nm"} <= set(
                entry["axes"]["elbow"]
            )
        # headline ratios: independent and decoupled under the same (velocity) feedforward setting
        assert (
            e["controllers"]["independent"]["feedforward"] == e["controllers"]["decoupled_feedforward"]["feedforward"]
        )
        ind = e["controllers"]["independent"]["axes"]
        for c, ratios in e["ratios"].items():
            for a in ("shoulder", "elbow", "wrist"):
                expected = ind[a]["peak_error_rad"] / e["controllers"][c]["axes"][a]["peak_error_rad"]
                assert ratios[a] == ("> 1e4" if expected > 1e4 else pytest.approx(expected, rel=1e-12))
                if c == "decoupled_feedforward":
                    assert ratios[a] > 1.0
        att = doc["attribution"][name]
        for a in ("shoulder", "elbow", "wrist"):
            both = att["both"][a]
            assert both == pytest.approx(
                att["velocity_feedforward_alone"][a] * att["decoupling_given_velocity_feedforward"][a], rel=1e-12
            )
    assert doc["versions"]["scaralab"] == scaralab.__version__
    assert doc["conditions"]["realistic"]["delay_samples"] == 1


def test_metrics_csv_matches_metrics_json(out):
    folder, _ = out
    doc = json.loads((folder / "metrics.json").read_text())
    rows = list(csv.DictReader((folder / "metrics.csv").open()))
    assert len(rows) == 26 * 4
    by_run = {(r["run"], r["axis"]): r for r in rows}
    for _, _, entry in _run_entries(doc):
        for a in JOINT_NAMES:
            row = by_run[(entry["run"], a)]
            assert (row["position_unit"], row["effort_unit"]) == (("m", "N") if a == "z" else ("rad", "N·m"))
            for f in AXIS_METRIC_FIELDS:
                v = entry["axes"][a][axis_metric_name(f, a)]
                if v is None:
                    assert math.isnan(float(row[f])) or math.isinf(float(row[f]))
                else:
                    assert float(row[f]) == pytest.approx(v, rel=1e-15, abs=0)


def test_report_states_conditions_and_the_paper_values(out):
    folder, _ = out
    md = (folder / "report.md").read_text()
    for text in (
        "Realistic (default)",
        "4·10⁶-count encoders",
        "computation delay",
        "U(1 ± 0.1)",
        "Ideal (contrast)",
        "4–20×",
        "Appendix A: the units of Table 2",
        "Figs. 11–13",
        "Figs. 15–17",
        "QUICK run",
    ):
        assert text in md, text


def test_compare_reads_the_saved_runs(out, tmp_path):
    folder, _ = out
    a = folder / "runs" / "shoulder_0_180" / "realistic_velocity_independent.npz"
    b = folder / "runs" / "shoulder_0_180" / "realistic_velocity_decoupled_feedforward.npz"
    plot = tmp_path / "cmp.png"
    result = runner.invoke(app, ["compare", str(a), str(b), "--plot", str(plot)])
    assert result.exit_code == 0, result.output
    assert plot.is_file()


def test_reproduce_refuses_an_unwritable_out_before_running(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = runner.invoke(app, ["reproduce", "--quick", "--out", str(blocker)])
    assert result.exit_code == 2
    assert "exists and is not a folder" in result.output
    result = runner.invoke(app, ["reproduce", "--quick", "--out", str(blocker / "sub")])
    assert result.exit_code == 2
    assert "cannot write there" in result.output


def test_reproduce_refuses_a_bad_robot_file(tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text("name = 3\n")
    result = runner.invoke(app, ["reproduce", "--quick", "--robot", str(bad), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "error:" in result.output


def test_atomic_write_keeps_the_old_file_when_a_write_fails(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    target.write_text("old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr("scaralab._files.os.replace", boom)  # the report writes through scaralab._files
    with pytest.raises(OSError):
        atomic_write_bytes(target, b"new")
    assert target.read_text() == "old"
    assert not (tmp_path / "metrics.json.part").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_page_renderers_escape_text():
    blocks = [page.Heading("a < b", 2), page.Para("x & y"), page.Table(("h|1",), (("v|1",),), "cap")]
    html = page.to_html(blocks, {}, title="t")
    assert "a &lt; b" in html and "x &amp; y" in html
    md = page.to_markdown(blocks)
    assert "h\\|1" in md and "v\\|1" in md


def test_code_spans_are_drawn_as_code_in_the_html_and_kept_in_the_markdown():
    """Text that the Markdown output shows as `code` (the command names in the studies' paragraphs) is <code> in the
    HTML page, never a raw backtick; an unpaired backtick, a figure's alt text and a Details block stay verbatim."""
    blocks = [page.Para("run `scaralab plan` then `a < b`; one ` alone"), page.Bullets(("see `docs/x.md`",)),
              page.Table(("h",), (("`--gains tuned`",),), "caption with `code`"),
              page.Details("raw", "keep `this`")]  # fmt: skip
    html_text = page.to_html(blocks, {}, title="t")
    assert "<p>run <code>scaralab plan</code> then <code>a &lt; b</code>; one ` alone</p>" in html_text
    assert "<li>see <code>docs/x.md</code></li>" in html_text and "<td><code>--gains tuned</code></td>" in html_text
    assert "<caption>caption with <code>code</code></caption>" in html_text
    assert "<pre>keep `this`</pre>" in html_text
    fig = page.to_html([page.FigureRef("f", "a `b`")], {"f": b"png"}, title="t")
    assert 'alt="a `b`"' in fig and "<figcaption>a <code>b</code></figcaption>" in fig
    assert "run `scaralab plan` then" in page.to_markdown(blocks)


def test_reproduce_runs_on_a_robot_file():
    robot = scaralab.load_robot(Path(__file__).resolve().parents[1] / "examples" / "robots" / "paper.toml")
    spec = scaralab.experiments.ReproductionSpec.quick(
        sensitivity_spreads=(0.1,), filter_cutoffs_hz=(100.0,), readings=(scaralab.control.Table2Reading.SERIES,),
        hinf_candidates=1,  # the robot file is what is tested here, not the H∞ matching (test_experiments.py)
        equal_robustness=False,  # nor the comparison at equal robustness
    )  # fmt: skip
    rep = reproduce(robot, spec)
    assert all(rep.ratios(e)["decoupled_feedforward"][a] > 1 for e in ("shoulder_0_180",) for a in JOINT_NAMES[:3])


def test_reproduce_rejects_a_bad_settling_window(tmp_path):
    result = runner.invoke(app, ["reproduce", "--quick", "--settle-counts", "-1", "--out", str(tmp_path / "o")])
    assert result.exit_code == 2
    assert "settle_counts = -1.0 counts: must be > 0" in result.output
