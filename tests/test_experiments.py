"""The paper's experiments (``scaralab.experiments``): fair pairs, ratios and attribution recomputed from the time
series, the stated conditions visible in the runs, the moves, the settled start under model mismatch, the sweeps and
the spec's validation.

One quick reproduction (about 1 s) is run per module and shared by the tests that read it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import scaralab
from scaralab.analysis import run_metrics
from scaralab.control import AxisPD, ComputedTorqueGains, ServoConfig, Table2Reading
from scaralab.experiments.paper import (
    CONTROLLERS,
    Feedforward,
    Reproduction,
    ReproductionSpec,
    paper_moves,
    reproduce,
)
from scaralab.experiments.studies import CONDITION_NAMES, ROBUST_DISTURBANCES
from scaralab.experiments.studies.cycle_time import GRID as CYCLE_GRID
from scaralab.model.records import JOINT_NAMES, replace
from scaralab.report.document import metrics_document
from scaralab.report.reproduction import report_blocks
from scaralab.sim import Conditions, Mismatch, Scenario, simulate
from scaralab.sim.conditions import nominal_robot
from scaralab.trajectory import Hold
from scaralab.viz import page

ROBOT = scaralab.paper_robot()
ROTARY = JOINT_NAMES[:3]
EXPERIMENTS = ("folded_to_extended", "shoulder_0_180")
Q_ROT = 2 * math.pi / 4e6  # one count of the paper robot's rotary encoders [rad]
REL = 1e-12


@pytest.fixture(scope="module")
def rep(quick_reproduction) -> Reproduction:
    return quick_reproduction  # reproduce(ROBOT, quick=True), once per worker (conftest.py), shared with test_report


def test_the_reproduction_compares_at_equal_robustness_beside_table2(rep):
    """The comparison at equal robustness rides along: every tuning certified, its Table 2 baseline the very run of
    the headline (same scenario, same peaks), Table 2's margins over the same plants far below the spec."""
    er = rep.equal_robustness
    assert er is not None and set(er.tuned) == {"cascade", "computed_torque", "computed_torque_hinf", "dob",
                                                "cascade_scheduled"}  # fmt: skip
    assert all(t.certificate.passed for t in er.tuned.values())
    assert len(er.tuned["cascade"].plants) == 4  # the quick plant set
    for exp in EXPERIMENTS:
        main = rep.run(exp, "independent", conditions="realistic", feedforward=Feedforward.VELOCITY)
        np.testing.assert_allclose(er.table2_peaks[exp][:3], peak(main)[:3], rtol=1e-12)
        assert set(er.ratios(exp)) == {"decoupled_feedforward", "computed_torque", "computed_torque_hinf", "dob",
                                       "independent_scheduled"}  # fmt: skip
        assert all(np.all(np.isfinite(v[:3])) and np.all(v[:3] > 0) for v in er.ratios(exp).values())
    assert all(er.table2_margins[a]["gm_db"] < 1.0 for a in ROTARY)
    doc = metrics_document(rep)["equal_robustness"]
    assert doc["tunings"]["cascade"]["certificate"]["passed"]
    assert doc["moves"]["shoulder_0_180"]["ratio_independent_over"]["decoupled_feedforward"]["elbow"] == pytest.approx(
        float(er.ratios("shoulder_0_180")["decoupled_feedforward"][1])
    )
    # the pair differs only in the decoupling: the same feedback gains, the same velocity feedforward
    sched = er.servos["independent_scheduled"].cascade.as_tuple()
    rows = er.tuned["cascade_scheduled"].parameters
    assert [g.speed_schedule_inertia for g in sched] == [r["schedule_inertia"] for r in rows]
    assert any(g.speed_schedule_inertia is not None for g in sched)  # the shoulder's inertia varies 5× with the pose
    ind, dec = er.servos["independent"], er.servos["decoupled_feedforward"]
    assert ind.law == "independent" and dec.law == "decoupled_feedforward"
    assert ind.model_copy(update={"law": dec.law}) == dec
    assert all(g.velocity_feedforward == 1.0 for s in er.servos.values() if s.law != "computed_torque"
               for g in s.cascade.as_tuple())  # fmt: skip
    rows = er.rows()
    assert rows[0]["controller"] == "independent" and rows[0]["shoulder ratio"] == 1.0
    blocks = report_blocks(rep)
    heads = [b.text for b in blocks if isinstance(b, page.Heading)]
    assert "At equal robustness" in heads


def peak(run) -> np.ndarray:
    """Peak |q_ref − q| per axis, straight from the time series."""
    return np.abs(run.result.error).max(axis=0)


def ratio(a: float, b: float) -> float:
    """a ÷ b with the reproduction's conventions for a zero denominator (inf, or NaN for 0 ÷ 0)."""
    if b > 0:
        return a / b
    return math.inf if a > 0 else math.nan


def ratio_dict(num: np.ndarray, den: np.ndarray) -> dict[str, float]:
    return {name: ratio(float(a), float(b)) for name, a, b in zip(JOINT_NAMES, num, den)}


