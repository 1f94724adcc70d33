"""The reproduction report's statements about its inputs are read from them (scaralab.report.facts): run on the
paper robot and on a robot that differs in the encoders, the friction model and the delay, the text says what each
had, and the drive-data table lists each robot's values with their source."""

from __future__ import annotations

import math

import numpy as np
import pytest

import scaralab
from scaralab.control import Table2Reading
from scaralab.experiments.paper import ReproductionSpec, reproduce
from scaralab.model.presets import PAPER_ROBOT_ASSUMPTIONS
from scaralab.model.records import Robot
from scaralab.report.document import metrics_document
from scaralab.report.facts import drive_rows, facts, is_paper_robot, power_of_ten
from scaralab.report.reproduction import report_blocks
from scaralab.viz import page

JOINT = ("shoulder", "elbow", "wrist")

#: the smallest reproduction that still has every section the facts enter: one reading, one spread, one cut-off
SMALL = dict(readings=(Table2Reading.SERIES,), sensitivity_spreads=(0.1,), filter_cutoffs_hz=(100.0,),
             hinf_candidates=1, equal_robustness=False)  # fmt: skip


def _other_robot() -> Robot:
    """The paper robot with 2·10⁶-count rotary encoders, the smoothed friction map, another elbow motor and its
    own name."""
    data = scaralab.paper_robot(friction="smoothed").to_dict()
    data["name"] = "other-arm"
    for axis in ("shoulder", "elbow", "wrist"):
        data["drives"][axis]["encoder"]["counts"] = 2_000_000
    data["drives"]["elbow"]["motor"].update(torque_constant=0.9, back_emf=0.9)
    return Robot.from_dict(data)


@pytest.fixture(scope="module")
def reports(quick_reproduction):
    paper = quick_reproduction  # reproduce(paper_robot(), quick=True), once per worker (conftest.py)
    other = reproduce(
        _other_robot(),
        ReproductionSpec.quick(
            delay_samples=2, acceleration_filter_hz=50.0, model_spread=0.2, torque_constant_error=-0.08, **SMALL
        ),
    )
    return {name: (rep, page.to_markdown(report_blocks(rep))) for name, rep in (("paper", paper), ("other", other))}


def test_power_of_ten():
    assert [power_of_ten(v) for v in (4e6, 1e7, 2500.0, 2.5e4, 3e6)] == ["4·10⁶", "10⁷", "2500", "2.5·10⁴", "3·10⁶"]


def test_the_paper_robots_report_states_its_inputs(reports):
    rep, md = reports["paper"]
    fx = facts(rep)
    assert fx.paper_robot and is_paper_robot(rep.robot)
    assert "4·10⁶-count encoders (1.571 µrad a count)" in md
    assert "simulated windings with 16 kHz current PI loops" in md
    assert "one servo sample of computation delay" in md
    assert "the LuGre model, which sticks at rest" in md
    rows = {r[0]: r for r in drive_rows(rep.robot)}
    assert rows["torque constant K_t [N·m/A (N/A)]"][1:5] == ("3", "0.8", "0.15", "100")
    assert rows["torque constant K_t [N·m/A (N/A)]"][5] == PAPER_ROBOT_ASSUMPTIONS["drives.*.motor.torque_constant"]
    assert rows["encoder [counts/rev (counts/m)]"][1:5] == ("4·10⁶", "4·10⁶", "4·10⁶", "10⁷")
    assert rows["friction model"][1:5] == ("lugre",) * 4 and "bristle stiffness σ0 [N·m/rad (N/m)]" in rows
    assert rows["Coulomb friction [N·m (N)]"][5] == "as above"  # the friction assumption once, on its first row
    assert rows["viscous friction [N·m·s/rad (N·s/m)]"][5] == PAPER_ROBOT_ASSUMPTIONS["drives.*.friction"]
    assert "3·10⁶" in md  # Z's bristle stiffness, in the drive table of the page


