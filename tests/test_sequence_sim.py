"""A planned transfer, simulated: exact continuation across segments, timing, the wafer on and off the blade, the
in-position waits and their metrics, the scenario-file keys and the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from scaralab.analysis import segment_metrics
from scaralab.analysis.segments import SequenceMetrics
from scaralab.cli.app import app
from scaralab.control.servo import ServoConfig
from scaralab.errors import ConfigFileError, ParameterError
from scaralab.io import load_scenario
from scaralab.io.stations_file import load_stations
from scaralab.model import paper_robot
from scaralab.model.dynamics import mass_matrix
from scaralab.sim import (
    AxisDisturbance,
    Conditions,
    Disturbances,
    Engine,
    Event,
    InPosition,
    Mismatch,
    Scenario,
    SequenceScenario,
    SimulationDiverged,
    SimulationResult,
    load_result,
    simulate,
)
from scaralab.sim import engine as eng
from scaralab.sim.sequence import _Chunks, first_in_position
from scaralab.sim.simulate import prepare_run
from scaralab.trajectory import WaferGrip, joint_move, plan_transfer

ROOT = Path(__file__).resolve().parents[1]
FAB = ROOT / "examples" / "stations" / "fab.toml"
EXAMPLE = ROOT / "examples" / "scenarios" / "transfer_sequence.toml"
ROBOT = paper_robot()
RATE = 4000.0
#: an ideal plant: exact model, ideal sensing, computed torque (unfiltered acceleration) on an ideal current loop, no
#: friction
IDEAL_SENSING = dict(friction=False, ideal_sensors=True, ideal_velocity=True)
IDEAL = dict(
    servo=ServoConfig(law="computed_torque", ideal_current_loop=True, acceleration_filter_hz=None),
    conditions=Conditions(**IDEAL_SENSING),
)
#: in position for 0.3 s: the computed-torque error (ωn = 60 rad/s) has decayed by e⁻¹⁸ when the wait ends
LONG_HOLD = InPosition(time=0.3)
runner = CliRunner()


@pytest.fixture(scope="module")
def fab():
    return load_stations(FAB)


@pytest.fixture(scope="module")
def pick(fab):
    """A single pick (extend, lift, retract: 1.7 s) with the 300 mm wafer."""
    smap, opts = fab
    return plan_transfer(ROBOT, smap, "pick foup1:5", wafer=WaferGrip(), options=opts, stretch=True)


@pytest.fixture(scope="module")
def pick_place(fab):
    smap, opts = fab
    return plan_transfer(ROBOT, smap, "pick foup1:5, place chamber_a", wafer=WaferGrip(), options=opts, stretch=True)


def _seq(plan, **kw) -> SequenceScenario:
    return SequenceScenario(robot=ROBOT, trajectory=plan.trajectory, plan=plan, **kw)


def _no_wafer(plan):
    return type(plan)(plan.trajectory, plan.steps, plan.report, None)


# ---- exact continuation ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "servo, conditions",
    [
        (IDEAL["servo"], IDEAL["conditions"]),
        (  # simulated windings, friction, encoders, one sample of delay, a step and a sine disturbance
            ServoConfig(law="decoupled_feedforward"),
            Conditions(
                delay_samples=1,
                disturbance=Disturbances(
                    elbow=AxisDisturbance(step=0.3, step_time=0.05), z=AxisDisturbance(sine_amplitude=2.0)
                ),
            ),
        ),
    ],
    ids=["ideal-ct", "cascade-delay1-windings"],
)
def test_a_run_cut_into_chunks_equals_the_uncut_run_bit_for_bit(servo, conditions):
    q0 = np.array([0.0, 0.5, -0.3, 0.05])
    traj = joint_move(ROBOT, q0, q0 + [0.6, -0.4, 0.3, 0.01], duration=0.15)
    sc = Scenario(robot=ROBOT, trajectory=traj, servo=servo, conditions=conditions, duration=0.2, seed=3)
    whole = simulate(sc)
    run = prepare_run(sc)
    ch = _Chunks(run, Engine.COMPILED)
    cuts = [0, 1, 2, 7, 8, 9, 150, 151, 333, 600, 799, run.n_servo]  # single samples, odd lengths, the end
    for a, b in zip(cuts, cuts[1:]):
        ch.advance(run.ref_q[a:b], run.ref_qd[a:b], run.ref_qdd[a:b], run.pt, run.p_nom)
    rec, (ref_q, _, _) = ch.series()
    assert rec.shape[0] == whole.t.size
    for name, channel in (("q", eng.CH_Q), ("qd", eng.CH_QD), ("q_meas", eng.CH_QM), ("current_cmd", eng.CH_ICMD)):
        np.testing.assert_array_equal(rec[:, channel], getattr(whole, name), err_msg=name)
    np.testing.assert_array_equal(rec[:, eng.CH_V], whole.voltage)
    np.testing.assert_array_equal(rec[:, eng.CH_I], whole.current)
    np.testing.assert_array_equal(ref_q, whole.q_ref)


def test_a_snapshot_restored_and_run_again_gives_the_same_samples():
    q0 = np.array([0.2, 0.4, 0.0, 0.05])
    sc = Scenario(robot=ROBOT, trajectory=joint_move(ROBOT, q0, q0 + 0.2, duration=0.05), duration=0.06)
    run = prepare_run(sc)
    ch = _Chunks(run, Engine.COMPILED)
    rows = (run.ref_q, run.ref_qd, run.ref_qdd)
    ch.advance(*(r[:100] for r in rows), run.pt, run.p_nom)
    snap = ch.snapshot()
    ch.advance(*(r[100:] for r in rows), run.pt, run.p_nom)
    first = ch.series()[0].copy()
    ch.restore(snap)
    ch.advance(*(r[100:180] for r in rows), run.pt, run.p_nom)
    ch.advance(*(r[180:] for r in rows), run.pt, run.p_nom)
    np.testing.assert_array_equal(ch.series()[0], first)


def test_the_reference_engine_continues_like_the_compiled_one():
    q0 = np.array([0.2, 0.4, 0.0, 0.05])
    sc = Scenario(robot=ROBOT, trajectory=joint_move(ROBOT, q0, q0 + 0.1, duration=0.004), duration=0.005, **IDEAL)
    whole = simulate(sc, engine_kind=Engine.REFERENCE)
    run = prepare_run(sc)
    ch = _Chunks(run, Engine.REFERENCE)
    for a, b in ((0, 3), (3, 4), (4, run.n_servo)):
        ch.advance(run.ref_q[a:b], run.ref_qd[a:b], run.ref_qdd[a:b], run.pt, run.p_nom)
    np.testing.assert_allclose(ch.series()[0][:, eng.CH_Q], whole.q, rtol=0, atol=1e-15)


def test_without_wafer_and_waits_the_sequence_is_the_plain_run_of_the_plan(pick_place):
    """Cut at every segment boundary (and the final sample appended), nothing changed: the same run, and the plan's
    timing (segment starts on the servo grid)."""
    plan = _no_wafer(pick_place)
    res = simulate(_seq(plan, in_position=InPosition(after=())))
    plain = simulate(Scenario(robot=ROBOT, trajectory=plan.trajectory))
    n = plain.t.size
    assert res.t.size == n + 1  # plus the sample at the cycle time
    for name in ("q", "qd", "q_meas", "current_cmd", "current", "voltage", "q_ref", "qd_ref"):
        np.testing.assert_array_equal(getattr(res, name)[:n], getattr(plain, name), err_msg=name)
    seq = res.metadata["sequence"]
    assert seq["cycle_time_s"] == pytest.approx(res.t[-1]) and res.t[-1] == n / RATE
    assert abs(seq["cycle_time_s"] - plan.cycle_time) <= 0.5 / RATE
    for row, seg in zip(seq["segments"], plan.segments):
        assert row["wait_s"] == 0.0
        assert abs(row["start_s"] - seg.t_start) <= 0.5 / RATE
        assert abs(row["move_end_s"] - row["start_s"] - seg.duration) <= 1.0 / RATE


# ---- timing with waits ----------------------------------------------------------------------------------------


def test_timeline_is_the_plan_plus_the_waits(pick_place):
    res = simulate(_seq(pick_place, **IDEAL, in_position=InPosition(counts=2.0, time=0.01)))
    seq = res.metadata["sequence"]
    rows = seq["segments"]
    waited = 0.0
    for row, seg in zip(rows, pick_place.segments):
        assert row["start_s"] == pytest.approx(round(seg.t_start * RATE) / RATE + waited, abs=1e-12)
        assert row["move_end_s"] - row["start_s"] == pytest.approx(
            (round(seg.t_end * RATE) - round(seg.t_start * RATE)) / RATE, abs=1e-12
        )
        waited += row["wait_s"]
        # waits only after extend, lift and lower, each at least the hold time (counted from the move end)
        assert (row["wait_s"] >= 0.01 - 1e-12) == (row["phase"] in ("extend", "lift", "lower"))
    assert seq["cycle_time_s"] == pytest.approx(round(pick_place.cycle_time * RATE) / RATE + waited, abs=1e-12)
    assert not any(row["timed_out"] for row in rows)


def test_an_ideal_plant_keeps_the_plans_timing(pick):
    """Exact model and sensing: every axis is inside ±20 counts at the end of each move (the sampled reference
    leaves about 11), so with no hold time the sequence never waits and its cycle time is the plan's."""
    res = simulate(_seq(pick, **IDEAL, in_position=InPosition(time=0.0)))
    seq = res.metadata["sequence"]
    assert [row["wait_s"] for row in seq["segments"]] == [0.0, 0.0, 0.0]
    assert seq["cycle_time_s"] == round(pick.cycle_time * RATE) / RATE
    sm = segment_metrics(res)
    assert [s.settle_time_s for s in sm.segments[:2]] == [0.0, 0.0] and sm.segments[2].settled is None