def assert_ratios_equal(got: dict[str, float], expected: dict[str, float]):
    assert set(got) == set(JOINT_NAMES)
    for name in JOINT_NAMES:
        g, e = got[name], expected[name]
        if math.isnan(e):
            assert math.isnan(g), name
        else:
            assert g == pytest.approx(e, rel=REL), name


def servo_dump_without_kind(run) -> dict:
    return run.scenario.servo.model_copy(update={"law": "independent"}).model_dump()


# ---------------------------------------------------------------------------------------------------------------
# 1. Fairness rule: a compared pair differs only in the controller kind
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("exp", EXPERIMENTS)
@pytest.mark.parametrize(
    "conditions, ff",
    [("realistic", Feedforward.VELOCITY), ("realistic", Feedforward.NONE), ("ideal", Feedforward.VELOCITY)],
)
def test_compared_pair_differs_only_in_the_controller_kind(rep, exp, conditions, ff):
    ind = rep.run(exp, "independent", conditions=conditions, feedforward=ff)
    dec = rep.run(exp, "decoupled_feedforward", conditions=conditions, feedforward=ff)
    a, b = ind.scenario, dec.scenario
    assert a.servo.law == "independent"
    assert b.servo.law == "decoupled_feedforward"
    assert a.robot == b.robot
    assert a.trajectory is b.trajectory
    t = ind.result.t
    assert np.array_equal(t, dec.result.t)
    sa, sb = a.trajectory.sample(t), b.trajectory.sample(t)
    for name in ("q", "qd", "qdd"):
        assert np.array_equal(np.asarray(getattr(sa, name)), np.asarray(getattr(sb, name)))
    assert np.array_equal(ind.result.q_ref, dec.result.q_ref)
    assert a.conditions == b.conditions
    assert a.mismatch == b.mismatch
    assert a.seed == b.seed
    assert a.duration == b.duration
    assert a.nominal is None and b.nominal is None
    assert servo_dump_without_kind(ind) == servo_dump_without_kind(dec)
    # the feedforward setting is explicit on both (None would mean 0 for one kind and 1 for the other)
    want = 1.0 if ff is Feedforward.VELOCITY else 0.0
    for sc in (a, b):
        for g in sc.servo.cascade.as_tuple():
            assert g.velocity_feedforward == want
            assert g.acceleration_feedforward == 0.0


@pytest.mark.parametrize("exp", EXPERIMENTS)
@pytest.mark.parametrize(
    "conditions, ff",
    [("realistic", Feedforward.VELOCITY), ("realistic", Feedforward.NONE), ("ideal", Feedforward.VELOCITY)],
)
def test_ratios_are_the_pairs_peak_errors_divided(rep, exp, conditions, ff):
    got = rep.ratios(exp, conditions=conditions, feedforward=ff)
    assert set(got) == set(CONTROLLERS[1:])
    base = peak(rep.run(exp, "independent", conditions=conditions, feedforward=ff))
    for ctrl in CONTROLLERS[1:]:
        other = peak(rep.run(exp, ctrl, conditions=conditions, feedforward=ff))
        assert_ratios_equal(got[ctrl], ratio_dict(base, other))


def test_default_ratios_use_velocity_feedforward_and_realistic_conditions(rep):
    for exp in EXPERIMENTS:
        default = rep.ratios(exp)
        explicit = rep.ratios(exp, conditions="realistic", feedforward=Feedforward.VELOCITY)
        for ctrl in CONTROLLERS[1:]:
            assert_ratios_equal(default[ctrl], explicit[ctrl])
        assert rep.run(exp, "independent") is rep.run(
            exp, "independent", conditions="realistic", feedforward=Feedforward.VELOCITY
        )


# ---------------------------------------------------------------------------------------------------------------
# 2. Headline: decoupling helps on every rotary axis under realistic conditions
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_decoupling_reduces_the_peak_error_on_every_rotary_axis(rep, exp):
    r = rep.ratios(exp)["decoupled_feedforward"]
    for axis in ROTARY:
        assert r[axis] > 1.0, (axis, r)


# ---------------------------------------------------------------------------------------------------------------
# 3. Attribution: all against the same baseline run, and the factors multiply
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_attribution_recomputed_from_the_four_runs(rep, exp):
    att = rep.attribution(exp)
    assert set(att) == {
        "velocity_feedforward_alone",
        "decoupling_alone",
        "both",
        "decoupling_given_velocity_feedforward",
    }
    runs = {
        (ctrl, ff): rep.run(exp, ctrl, conditions="realistic", feedforward=ff)
        for ctrl in CONTROLLERS[:2]
        for ff in Feedforward
    }
    baseline = runs["independent", Feedforward.NONE]
    assert baseline.conditions == "realistic" and baseline.feedforward is Feedforward.NONE
    assert baseline.scenario.servo.law == "independent"
    base = peak(baseline)
    vff = peak(runs["independent", Feedforward.VELOCITY])
    dec = peak(runs["decoupled_feedforward", Feedforward.NONE])
    both = peak(runs["decoupled_feedforward", Feedforward.VELOCITY])
    assert_ratios_equal(att["velocity_feedforward_alone"], ratio_dict(base, vff))
    assert_ratios_equal(att["decoupling_alone"], ratio_dict(base, dec))
    assert_ratios_equal(att["both"], ratio_dict(base, both))
    assert_ratios_equal(att["decoupling_given_velocity_feedforward"], ratio_dict(vff, both))
    # the headline ratio is the last factor
    assert_ratios_equal(att["decoupling_given_velocity_feedforward"], rep.ratios(exp)["decoupled_feedforward"])
    for axis in ROTARY:
        product = att["velocity_feedforward_alone"][axis] * att["decoupling_given_velocity_feedforward"][axis]
        assert att["both"][axis] == pytest.approx(product, rel=REL), axis