def test_another_robots_report_states_its_own_inputs(reports):
    rep, md = reports["other"]
    assert not facts(rep).paper_robot
    assert "2·10⁶-count encoders (3.142 µrad a count)" in md
    assert "two servo samples of computation delay" in md and "two servo samples of delay" in md
    # the filter and the mismatch are the spec's, wherever the text states them
    assert "low-passed at 50 Hz" in md and "U(1 ± 0.2)" in md and "torque constants -8%" in md
    assert "bounded there by the 50 Hz feedforward filter" in md and "±20 % spread and the -8% torque-constant" in md
    for stale in ("at 100 Hz (the paper's filter)", "U(1 ± 0.1)", "±10 % spread", "-5%"):
        assert stale not in md, stale
    assert "the smoothed tanh map" in md and "LuGre" not in md.split("## Conditions")[1].split("##")[0]
    for stale in ("4·10⁶-count", "1.571 µrad", "one servo sample"):  # the paper robot's facts, nowhere
        assert stale not in md, stale
    rows = {r[0]: r for r in drive_rows(rep.robot)}
    assert rows["torque constant K_t [N·m/A (N/A)]"][1:5] == ("3", "0.9", "0.15", "100")
    assert all(r[5] == "the robot file (other-arm)" for r in rows.values())
    assert "bristle stiffness σ0 [N·m/rad (N/m)]" not in rows  # no LuGre axis: no bristle rows
    doc = metrics_document(rep)
    assert doc["drive_data"][0] == {"quantity": "torque constant K_t [N·m/A (N/A)]", "shoulder": "3", "elbow": "0.9",
                                    "wrist": "0.15", "z": "100", "source": "the robot file (other-arm)"}  # fmt: skip
    assert doc["conditions"]["realistic"]["current_loop"] == "simulated windings with 16 kHz current PI loops"


def test_the_summary_opens_with_the_headline_table_against_the_paper(reports):
    from scaralab.experiments.paper import Feedforward
    from scaralab.report.reproduction import format_ratio

    rep, md = reports["paper"]
    summary = md.split("## Summary")[1].split("\n## ")[0]
    assert summary.index("| move | axis | paper |") < summary.index("Peak following-error ratio")  # first
    table = summary.split("Peak following-error ratio")[0]  # the headline table, not the later ones
    rows = {tuple(c.strip() for c in line.strip("|").split("|"))[:2]: [c.strip() for c in line.strip("|").split("|")]
            for line in table.split("\n") if line.startswith("| shoulder_0_180 |")
            or line.startswith("| folded_to_extended |")}  # fmt: skip
    assert len(rows) == 6
    for (move, axis), cells in rows.items():
        with_ff = rep.ratios(move)["decoupled_feedforward"][axis]
        drawn = rep.ratios(move, feedforward=Feedforward.NONE)["decoupled_feedforward"][axis]
        assert cells[3] == format_ratio(with_ff) and cells[4] == format_ratio(drawn)
        if move == "shoulder_0_180":
            lo, hi = {"elbow": (16.0, 25.0)}.get(axis, (4.0, 8.0))  # the paper's ≈ 20× within ×1.25 either way
        else:
            lo, hi = 4.0, 20.0
        assert cells[5] == ("inside" if lo <= with_ff <= hi else f"{'below' if with_ff < lo else 'above'} "
                            f"({lo:.3g}–{hi:.3g}×)")  # fmt: skip
        ind = rep.run(move, "independent").metrics.axes[axis]
        assert cells[6].split(" / ")[0] == f"{ind.peak_error_counts:.3g}"
    paper_peak = rows[("folded_to_extended", "shoulder")][2]
    dec = rep.run("folded_to_extended", "decoupled_feedforward").metrics.axes["shoulder"].peak_error_rad
    assert paper_peak.startswith("decoupled peak 100 mrad, here") and f"{dec * 1e3:.3g} mrad" in paper_peak
    assert rows[("shoulder_0_180", "elbow")][2] == "≈ 20×"


def test_numbers_a_reader_trusts():
    from scaralab.report.reproduction import _settle, format_ratio

    assert [format_ratio(x) for x in (5538.2, 999.5, 12.345, 0.0512, 2e4, float("inf"), float("nan"))] == [
        "5540×", "1000×", "12.3×", "0.0512×", "> 10⁴", "> 10⁴", "—"]  # fmt: skip
    assert _settle(0.0) == "in position at the move's end" and _settle(0.2615) == "0.262 s"
    assert _settle(float("nan")) == "not within the run"