# ---- the wafer ------------------------------------------------------------------------------------------------


def _mean_last(res, row, key, span=40):
    """Mean of z's ``key`` series over the last ``span`` samples of a segment's wait."""
    return float(getattr(res, key)[row["end"] - span : row["end"], 3].mean())


def test_the_wafer_weight_enters_the_true_plant_from_the_pick_and_leaves_at_the_place(pick_place):
    res = simulate(_seq(pick_place, **IDEAL, in_position=LONG_HOLD))  # settled to the last digit before moving on
    rows = res.metadata["sequence"]["segments"]
    by = {r["label"]: r for r in rows}
    kt = ROBOT.drives.z.motor.torque_constant
    step = WaferGrip().payload_mass * ROBOT.gravity / kt  # m·g / K_t
    empty = _mean_last(res, by["pick foup1:5 / extend"], "current_cmd")
    loaded = _mean_last(res, by["pick foup1:5 / lift"], "current_cmd")
    carried = _mean_last(res, by["place chamber_a / extend"], "current_cmd")
    after = _mean_last(res, by["place chamber_a / lower"], "current_cmd")
    assert loaded - empty == pytest.approx(step, rel=2e-3)
    assert carried - empty == pytest.approx(step, rel=2e-3)
    assert after == pytest.approx(empty, abs=step * 2e-3)
    for label in by:  # and the true plant carries what the model expects: Z holds without error at every wait
        if by[label]["wait_s"] > 0:
            assert abs(_mean_last(res, by[label], "error")) < 1e-9, label
    # the moment: the first servo sample at which the blade's true z has reached the wafer's rest height
    ev = {e.kind: e for e in res.events}
    lift = by["pick foup1:5 / lift"]
    z = res.q[lift["start"] : lift["move_end"], 3]
    k = lift["start"] + int(np.flatnonzero(z >= 0.040 + 4 * 0.010)[0])
    assert ev["wafer_picked"].time == pytest.approx(k / RATE, abs=1e-12)
    lower = by["place chamber_a / lower"]
    z = res.q[lower["start"] : lower["move_end"], 3]
    k = lower["start"] + int(np.flatnonzero(z <= 0.120)[0])
    assert ev["wafer_placed"].time == pytest.approx(k / RATE, abs=1e-12)