# ---------------------------------------------------------------------------------------------------------------
# 4. Metrics of each kept run are those of its time series
# ---------------------------------------------------------------------------------------------------------------


def test_run_metrics_equal_those_recomputed_from_the_time_series(rep):
    # per move: 8 realistic (the 2 cascades and the observer × 2 settings + 2 CT), 5 ideal
    assert len(rep.runs) == 2 * 13
    assert len({(r.experiment, r.key) for r in rep.runs}) == len(rep.runs)
    for run in rep.runs:
        again = run_metrics(
            run.result, rep.robot, settle_counts=rep.spec.settle_counts, settle_hold=rep.spec.settle_hold
        )
        assert run.metrics.as_dict() == again.as_dict(), run.key  # as_dict: NaN (never settled) compares equal
        assert np.array_equal(run.peak(), peak(run)), run.key
        for j, axis in enumerate(JOINT_NAMES):
            assert run.metrics.axes[axis].peak_error_rad == float(peak(run)[j])
        assert run.metrics.settle_counts == rep.spec.settle_counts
        assert run.metrics.settle_hold_s == rep.spec.settle_hold
        mv = next(m for m in rep.moves if m.name == run.experiment)
        assert run.metrics.move_end_s == pytest.approx(mv.move_time, rel=REL)


# ---------------------------------------------------------------------------------------------------------------
# 5. The stated conditions are the ones the runs had
# ---------------------------------------------------------------------------------------------------------------


def test_realistic_runs_have_quantised_encoders_current_loop_friction_delay_and_mismatch(rep):
    spec = rep.spec
    quanta = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(rep.robot.drives.as_tuple())])
    assert quanta[:3] == pytest.approx([Q_ROT] * 3, rel=REL)
    realistic = [r for r in rep.runs if r.conditions == "realistic"]
    assert len(realistic) == 2 * 8
    for run in realistic:
        res, sc = run.result, run.scenario
        counts = res.q_meas / quanta
        assert np.max(np.abs(counts - np.round(counts))) < 1e-6, run.key  # whole counts up to float rounding
        dev = np.abs(res.q_meas - res.q)
        assert np.max(dev[:, :3]) > 0.0, run.key  # the quantisation is seen
        assert np.all(dev <= quanta * (1 + 1e-6) + 1e-15), run.key  # ... and is at most one count
        assert not np.array_equal(res.qd_est, res.qd), run.key  # velocity estimated, not measured
        assert np.max(np.abs(res.current - res.current_cmd)) > 1e-3, run.key  # simulated current loop
        assert sc.servo.ideal_current_loop is False
        assert sc.conditions.ideal_sensors is False and sc.conditions.ideal_velocity is False
        assert sc.conditions.friction is True
        assert sc.conditions.delay_samples == spec.delay_samples == 1
        assert res.metadata["conditions"]["delay_samples"] == spec.delay_samples
        assert res.metadata["conditions"]["friction"] is True
        assert sc.mismatch == spec.mismatch
        assert sc.mismatch.random_spread == spec.model_spread > 0
        assert sc.mismatch.torque_constant == pytest.approx(1.0 + spec.torque_constant_error)
        assert res.metadata["mismatch"] == spec.mismatch.model_dump(mode="json")
        assert res.metadata["nominal_robot"] != rep.robot.name
        assert res.metadata["seed"] == sc.seed == spec.seed
        nominal = nominal_robot(rep.robot, sc.mismatch, np.random.default_rng(sc.seed))
        assert nominal != rep.robot
        assert nominal.name == res.metadata["nominal_robot"]
        assert [lk.mass for lk in nominal.links.as_tuple()] != [lk.mass for lk in rep.robot.links.as_tuple()]
        for nd, td in zip(nominal.drives.as_tuple(), rep.robot.drives.as_tuple()):
            assert nd.motor.torque_constant == pytest.approx(td.motor.torque_constant * 0.95, rel=REL)
    assert any(d.friction.coulomb > 0 for d in rep.robot.drives.as_tuple())  # friction on means something


def test_ideal_runs_have_ideal_sensing_no_friction_and_the_exact_model(rep):
    ideal = [r for r in rep.runs if r.conditions == "ideal"]
    assert len(ideal) == 2 * 5
    assert {r.feedforward for r in ideal} == {Feedforward.VELOCITY, None}
    for run in ideal:
        res, sc = run.result, run.scenario
        assert np.array_equal(res.q_meas, res.q), run.key
        assert np.array_equal(res.qd_est, res.qd), run.key
        assert np.array_equal(res.current, res.current_cmd), run.key  # ideal current loop
        assert sc.servo.ideal_current_loop is True
        assert sc.conditions.ideal_sensors is True and sc.conditions.ideal_velocity is True
        assert sc.conditions.friction is False
        assert sc.conditions.delay_samples == 0
        assert sc.mismatch.is_exact
        assert res.metadata["nominal_robot"] == rep.robot.name