def test_one_unit_per_quantity_in_the_design_tables(reports):
    """Bandwidths in Hz and gain margins in dB in the H∞ and computed-torque tables, as in the loop tables."""

    rep, md = reports["paper"]
    assert "target bandwidth [rad/s]" not in md and "GM [-]" not in md and "cascade bandwidth [rad/s]" not in md
    header = "| axis | target bandwidth [Hz] | achieved [Hz] |"
    line = [ln for ln in md.split("\n") if ln.startswith("| shoulder |") and md.index(header) < md.index(ln)][0]
    cells = [c.strip() for c in line.strip("|").split("|")]
    d = rep.hinf_design["shoulder"]
    assert float(cells[1]) == pytest.approx(d["target_bandwidth_hz"], rel=5e-3)
    assert float(cells[7]) == pytest.approx(d["gain_margin_db"], rel=5e-3)
    # metrics.json carries the same units: no bandwidth in rad/s, no gain margin as a factor
    doc = metrics_document(rep)
    assert not any(k.endswith("bandwidth_rad_s") or k == "margin_gain_margin" for a in doc["hinf_design"].values()
                   for k in a)  # fmt: skip
    ct = doc["experiments"]["shoulder_0_180"]["computed_torque_design"]["shoulder"]
    assert set(ct) == {"cascade_bandwidth_hz", "natural_frequency_hz", "damping", "integral_per_s3"}
    assert "| experiment | axis | cascade bandwidth [Hz] | computed-torque ωn/2π [Hz] |" in md


def test_study_tables_and_appendices_are_folded(reports):
    """The page reads in a few screens: the study tables and the appendices sit in <details> blocks, in the HTML
    and in the Markdown, with their contents rendered inside."""
    fold = page.Fold("the tables", (page.Para("inside"), page.Table(("a", "b"), (("1", "2"),), "cap")))
    html = page.to_html([page.Para("before"), fold], {}, title="t")
    i = html.index('<details class="fold"><summary>the tables</summary>')
    assert i < html.index("<p>inside</p>") < html.index("<table><caption>cap</caption>") < html.index("</details>")
    md = page.to_markdown([fold])
    assert md.startswith("<details><summary>the tables</summary>\n\ninside\n\n*cap*") and md.rstrip().endswith(
        "</details>")  # fmt: skip
    _, report = reports["paper"]
    for summary, inside in (("Every case of the robustness study (table)", "| experiment | disturbance |"),
                            ("Each reading of the unstated Table 2 units (text and table)", "Table 2 prints P, I, D"),
                            ("One realistic condition at a time (table)", "only friction")):  # fmt: skip
        start = report.index(f"<details><summary>{summary}</summary>")
        assert start < report.index(inside, start) < report.index("</details>", start), summary


def test_an_empty_note_column_is_left_out():
    from scaralab.viz.page import without_empty_notes as _without_empty_notes

    empty = page.Table(("cut-off", "shoulder", "note"), (("5 Hz", "2×", ""), ("off", "3×", "")), "cap")
    assert _without_empty_notes(empty) == page.Table(("cut-off", "shoulder"), (("5 Hz", "2×"), ("off", "3×")), "cap")
    kept = page.Table(("cut-off", "shoulder", "note"), (("5 Hz", "2×", "diverged"), ("off", "3×", "")), "cap")
    assert _without_empty_notes(kept) is kept


def test_figures_inside_folds_get_their_captions_and_empty_folds_go():
    """A figure folded away (the attribution's, the ideal runs', the coupling) is drawn and captioned like any
    other; a fold left empty because its figure has no data is dropped, not printed as an empty <details>."""
    from scaralab.report.reproduction import _with_captions

    figs = {"a": (None, "caption of a")}
    a, b = page.FigureRef("a", ""), page.FigureRef("b", "")
    blocks = [page.Fold("has a", (a, page.Para("p"))), page.Fold("only b", (b,)), b, a]
    got = _with_captions(blocks, figs)
    assert got == [page.Fold("has a", (page.FigureRef("a", "caption of a"), page.Para("p"))),
                   page.FigureRef("a", "caption of a")]  # fmt: skip