def test_the_controller_knows_the_wafer_or_sags_under_it(pick):
    """Computed torque without integral: with the wafer in its model the Z axis holds the new weight exactly; an
    unknown wafer leaves the static sag m·g / (M̂_zz·K_p) and Z never comes into position after the lift."""
    known = simulate(_seq(pick, **IDEAL, in_position=LONG_HOLD))
    unknown = simulate(_seq(pick, **IDEAL, in_position=LONG_HOLD, mismatch=Mismatch(payload_known=False)))
    rk = known.metadata["sequence"]["segments"][1]
    ru = unknown.metadata["sequence"]["segments"][1]
    assert rk["phase"] == "lift" and not rk["timed_out"] and ru["timed_out"]
    assert abs(_mean_last(known, rk, "error")) < 1e-8
    q_end = pick.trajectory.end
    kp = ServoConfig().computed_torque.z.kp
    sag = WaferGrip().payload_mass * ROBOT.gravity / (mass_matrix(ROBOT, q_end)[3, 3] * kp)
    assert _mean_last(unknown, ru, "error") == pytest.approx(sag, rel=0.02)
    assert [e.kind for e in unknown.events if e.kind == "in_position_timeout"] == ["in_position_timeout"]
    # before the wafer, the two runs are the same run
    n = rk["start"]
    np.testing.assert_array_equal(known.q[:n], unknown.q[:n])
    assert unknown.metadata["sequence"]["payload_known"] is False