# ---------------------------------------------------------------------------------------------------------------
# 6. The moves
# ---------------------------------------------------------------------------------------------------------------


def sample(move, n=801):
    t = np.linspace(0.0, move.move_time, n)
    return np.asarray(move.trajectory.sample(t).q, float)


def test_paper_moves_on_the_paper_robot():
    folded, shoulder = paper_moves(ROBOT, settle_time=0.7)
    assert folded.name == "folded_to_extended" and shoulder.name == "shoulder_0_180"
    fold = math.radians(170.0)
    np.testing.assert_allclose(folded.q_start, [0.0, fold, -fold, 0.1], atol=1e-12)
    np.testing.assert_allclose(folded.q_end, [0.0, 0.0, 0.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(shoulder.q_start, [0.0, 0.0, 0.0, 0.1], atol=1e-12)
    np.testing.assert_allclose(shoulder.q_end, [math.pi, 0.0, 0.0, 0.1], atol=1e-12)
    q = sample(shoulder)
    assert np.all(q[:, 1:] == q[0, 1:])  # elbow, wrist and Z references hold
    assert np.all(np.diff(q[:, 0]) >= -1e-15)  # the shoulder turns one way
    # the paper's move times (the paper robot's limits do not need them slowed down)
    assert folded.move_time == pytest.approx(1.0)
    assert shoulder.move_time == pytest.approx(1.5)
    for mv in (folded, shoulder):
        assert mv.settle_time == 0.7
        assert mv.duration == pytest.approx(mv.move_time + 0.7, rel=REL)


def test_reproduction_runs_last_move_time_plus_settle_time(rep):
    assert [m.name for m in rep.moves] == list(EXPERIMENTS)
    for mv in rep.moves:
        assert mv.duration == pytest.approx(mv.move_time + rep.spec.settle_time, rel=REL)
    for run in rep.runs:
        mv = next(m for m in rep.moves if m.name == run.experiment)
        assert run.scenario.trajectory is mv.trajectory
        assert run.scenario.duration == mv.duration
        assert run.result.t.size == round(mv.duration * run.scenario.servo.servo_rate_hz)


def test_paper_moves_stay_inside_smaller_joint_ranges():
    lim = ROBOT.limits
    small = replace(
        ROBOT,
        limits=replace(
            lim,
            shoulder=replace(lim.shoulder, position=(-2.0, 2.0)),
            elbow=replace(lim.elbow, position=(-2.5, 2.5)),
        ),
    )
    assert small.limits.shoulder.position == (-2.0, 2.0)
    folded, shoulder = paper_moves(small)
    q = sample(shoulder)
    assert np.all(q[:, 0] >= -2.0) and np.all(q[:, 0] <= 2.0)
    assert shoulder.q_end[0] < 2.0
    assert shoulder.q_end[0] > 1.8  # still turns as far as the range allows (less a margin)
    qf = sample(folded)
    assert np.all(np.abs(qf[:, 1]) <= 2.5)
    assert folded.q_start[1] < 2.5 and folded.q_start[2] == pytest.approx(-folded.q_start[1])
    # on the paper robot the same moves are the full 180° and 170°
    assert paper_moves(ROBOT)[1].q_end[0] == pytest.approx(math.pi)


# ---------------------------------------------------------------------------------------------------------------
# 7. Settled start under model mismatch: the integrators carry the true holding current
# ---------------------------------------------------------------------------------------------------------------

CT_GAINS = ComputedTorqueGains(**{name: AxisPD(natural_frequency=60.0, integral=0.5 * 60.0**3) for name in JOINT_NAMES})


@pytest.mark.parametrize("kind", ["independent", "decoupled_feedforward", "computed_torque"])
@pytest.mark.parametrize("ideal_current", [False, True])
def test_settled_start_holds_z_against_gravity_under_model_mismatch(kind, ideal_current):
    pose = np.array([0.3, 1.2, -0.7, 0.1])
    mismatch = Mismatch(mass=0.9, torque_constant=0.95)

    def run(settled: bool):
        sc = Scenario(
            robot=ROBOT,
            trajectory=Hold(pose, 0.2),
            servo=ServoConfig(law=kind, computed_torque=CT_GAINS, ideal_current_loop=ideal_current),
            conditions=Conditions(ideal_sensors=True, ideal_velocity=True, friction=False, settled_start=settled),
            mismatch=mismatch,
            duration=0.2,
        )
        return simulate(sc)

    res = run(True)
    assert res.metadata["nominal_robot"] != ROBOT.name  # the controller's model is wrong
    assert abs(res.current[0, 3]) > 0.5  # Z carries gravity
    assert np.max(np.abs(res.error[:, 3])) < 1e-9
    # contrast: started from zero loop memories the same hold sags by micrometres, so the check above has teeth
    assert np.max(np.abs(run(False).error[:, 3])) > 1e-6


# ---------------------------------------------------------------------------------------------------------------
# 8. Sweep points
# ---------------------------------------------------------------------------------------------------------------


def metrics_ratio(point) -> dict[str, float]:
    num = np.array([point.baseline.axes[a].peak_error_rad for a in JOINT_NAMES])
    den = np.array([point.other.axes[a].peak_error_rad for a in JOINT_NAMES])
    return ratio_dict(num, den)


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_model_error_points_cover_every_spread_and_seed(rep, exp):
    spec = rep.spec
    res = rep.study("model_error")
    per = res.points[exp]
    assert list(per) == list(spec.sensitivity_spreads)
    pts = [c for cs in per.values() for c in cs]
    for s in spec.sensitivity_spreads:
        assert len(per[s]) == spec.sensitivity_seeds, s
        assert len({c.seed for c in per[s]}) == spec.sensitivity_seeds, s
        # the summary is the one aggregation rule over the seeds' ratios
        for j, a in enumerate(ROTARY):
            assert res.summary[exp][s][a].median == pytest.approx(float(np.median([c.ratio[j] for c in per[s]])))
    for p in pts:
        assert p.failure == ""
        assert p.baseline is not None and p.other is not None
        assert_ratios_equal(dict(zip(JOINT_NAMES, p.ratio)), metrics_ratio(p))
        for a in ROTARY:
            assert p.baseline.axes[a].peak_error_rad > 0
    # the model error reaches the decoupled cascade (its feedforward reads the nominal model)
    assert len({p.other.axes["elbow"].peak_error_rad for p in pts}) == len(pts)


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_filter_points_use_the_main_independent_run_as_baseline(rep, exp):
    spec = rep.spec
    per = rep.study("filter").points[exp]
    assert list(per) == list(spec.filter_cutoffs_hz)
    main = rep.run(exp, "independent")
    for p in per.values():
        assert p.failure == ""
        assert p.baseline.as_dict() == main.metrics.as_dict()
        assert p.seed == spec.seed
        assert_ratios_equal(dict(zip(JOINT_NAMES, p.ratio)), metrics_ratio(p))
    # the point at the main run's cut-off is the main comparison (same scenario, deterministic simulation)
    at_main = per[spec.acceleration_filter_hz]
    assert at_main.other.as_dict() == rep.run(exp, "decoupled_feedforward").metrics.as_dict()
    assert_ratios_equal(dict(zip(JOINT_NAMES, at_main.ratio)), rep.ratios(exp)["decoupled_feedforward"])
    # and the cut-off matters
    assert len({p.other.axes["shoulder"].peak_error_rad for p in per.values()}) == len(per)


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_units_points_cover_every_reading(rep, exp):
    res = rep.study("units")
    per = res.points[exp]
    assert sorted((rd.value, ff.value) for rd, ff in per) == sorted(
        (rd.value, ff.value) for rd in rep.spec.readings for ff in Feedforward
    )
    for p in per.values():
        assert p.failure == ""
        assert_ratios_equal(dict(zip(JOINT_NAMES, p.ratio)), metrics_ratio(p))
    # the main runs use the default reading (SERIES): its points repeat the main comparison of each setting
    for ff in Feedforward:
        series = res.point(exp, Table2Reading.SERIES, ff)
        assert series.baseline.as_dict() == rep.run(exp, "independent", feedforward=ff).metrics.as_dict()
        assert series.other.as_dict() == rep.run(exp, "decoupled_feedforward", feedforward=ff).metrics.as_dict()
        parallel = res.point(exp, Table2Reading.PARALLEL, ff)
        assert parallel.baseline.as_dict() != series.baseline.as_dict()


def test_the_studies_run_exactly_their_jobs(rep):
    """The reproduction ran the default studies, in report order, and nothing else: its runs are the main runs and
    the studies' jobs, each study's job count that of its spec."""
    spec = rep.spec
    assert rep.study_names == ("model_error", "filter", "conditions", "robust", "cycle_time", "units")
    per_move = {
        "model_error": len(spec.sensitivity_spreads) * spec.sensitivity_seeds * 2,
        "filter": len(spec.filter_cutoffs_hz) + 1,  # the decoupled runs, and the ideal one without the filter
        "conditions": len(CONDITION_NAMES) * 2,
        "robust": len(spec.robust_spreads) * spec.robust_seeds * len(ROBUST_DISTURBANCES) * 2,
        "units": len(spec.readings) * len(Feedforward) * 2,
    }
    n_equal = sum(len(p) + 1 for p in rep.equal_robustness.peaks.values())
    n_cycle = 2 * len(CONTROLLERS) * len(CYCLE_GRID)  # the cycle-time study: extend and retract, not the moves
    assert rep.runs_simulated == len(rep.runs) + 2 * sum(per_move.values()) + n_cycle + n_equal
    for name in per_move:
        assert set(rep.study(name).points) == set(EXPERIMENTS)
    with pytest.raises(KeyError, match="no study 'nope'.*model_error, filter"):
        rep.study("nope")


# ---------------------------------------------------------------------------------------------------------------
# 9. Validation
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"model_spread": 1.5}, "model_spread"),
        ({"model_spread": -0.1}, "model_spread"),
        ({"settle_time": 0.0}, "settle_time"),
        ({"delay_samples": -1}, "delay_samples"),
        ({"sensitivity_seeds": 0}, "sensitivity_seeds"),
        ({"torque_constant_error": -1.0}, "torque_constant_error"),
        ({"settle_counts": 0.0}, "settle_counts"),
        ({"acceleration_filter_hz": -5.0}, "acceleration_filter_hz"),
        ({"no_such_setting": 1}, "no_such_setting"),
    ],
)
def test_reproduction_spec_rejects_bad_values_by_name(changes, field):
    with pytest.raises(scaralab.ParameterError, match=field):
        ReproductionSpec(**changes)
    with pytest.raises(scaralab.ParameterError, match=field):
        ReproductionSpec.quick(**changes)


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"sensitivity_spreads": (0.1, 1.5)}, "sensitivity_spreads"),
        ({"sensitivity_spreads": (0.1, 0.1)}, "sensitivity_spreads"),
        ({"filter_cutoffs_hz": (None, -5.0)}, "filter_cutoffs_hz"),
        ({"filter_cutoffs_hz": (3000.0,)}, "filter_cutoffs_hz"),
        ({"readings": (Table2Reading.SERIES, Table2Reading.SERIES)}, "readings"),
    ],
)
def test_reproduction_spec_rejects_bad_sweep_values_by_name(changes, field):
    with pytest.raises(scaralab.ParameterError, match=field):
        ReproductionSpec(**changes)