def test_table2_margins_are_said_only_of_stable_loops():
    """The equal-robustness paragraph gives Table 2's worst margins over the plants whose closed loop is stable,
    and says how many are unstable (on a robot whose Table 2 loop the linearisation finds unstable, a negative
    phase margin would describe no loop)."""
    from scaralab.report.reproduction import table2_margins_phrase

    stable = {a: {"gm_db": 0.061, "pm_deg": 0.44, "ms": 42.3, "unstable_plants": 0, "plants": 4} for a in JOINT}
    assert table2_margins_phrase(stable, 4).startswith("whose worst loop-at-a-time margins over 4 plants")
    some = {a: {**v, "unstable_plants": 1} for a, v in stable.items()}
    assert "unstable at 1 of the 4 plants" in table2_margins_phrase(some, 4)
    every = {a: {"gm_db": float("nan"), "pm_deg": float("nan"), "ms": float("nan"), "unstable_plants": 4}
             for a in JOINT}  # fmt: skip
    text = table2_margins_phrase(every, 4)
    assert "unstable at every one of the 4 plants" in text and "GM" not in text


def test_table2_worst_margins_skip_the_unstable_plants():
    """equal_robustness' Table 2 margins, on a robot whose Table 2 loop is unstable at some plants
    (examples/robots/compact.toml: shorter links, lighter elbow and wrist loads): the count of unstable plants, and
    margins only where a plant's loop is stable (recomputed here plant by plant)."""
    import dataclasses
    from pathlib import Path

    from scaralab.experiments import equal_robustness as er
    from scaralab.io.robot_file import load_robot
    from scaralab.tuning import LoopSet, TuningSpec, plant_set
    from scaralab.tuning.plants import PlantSet, scenario_parts
    from scaralab.tuning.tuner import conditions_for

    robot = load_robot(Path(__file__).resolve().parents[1] / "examples" / "robots" / "compact.toml")
    rep_spec = ReproductionSpec.quick()
    spec = TuningSpec(plants=PlantSet(elbow_deg=(0.0, 90.0, 150.0), wrist_deg=(0.0,), payloads_kg=(0.0,)))
    _, _, seed_sc = er._setting(robot, rep_spec, spec)
    sc = dataclasses.replace(seed_sc, servo=er.table2_servo(rep_spec))
    got = er._set_margins(sc, spec)
    servo, rob, nominal, cond = scenario_parts(sc)
    cond_t, delay = conditions_for(spec, cond)
    m = LoopSet(servo, nominal, plant_set(rob, spec.plants), cond_t, delay).evaluate(servo)
    st = np.asarray(m.stable, bool)
    assert not st.all()  # the case this test is for
    for j, a in enumerate(JOINT):
        assert got[a]["unstable_plants"] == int((~st).sum()) and got[a]["plants"] == 3
        if st.any():
            assert got[a]["gm_db"] == pytest.approx(float(np.nanmin(m.gm_db[st, j])))
        else:
            assert math.isnan(got[a]["gm_db"])


def test_the_loop_analysis_never_calls_an_unstable_loop_the_weakest_stable_one():
    """On a robot whose Table 2 loop is unstable at the extended pose (examples/robots/compact.toml: the summary
    says "unstable (friction-held)"), the loop-analysis paragraph says so before it names the weakest stable loop."""
    from types import SimpleNamespace

    from scaralab.report.reproduction import _weakest_sentence

    def la(stable, held=False):
        rows = [{"axis": a, "stable": stable, "friction_held": held, "gain_margin_db": 7.0, "phase_margin_deg": 40.0}
                for a in (*JOINT, "z")]  # fmt: skip
        return SimpleNamespace(stable=stable, table=lambda: rows)

    rep = SimpleNamespace(loops={"independent": {"folded": la(True), "extended": la(False, held=True)}})
    text = _weakest_sentence(rep, "independent", "The independent cascade", "folded", "shoulder", 7.26, 46.7)
    assert text.startswith("The independent cascade's linearised closed loop is unstable at the extended pose (held "
                           "there only by friction in the simulation).")  # fmt: skip
    assert "Of its stable loops the weakest is the shoulder at the folded pose: gain margin 7.26 dB" in text
    fine = SimpleNamespace(loops={"independent": {"folded": la(True), "extended": la(True)}})
    assert _weakest_sentence(fine, "independent", "The independent cascade", "extended", "elbow", 0.0525, 0.392) == (
        "The independent cascade's weakest loop is the elbow at the extended pose: gain margin 0.0525 dB, phase "
        "margin 0.392°. "
    )