# ---- in-position and settle time ------------------------------------------------------------------------------


def test_first_in_position_finds_the_run_that_lasts():
    inside = np.array([0, 0, 1, 1, 0, 1, 1, 1, 1, 0], bool)
    assert first_in_position(inside, 3) == (5, 8)
    assert first_in_position(inside, 1) == (2, 3)
    assert first_in_position(inside, 0) == (2, 2)
    assert first_in_position(inside, 4) is None
    assert first_in_position(np.ones(1, bool), 0) == (0, 0)


def _constructed(err_z_counts, *, move_end, end, hold, rate=1000.0):
    n = len(err_z_counts)
    quantum = ROBOT.drives.z.encoder.quantum(rotary=False)
    z = np.zeros((n, 4))
    z[:, 3] = np.asarray(err_z_counts, float) * quantum
    q_ref = np.zeros((n, 4))
    meta = {
        "robot_record": ROBOT.to_dict(),
        "servo_rate_hz": rate,
        "sequence": {
            "in_position": {"counts": 20.0, "time": hold},
            "cycle_time_s": end / rate,
            "planned_cycle_time_s": move_end / rate,
            "segments": [
                {"label": "a / extend", "phase": "extend", "carrying": False, "plan_duration_s": move_end / rate,
                 "start": 0, "move_end": move_end, "end": end, "settle_checked": True},
            ],
        },
    }  # fmt: skip
    zeros = np.zeros((n, 4))
    q = q_ref - z  # error = q_ref − q = z
    return SimulationResult(
        np.arange(n) / rate, q_ref, zeros, zeros, q, zeros, q, zeros, zeros, zeros, zeros, zeros, zeros, zeros,
        metadata=meta,
    )  # fmt: skip


def test_settle_time_of_a_constructed_error_trace():
    """The move ends at sample 10; the error enters ±20 counts at 25, leaves at 30 for one sample, re-enters at 31
    and stays: with a 10 ms hold (10 samples at 1 kHz) it settled at 31, 21 ms after the move end."""
    err = [500.0] * 10 + [100.0] * 15 + [5.0] * 5 + [25.0] + [-19.0] * 40
    res = _constructed(err, move_end=10, end=41, hold=0.01)
    s = segment_metrics(res).segments[0]
    assert s.settled is True and s.settle_time_s == pytest.approx(0.021)
    assert s.peak_error_counts[3] == pytest.approx(500.0) and s.peak_error[3] == pytest.approx(500 * 1e-7)
    assert s.wait_s == pytest.approx(0.031) and s.duration_s == pytest.approx(0.041)
    # a window one count tighter never holds: -19 counts is outside ±18
    assert segment_metrics(res, in_position_counts=18.0).segments[0].settled is False
    # the error at the move end already inside and staying: 0
    ok = _constructed([500.0] * 10 + [3.0] * 30, move_end=10, end=20, hold=0.01)
    assert segment_metrics(ok).segments[0].settle_time_s == 0.0