def test_quick_spec_is_coarser_and_keeps_changes():
    q = ReproductionSpec.quick(seed=7)
    assert q.seed == 7
    assert q.settle_time < ReproductionSpec().settle_time
    assert q.sensitivity_seeds == 1
    assert q.mismatch == Mismatch(random_spread=0.10, torque_constant=0.95)


def test_reproduce_refuses_a_robot_without_drives():
    with pytest.raises(ValueError, match="drives"):
        reproduce(scaralab.paper_robot(drives=False), quick=True)


# ---------------------------------------------------------------------------------------------------------------
# The units appendix: the claims made for the default Table 2 reading (control/servo.py, docs/simulation.md).
# ---------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def units_rep() -> Reproduction:
    spec = ReproductionSpec.quick(
        readings=tuple(Table2Reading), settle_time=2.0, sensitivity_spreads=(0.1,), filter_cutoffs_hz=(100.0,),
        hinf_candidates=1,  # the units study reads the cascade's runs; the H∞ matching is tested on `rep`
        equal_robustness=False,  # tested on `rep`
    )  # fmt: skip
    return reproduce(ROBOT, spec)


def _units(rep: Reproduction, exp: str, reading: Table2Reading, ff: Feedforward):
    return rep.study("units").point(exp, reading, ff)


