"""Studies as plug-ins (``scaralab.experiments.studies``): a study written here, in a test module, runs in the
reproduction beside the main runs and enters the report and metrics.json without a line of the package changed;
the one aggregation rule; bad studies refused by name.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import scaralab
from scaralab.analysis import run_metrics
from scaralab.errors import ParameterError
from scaralab.experiments import ReproductionSpec, Study, StudyJob, default_studies, reproduce
from scaralab.experiments.studies import Comparison, Spread, comparison_entry
from scaralab.report import write_reproduction
from scaralab.viz import page, plot_metric_bars

ROBOT = scaralab.paper_robot()
SPEC = ReproductionSpec.quick(equal_robustness=False, settle_time=0.2)


class OtherDraw(Study):
    """A toy study: the decoupled cascade once more per move with another draw of the model mismatch (seed + 7),
    against its main run — how much the decoupled side of the headline moves with the draw."""

    name = "other_draw"
    title = "Another draw of the model mismatch"

    def jobs(self, setup):
        spec = setup.spec
        return [
            StudyJob(
                mv.name,
                setup.scenario(
                    mv,
                    setup.servo("decoupled_feedforward"),
                    setup.realistic,
                    spec.mismatch,
                    spec.seed + 7,
                    f"{mv.name}/other draw",
                ),
            )  # fmt: skip
            for mv in setup.moves
        ]

    def result(self, rep, outcomes):
        return {
            mv.name: Comparison.of(
                rep.run(mv.name, "decoupled_feedforward").metrics,
                outcomes[mv.name],
                labels=("decoupled_feedforward", "decoupled_other_draw"),
                seed=rep.spec.seed + 7,
            )  # fmt: skip
            for mv in rep.moves
        }

    def figures(self, rep, result):
        table = {mv: {a: result[mv].ratio[j] for j, a in enumerate(("shoulder", "elbow", "wrist"))} for mv in result}
        return {"other_draw_ratio": (plot_metric_bars(table, ylabel="main ÷ other draw [-]"), "The toy study.")}

    def blocks(self, rep, result):
        rows = tuple((mv, *(f"{r:.4g}" for r in c.ratio[:3])) for mv, c in result.items())
        return [
            page.Heading(self.title, 2),
            page.FigureRef("other_draw_ratio", ""),
            page.Table(("move", "shoulder", "elbow", "wrist"), rows, "Main run ÷ the other draw, peak error."),
        ]

    def findings(self, rep, result):
        return ["The toy study found its runs."]

    def document(self, result):
        return {mv: comparison_entry(c, value="seed + 7") for mv, c in result.items()}


@pytest.fixture(scope="module")
def toy_rep():
    return reproduce(ROBOT, SPEC, studies=(OtherDraw(),))


def test_a_study_from_outside_the_package_runs_and_is_reported(toy_rep, tmp_path):
    rep = toy_rep
    assert rep.study_names == ("other_draw",)  # only the studies given: none of the defaults
    res = rep.study("other_draw")
    assert rep.runs_simulated == len(rep.runs) + len(rep.moves)
    for mv in rep.moves:
        c = res[mv.name]
        main = rep.run(mv.name, "decoupled_feedforward")
        assert c.baseline is main.metrics and c.failure == ""
        # the study's run is what its scenario gives: rerun it and compare the metrics
        again = scaralab.simulate(
            main.scenario.__class__(**{**main.scenario.__dict__, "seed": rep.spec.seed + 7, "name": "again"})
        )
        m = run_metrics(again, ROBOT, settle_counts=rep.spec.settle_counts, settle_hold=rep.spec.settle_hold)
        assert m.as_dict() == c.other.as_dict()
        assert c.ratio[0] == pytest.approx(
            main.metrics.axes["shoulder"].peak_error_rad / m.axes["shoulder"].peak_error_rad
        )
        assert any(r != 1.0 for r in c.ratio[:3])  # another draw of the mismatch changes the run
    files = write_reproduction(rep, tmp_path / "out")
    md = files.markdown.read_text()
    assert "## Another draw of the model mismatch" in md
    assert "The toy study found its runs." in md  # its findings in "Against the paper"
    assert (files.folder / "figures" / "other_draw_ratio.png").is_file()
    assert "figures/other_draw_ratio.png" in md
    doc = json.loads(files.metrics_json.read_text())
    assert list(doc["studies"]) == ["other_draw"]
    entry = doc["studies"]["other_draw"]["shoulder_0_180"]
    assert entry["value"] == "seed + 7" and entry["ratio"]["shoulder"] == pytest.approx(res["shoulder_0_180"].ratio[0])
    # without the default studies their sections are absent, and the report says which studies it ran
    assert "Sensitivity to model error" not in md and "Appendix A: configuration, versions, files" in md
    assert "every study (other_draw)" in md


def test_the_default_studies_are_the_shipped_ones_in_report_order():
    names = [s.name for s in default_studies()]
    assert names == ["model_error", "filter", "conditions", "robust", "cycle_time", "units"]
    assert [s.placement for s in default_studies()] == ["body"] * 5 + ["appendix"]


class _Keyless(OtherDraw):
    name = "keyless"

    def jobs(self, setup):
        return [StudyJob("same", job.scenario) for job in super().jobs(setup)]


@pytest.mark.parametrize(
    "studies, text",
    [
        ((object(),), r"studies: holds <object.*must be a scaralab.experiments.studies.Study"),
        ((OtherDraw(), OtherDraw()), r"two studies named 'other_draw'"),
        ((_Keyless(),), r"study 'keyless': plans two runs under the key 'same'"),
    ],
)
def test_bad_studies_are_refused_by_name_before_any_run(studies, text):
    with pytest.raises(ParameterError, match=text):
        reproduce(ROBOT, SPEC, studies=studies)


def test_one_aggregation_rule_leaves_out_and_counts_non_finite_ratios():
    s = Spread.of([2.0, math.inf, 4.0, math.nan, 3.0])
    assert (s.median, s.low, s.high, s.n, s.excluded) == (3.0, 2.0, 4.0, 3, 2)
    empty = Spread.of([math.nan])
    assert math.isnan(empty.median) and (empty.n, empty.excluded) == (0, 1)


def test_a_failed_run_makes_a_nan_comparison_that_keeps_its_message(toy_rep):
    m = toy_rep.runs[0].metrics
    c = Comparison.of(m, "diverged at t = 0.3 s on the elbow")
    assert c.failure == "diverged at t = 0.3 s on the elbow" and all(math.isnan(r) for r in c.ratio)
    entry = comparison_entry(c, value=1)
    assert entry["failure"] == c.failure and all(v is None for v in entry["ratio"].values())
    ok = Comparison.of(m, m)
    assert np.allclose(ok.ratio[:3], 1.0)


# --- the cycle-time study ---------------------------------------------------------------------------------------


def _in_position(robot, sc, res, plane, z, dwell, window):
    """An independent reading of the handoff rule: the tool point of the true joint angles (forward_kinematics)
    against the trajectory's end point, inside both tolerances for ``dwell`` from an entry no later than the end of
    the move + ``window``; and no current_limit event."""
    if any(ev.kind == "current_limit" for ev in res.events):
        return False
    T = sc.trajectory.duration
    end = scaralab.forward_kinematics(robot, np.asarray(sc.trajectory.sample(T).q))
    x = scaralab.forward_kinematics(robot, np.asarray(res.q))
    t = np.asarray(res.t)
    inside = (np.hypot(x[:, 0] - end[0], x[:, 1] - end[1]) <= plane) & (np.abs(x[:, 3] - end[3]) <= z)
    rate = sc.servo.servo_rate_hz
    n_hold = int(round(dwell * rate))
    for i in np.flatnonzero(inside & (t >= T - 0.5 / rate) & (t <= T + window + 0.5 / rate)):
        if i + n_hold < len(inside) and inside[i : i + n_hold + 1].all():
            return True
    return False


def test_cycle_time_study_picks_the_fastest_grid_scale_that_settles():
    """The study's pick per controller and move, rerun by scaralab.simulate and judged here independently, meets
    the handoff tolerance; the next faster grid scale does not. Two controllers (the pair the paper compares)."""
    from scaralab.control.servo import OuterLoops, Table2Reading
    from scaralab.experiments.paper import Setup, _ct_gains, paper_moves
    from scaralab.experiments.studies.cycle_time import GRID, CycleTimeStudy
    from scaralab.experiments.studies.cycle_time import SPEC as SPEC_TP
    from scaralab.sim.batch import simulate_many

    ct, _ = _ct_gains(ROBOT, Table2Reading.SERIES, np.zeros(4))
    setup = Setup(ROBOT, SPEC, paper_moves(ROBOT, settle_time=SPEC.settle_time), ct, OuterLoops())
    study = CycleTimeStudy(("independent", "decoupled_feedforward"))
    jobs = study.jobs(setup)
    assert len(jobs) == 2 * 2 * len(GRID) and len(GRID) == 8
    runs = simulate_many([j.scenario for j in jobs])
    outcomes = {j.key: study.measure(j, r) for j, r in zip(jobs, runs)}
    rep = type("Rep", (), {"robot": ROBOT})()
    res = study.result(rep, outcomes)
    by_key = {j.key: j.scenario for j in jobs}
    tol = (SPEC_TP.plane_tolerance, SPEC_TP.z_tolerance, SPEC_TP.dwell, SPEC_TP.settle_window)
    assert SPEC_TP == SPEC_TP.__class__()  # the throughput's default handoff rules
    for move in ("extend", "retract"):
        for ctrl in study.controllers:
            pick = res.pick(move, ctrl)
            assert pick is not None and pick.scale > GRID[0], (move, ctrl)  # inside the grid: a faster one fails
            sc = by_key[(move, ctrl, pick.scale)]
            assert sc.trajectory.duration == pytest.approx(pick.scale * res.planned[move])
            assert _in_position(ROBOT, sc, scaralab.simulate(sc), *tol), (move, ctrl, pick.scale)
            faster = GRID[GRID.index(pick.scale) - 1]
            sc = by_key[(move, ctrl, faster)]
            assert not _in_position(ROBOT, sc, scaralab.simulate(sc), *tol), (move, ctrl, faster)
            assert res.faster_reason(move, ctrl) in ("current", "tolerance")
    # the decoupled cascade is the faster of the pair on these moves (measured: about half the time)
    assert res.time("decoupled_feedforward") < res.time("independent")
    doc = json.loads(json.dumps(study.document(res)))
    assert doc["grid"] == pytest.approx(list(GRID))
    assert doc["controllers"]["independent"]["extend_plus_retract_s"] == pytest.approx(res.time("independent"))
    # the section's figure: one panel per move, a curve per controller through its grid errors, the pick ringed
    figs = study.figures(rep, res)
    fig, caption = figs["cycle_time_grid"]
    assert "pick" in caption and any(getattr(b, "name", None) == "cycle_time_grid" for b in study.blocks(rep, res))
    panels = fig.axes
    assert [ax.get_title() for ax in panels] == ["extend", "retract"]
    for ax, move in zip(panels, ("extend", "retract")):
        for ctrl in study.controllers:
            line = next(ln for ln in ax.lines if ln.get_label() == ctrl)
            errs = [c.plane_error * 1e6 for c in res.candidates[(move, ctrl)]]
            np.testing.assert_allclose(line.get_ydata(), np.maximum(errs, 1e-2))
        rings = [ln for ln in ax.lines if ln.get_marker() == "o" and ln.get_markerfacecolor() == "none"]
        picks = sorted(res.pick(move, c).scale for c in study.controllers)
        assert sorted(float(r.get_xdata()[0]) for r in rings) == pytest.approx(picks)