def test_the_runners_waits_agree_with_the_metric(pick_place, tmp_path):
    sc = _seq(pick_place, servo=ServoConfig(law="decoupled_feedforward"))
    res = simulate(sc)
    sm = segment_metrics(res)
    assert isinstance(sm, SequenceMetrics) and len(sm.segments) == len(pick_place.segments)
    rate = RATE
    for s, row in zip(sm.segments, res.metadata["sequence"]["segments"]):
        if row["settle_checked"]:
            assert s.settled and row["in_position"] == row["end"]
            assert s.settle_time_s == pytest.approx((row["in_position_entry"] - row["move_end"]) / rate, abs=1e-12)
            assert s.wait_s == pytest.approx(s.settle_time_s + 0.05, abs=1e-12)  # in position after the hold
        e = res.error[row["start"] : row["move_end"]]
        assert s.peak_error == pytest.approx(tuple(np.abs(e).max(axis=0)))
    assert sm.cycle_time_s == pytest.approx(res.t[-1]) and sm.cycle_time_s > sm.planned_cycle_time_s
    # a saved result keeps the segment table and the wafer's events
    back = load_result(res.save(tmp_path / "run.npz"))
    assert back.metadata["sequence"] == json.loads(json.dumps(res.metadata["sequence"]))
    assert [e.kind for e in back.events if e.kind.startswith("wafer")] == ["wafer_picked", "wafer_placed"]
    assert segment_metrics(back).as_dict() == sm.as_dict()


def test_a_timeout_flagged_or_an_error(pick):
    res = simulate(_seq(pick, **IDEAL, in_position=InPosition(counts=1e-6, timeout=0.01)))
    rows = res.metadata["sequence"]["segments"]
    assert [r["timed_out"] for r in rows] == [True, True, False]
    assert [r["wait_s"] for r in rows[:2]] == [0.01, 0.01]
    assert sum(e.kind == "in_position_timeout" for e in res.events) == 2
    from scaralab.sim import InPositionTimeout

    with pytest.raises(InPositionTimeout, match=r"'pick foup1:5 / extend' not in position 0.01 s after its move") as e:
        simulate(_seq(pick, **IDEAL, in_position=InPosition(counts=1e-6, timeout=0.01, on_timeout="error")))
    assert e.value.result.metadata["partial"] is True


def test_a_diverged_sequence_carries_its_partial_result(pick):
    kick = Conditions(disturbance=Disturbances(elbow=AxisDisturbance(step=3000.0, step_time=0.8)), **IDEAL_SENSING)
    with pytest.raises(SimulationDiverged, match=r"diverged at t = 0.8\d* s: elbow velocity") as e:
        simulate(_seq(pick, servo=IDEAL["servo"], conditions=kick))
    res = e.value.result
    assert res.metadata["partial"] and res.events[-1].kind == "diverged"
    assert res.t[-1] == pytest.approx(e.value.result.events[-1].time - 1 / RATE)


def test_what_a_sequence_cannot_continue_exactly_is_refused(pick):
    with pytest.raises(ParameterError, match=r"conditions.delay_samples = 2: .* at most 1 servo sample"):
        _seq(pick, conditions=Conditions(delay_samples=2))
    with pytest.raises(ParameterError, match="duration = 2.0 s: a transfer sequence lasts its plan"):
        _seq(pick, duration=2.0)
    with pytest.raises(ParameterError, match="segment by segment"):  # the uncut paths refuse a sequence
        prepare_run(_seq(pick))


# ---- scenario files -------------------------------------------------------------------------------------------

_BODY = """
name = "t"
[robot]
preset = "paper"
[trajectory]
kind = "sequence"
stations = "{stations}"
sequence = "pick foup1:5"
"""


def _file(tmp_path, extra="", *, replace=None):
    text = _BODY.format(stations=FAB.as_posix())
    if replace:
        text = text.replace(*replace)
    path = tmp_path / "s.toml"
    path.write_text(text + extra)
    return path