@pytest.mark.parametrize("ff", list(Feedforward))
@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_default_reading_never_settles_its_elbow_and_wrist_with_lugre_friction(units_rep, exp, ff):
    """Table 2's series reading ends both moves at the extended pose, where its loop has 0.05–0.15 dB of gain
    margin: with the paper robot's LuGre friction nothing damps it at rest, and the independent cascade's elbow and
    wrist never stay inside ±20 counts for 50 ms (the ring: the next test), though they end within 2 counts."""
    p = _units(units_rep, exp, Table2Reading.SERIES, ff)
    for a in ("elbow", "wrist"):
        assert math.isnan(p.baseline.axes[a].settling_time_s), a
        assert abs(p.baseline.axes[a].end_error_rad) < 2 * Q_ROT, a


def test_table2_rings_at_370_hz_with_lugre_and_holds_still_with_the_smoothed_friction():
    """The same hold after the shoulder move (Table 2 series, velocity feedforward, realistic): with LuGre friction
    a 370 Hz limit cycle of tens of counts on the elbow and wrist 1.5–2 s after the move (the coupled mode at
    |z| = 0.9992 of docs/loop-analysis.md); with the smoothed friction, whose tanh acts at rest as 250 and
    70 N·m·s/rad of damping, still within 2 counts (docs/reproduction.md, "Friction at rest")."""
    g = scaralab.control.AxisCascadeGains.table2(Table2Reading.SERIES, velocity_feedforward=1.0)
    servo = ServoConfig(law="independent", cascade=scaralab.control.CascadeGains(shoulder=g, elbow=g, wrist=g, z=g))
    spec = ReproductionSpec()
    tails = {}
    for friction in ("lugre", "smoothed"):
        robot = scaralab.paper_robot(friction=friction)
        move = [m for m in paper_moves(robot, settle_time=2.0) if m.name == "shoulder_0_180"][0]
        sc = Scenario(robot=robot, trajectory=move.trajectory, servo=servo, mismatch=spec.mismatch,
                      conditions=Conditions(delay_samples=1), duration=move.duration, seed=spec.seed)  # fmt: skip
        res = simulate(sc)
        n = int(round((move.trajectory.duration + 1.5) * servo.servo_rate_hz))
        tails[friction] = (res.q_ref - res.q_meas)[n : n + 2000, :3] / Q_ROT
    ring = tails["lugre"]
    assert np.all(np.max(np.abs(ring[:, 1:]), axis=0) > 20.0)
    freq = np.fft.rfftfreq(ring.shape[0], 1.0 / servo.servo_rate_hz)
    peak = freq[np.argmax(np.abs(np.fft.rfft(ring - ring.mean(axis=0), axis=0)), axis=0)]
    assert np.all(np.abs(peak[1:] - 370.0) < 10.0), peak
    assert np.max(np.abs(tails["smoothed"])) <= 2.0


def test_parallel_reading_settles_only_with_velocity_feedforward(units_rep):
    with_ff = _units(units_rep, "shoulder_0_180", Table2Reading.PARALLEL, Feedforward.VELOCITY)
    assert all(math.isfinite(with_ff.baseline.axes[a].settling_time_s) for a in ROTARY)
    without = _units(units_rep, "shoulder_0_180", Table2Reading.PARALLEL, Feedforward.NONE)
    end = abs(without.baseline.axes["shoulder"].end_error_rad) / Q_ROT
    assert end > 500  # about 1500 counts left 2 s after the move
    assert math.isnan(without.baseline.axes["shoulder"].settling_time_s)


def test_parallel_reading_tail_decays_with_a_time_constant_of_seconds():
    (_, move) = paper_moves(ROBOT, settle_time=2.0)
    g = scaralab.control.AxisCascadeGains.table2(Table2Reading.PARALLEL, velocity_feedforward=0.0)
    servo = ServoConfig(law="independent", cascade=scaralab.control.CascadeGains(shoulder=g, elbow=g, wrist=g, z=g))
    spec = ReproductionSpec()
    res = simulate(
        Scenario(
            robot=ROBOT,
            trajectory=move.trajectory,
            servo=servo,
            mismatch=spec.mismatch,
            conditions=Conditions(delay_samples=1),
            duration=move.duration,
            seed=spec.seed,
        )
    )
    e = np.abs(res.error[:, 0])
    t1, t2 = np.searchsorted(res.t, [move.move_time + 1.0, move.move_time + 2.0 - 1e-3])
    # e(t+1 s)/e(t) = exp(−1/τ): τ ≈ 10 s gives 0.90; require τ > 4 s
    assert e[t2] / e[t1] > math.exp(-1 / 4.0)


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_series_td_reading_leaves_a_limit_cycle(units_rep, exp):
    p = _units(units_rep, exp, Table2Reading.SERIES_TD, Feedforward.VELOCITY)
    assert any(math.isnan(p.baseline.axes[a].settling_time_s) for a in ROTARY)


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_d_in_seconds_leaves_an_oscillation_of_hundreds_of_counts(units_rep, exp):
    p = _units(units_rep, exp, Table2Reading.PARALLEL_D_SECONDS, Feedforward.VELOCITY)
    for m in (p.baseline, p.other):
        assert max(abs(m.axes[a].end_error_rad) / Q_ROT for a in ROTARY) > 200
        assert all(math.isnan(m.axes[a].settling_time_s) for a in ROTARY)


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_integral_time_reading_drives_the_wrist_far_off(units_rep, exp):
    p = _units(units_rep, exp, Table2Reading.INTEGRAL_TIME_MS, Feedforward.VELOCITY)
    assert p.baseline.axes["wrist"].peak_error_rad > 0.1


# ---------------------------------------------------------------------------------------------------------------
# Which condition limits the ratio; computed torque against friction (claims of the report's text).
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_conditions_study_switches_on_one_condition_at_a_time(rep, exp):
    per = rep.study("conditions").points[exp]
    assert list(per) == list(CONDITION_NAMES)
    pts = list(per.values())
    for p in pts:
        assert p.failure == ""
        assert_ratios_equal(dict(zip(JOINT_NAMES, p.ratio)), metrics_ratio(p))
    # the ideal case limited by one condition: each single condition leaves a ratio of at least that of all of them
    real = rep.ratios(exp)["decoupled_feedforward"]
    for j, a in enumerate(ROTARY):
        assert min(p.ratio[j] for p in pts) >= 0.9 * real[a]


def test_friction_caps_the_ratio_of_the_moving_shoulder(rep):
    p = rep.study("conditions").points["shoulder_0_180"]["friction"]
    ideal = rep.ratios("shoulder_0_180", conditions="ideal")["decoupled_feedforward"]
    assert p.ratio[0] < 0.5 * ideal["shoulder"]


def test_computed_torque_hunts_against_friction_and_settles_without_it(rep):
    sc = rep.run("folded_to_extended", "computed_torque").scenario
    duration = sc.trajectory.duration + 1.0

    def tail_error(friction: bool) -> float:
        cond = sc.conditions.model_copy(update={"friction": friction})
        res = simulate(Scenario(**{**sc.__dict__, "conditions": cond, "duration": duration}))
        tail = res.t >= res.t[-1] - 0.3
        return float(np.abs(res.error[tail, :3]).max() / Q_ROT)

    assert tail_error(True) > 100  # hundreds of counts of stick-slip, 0.7–1 s after the move
    assert tail_error(False) < 5  # within a few counts


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_the_filter_bounds_the_ideal_ratio(rep, exp):
    # under ideal conditions the 100 Hz acceleration filter is what holds decoupling to tens of times: without it,
    # hundreds (the report's claim)
    p = rep.study("filter").ideal_unfiltered[exp]
    assert p.baseline.as_dict() == rep.run(exp, "independent", conditions="ideal").metrics.as_dict()
    ideal = rep.ratios(exp, conditions="ideal")["decoupled_feedforward"]
    for j, a in enumerate(ROTARY):
        assert p.ratio[j] > 100 and p.ratio[j] > 5 * ideal[a]