def test_the_example_scenario_loads_as_a_sequence():
    sc = load_scenario(EXAMPLE)
    assert isinstance(sc, SequenceScenario)
    assert [s.label for s in sc.plan.steps] == ["pick foup1:5", "place chamber_a"]
    assert sc.plan.wafer.diameter == 0.3 and sc.in_position == InPosition()
    assert sc.mismatch.payload_known and sc.servo.law == "decoupled_feedforward"


@pytest.mark.parametrize(
    "extra, replace, match",
    [
        ("bogus = 1\n", None, r"trajectory.bogus: is not a known key \(known: in_position, kind, mu"),
        ("nominal_knows_payload = false\n", None, r"nominal_knows_payload: .*\[mismatch\] payload_known"),
        ("wafer = -1\n", None, r"trajectory.wafer = -1.0 mm: must be a diameter in mm >= 0"),
        ("mu = 0\n", None, r"trajectory.mu = 0.0: must be a friction coefficient > 0"),
        ("stretch = 1\n", None, r"trajectory.stretch = 1: must be true or false"),
        ('[trajectory.in_position]\nafter = ["lunch"]\n', None, r"trajectory.in_position.after .*'lunch' is not a"),
        ("[trajectory.in_position]\ncount = 3\n", None, r"trajectory.in_position.count"),
        ("[trajectory.in_position]\ntimeout = 0\n", None, r"trajectory.in_position.timeout"),
        ("[payload]\nwafer = 300\n", None, r"payload: cannot be given with a transfer sequence"),
        ("[conditions]\ndelay_samples = 3\n", None, r"conditions.delay_samples = 3: .* at most 1"),
        ("[safety]\nquick_stop_time = 1.0\n", None, r"safety: drive safety functions are not supported"),
        ("", ('sequence = "pick foup1:5"', 'sequence = "pick foup1:99"'), r"trajectory.sequence = 'pick foup1:99': .*"),
        ("", ('sequence = "pick foup1:5"', "sequence = 5"), r"trajectory.sequence = 5: must be steps"),
        ("", (FAB.as_posix(), "nowhere.toml"), r"nowhere.toml"),
    ],
)
def test_bad_sequence_keys_give_clear_errors(tmp_path, extra, replace, match):
    with pytest.raises(ConfigFileError, match=match):
        load_scenario(_file(tmp_path, extra, replace=replace))


def test_stations_path_is_relative_to_the_scenario_file(tmp_path):
    (tmp_path / "st").mkdir()
    (tmp_path / "st" / "fab.toml").write_text(FAB.read_text())
    sc = load_scenario(_file(tmp_path, replace=(FAB.as_posix(), "st/fab.toml")))
    assert isinstance(sc, SequenceScenario) and sc.plan.cycle_time > 1.0


# ---- command line ---------------------------------------------------------------------------------------------


def test_cli_simulate_runs_the_example_and_saves_the_segments(tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(app, ["simulate", str(EXAMPLE), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "pick foup1:5 / lift" in res.output and "place chamber_a / lower" in res.output
    assert "simulated (in-position waits included)" in res.output and "wafer_picked" in res.output
    seg = json.loads((out / "segments.json").read_text())
    assert len(seg["segments"]) == 7 and seg["cycle_time_s"] > seg["planned_cycle_time_s"]
    assert all(s["settled"] for s in seg["segments"] if s["phase"] in ("extend", "lift", "lower"))
    back = load_result(out / "result.npz")
    assert back.metadata["sequence"]["cycle_time_s"] == seg["cycle_time_s"]
    assert isinstance(back.events[0], Event)


def test_cli_plan_simulate(tmp_path):
    out = tmp_path / "plan"
    args = ["plan", str(FAB), "--sequence", "pick foup1:5", "--simulate", "--controller", "decoupled_feedforward"]
    res = runner.invoke(app, [*args, "--out", str(out), "--in-position-counts", "30"])
    assert res.exit_code == 0, res.output
    assert "cycle time" in res.output and "pick foup1:5 / retract" in res.output and "±30 counts" in res.output
    assert {p.name for p in out.iterdir()} >= {"result.npz", "metrics.json", "segments.json"}
    bad = runner.invoke(app, [*args[:-1], "pid"])
    assert bad.exit_code == 2 and "--controller = 'pid'" in bad.output