# ---------------------------------------------------------------------------------------------------------------
# PD plus robust: the H∞ outer loops in the reproduction, the robustness study and the loop analysis
# ---------------------------------------------------------------------------------------------------------------


def test_hinf_runs_use_the_compiled_state_space_blocks(rep):
    for exp in EXPERIMENTS:
        run = rep.run(exp, "computed_torque_hinf")
        outer = run.result.metadata["servo_config"]["outer"]
        for a in ROTARY:
            assert outer[a]["label"] == "hinf" and len(outer[a]["a"]) == rep.hinf_design[a]["discrete_order"]
        assert outer["z"] is None  # the Z axis keeps its PID
        pd = rep.run(exp, "computed_torque")
        # the pair differs only in the rotary outer loops
        a_cfg = dict(run.result.metadata["servo_config"], outer=None)
        b_cfg = dict(pd.result.metadata["servo_config"], outer=None)
        assert a_cfg == b_cfg
        assert run.scenario.conditions == pd.scenario.conditions and run.scenario.mismatch == pd.scenario.mismatch


def test_hinf_designs_are_stable_and_matched_to_the_cascade(rep):
    for a in ROTARY:
        d = rep.hinf_design[a]
        assert d["stable"]
        assert d["phase_margin_deg"] > 30 and d["gain_margin_db"] > 20 * math.log10(2)
        # matched in closed-loop bandwidth to the cascade within 30 % (the quick run tries 5 W_S crossovers)
        assert abs(d["bandwidth_hz"] / d["target_bandwidth_hz"] - 1) < 0.3


@pytest.mark.parametrize("exp", EXPERIMENTS)
def test_robust_points_compare_pid_with_hinf_under_each_disturbance(rep, exp):
    per = rep.study("robust").points[exp]
    assert {d for _, d in per} == set(ROBUST_DISTURBANCES)
    pts = [c for cs in per.values() for c in cs]
    for p in pts:
        assert p.labels == ("computed_torque", "computed_torque_hinf")
        assert p.failure == ""
        assert_ratios_equal(dict(zip(JOINT_NAMES, p.ratio)), metrics_ratio(p))
    # a disturbance makes the errors larger than without it (the study really injects it)
    spread = rep.spec.robust_spreads[0]
    none, sine = per[(spread, "none")][0], per[(spread, "elbow_sine")][0]
    assert sine.baseline.axes["elbow"].peak_error_rad > 1.5 * none.baseline.axes["elbow"].peak_error_rad


def test_the_weak_loop_of_the_cascade_shows_in_the_simulator(rep):
    # the loop analysis gives the independent cascade at the extended pose, with one sample of delay, a gain
    # margin of a fraction of a dB at a few hundred Hz: held there, the simulated current rings at that frequency
    la = rep.loops["independent"]["extended"]
    m = la.axes["elbow"].margins
    assert la.stable and m.gain_margin_db < 1.0
    f_pred = m.phase_crossover_frequency / (2 * math.pi)
    cond = Conditions(ideal_sensors=True, friction=False, delay_samples=1, initial_offset=(1e-4, 1e-4, 0, 0))
    res = simulate(
        Scenario(
            robot=ROBOT,
            trajectory=Hold(np.array([0.0, 0.0, 0.0, 0.1]), 0.5),
            servo=ServoConfig(),
            conditions=cond,
            duration=0.5,
        )
    )
    x = res.current_cmd[res.t > 0.2, 1]
    x = x - x.mean()
    f = np.fft.rfftfreq(x.size, 1 / 4000.0)
    f_sim = f[np.argmax(np.abs(np.fft.rfft(x)))]
    assert np.std(x) > 1e-3  # it still rings 0.2 s after a 0.1 mrad offset
    assert f_sim == pytest.approx(f_pred, rel=0.05)


def test_the_reproductions_coarse_loop_grid_gives_the_default_grids_margins(rep):
    # the reproduction evaluates its loop analyses on 200 frequencies; margins, M_s and bandwidth are refined
    # between grid points, so they equal those of the default 700-point grid
    from scaralab.analysis import loop_analysis
    from scaralab.experiments.paper import realistic_conditions

    coarse = rep.loops["independent"]["folded"]
    fine = loop_analysis(ServoConfig(), ROBOT, "folded", conditions=realistic_conditions(rep.spec))
    for a in ROTARY:
        for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_ms", "peak_sensitivity", "bandwidth_hz"):
            assert coarse.axes[a].row()[key] == pytest.approx(fine.axes[a].row()[key], rel=1e-6), (a, key)
