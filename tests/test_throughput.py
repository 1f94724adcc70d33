"""The throughput study (scaralab.cycle): the search against scans, a found move re-run by ``simulate``, the cycle
and its report, the refusals (tolerance, reach, schedule)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from scaralab.cli.app import app
from scaralab.cycle import (
    MoveRunner,
    ThroughputSpec,
    default_schedule,
    find_move,
    moves_of,
    robustness,
    schedule_of,
    throughput,
)
from scaralab.cycle.report import write_report
from scaralab.cycle.search import Candidate, search_steps
from scaralab.errors import InfeasibleToleranceError, ParameterError, ScheduleError
from scaralab.io.scenario_file import load_scenario
from scaralab.io.stations_file import load_stations
from scaralab.model.kinematics import forward_kinematics
from scaralab.sim import simulate
from scaralab.sim.simulate import Scenario
from scaralab.trajectory import plan_transfer
from scaralab.trajectory.base import time_scaled
from scaralab.trajectory.stations import Station, StationKind, StationMap, UnreachableStationError

ROOT = Path(__file__).resolve().parents[1]
FAB = ROOT / "examples" / "stations" / "fab.toml"
SCENARIO = ROOT / "examples" / "throughput" / "scenario.toml"
#: a coarse search for the tests: the cycle's moves in a few rounds
QUICK = dict(coarse=4, refine=3, rel_tol=0.05, max_widen=1)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def layout():
    return load_stations(FAB)


# --- the search on a synthetic feasible set (no simulation) -----------------------------------------------------


def _drive(spec: ThroughputSpec, feasible, reason: str = "tolerance"):
    """Run search_steps against ``feasible(k)``; returns (result, every scale asked for)."""
    move = SimpleNamespace(label="synthetic", planned_duration=1.0)
    runner = SimpleNamespace(spec=spec, move=move)
    gen = search_steps(runner)
    asked, scales = [], gen.send(None)
    while True:
        asked += scales
        cands = [Candidate(k, k, feasible(k), "" if feasible(k) else reason, 0.5, 0.0,
                           1e-6 if feasible(k) else 80e-6 / (1.0 + k), 1e-6, k, "elbow") for k in scales]  # fmt: skip
        try:
            scales = gen.send(cands)
        except StopIteration as stop:
            return stop.value, asked


@pytest.mark.parametrize(
    "boundary, island",
    [(0.777, None), (0.6, (0.66, 0.7)), (1.9, (2.0, 2.2)), (0.1, None), (6.0, None)],
    ids=["monotone", "infeasible-island-in-bracket", "island-above", "below-the-range", "above-the-range"],
)
def test_search_brackets_the_fastest_feasible_scale(boundary, island):
    spec = ThroughputSpec()

    def feasible(k):
        return k >= boundary and not (island is not None and island[0] < k < island[1])

    res, asked = _drive(spec, feasible)
    assert feasible(res.found.scale)
    assert boundary <= res.found.scale <= boundary * (1 + spec.rel_tol)
    lo, hi = res.bracket
    assert not feasible(lo) and lo < boundary and (hi - lo) <= spec.rel_tol * hi
    assert res.found.scale == min(k for k in asked if feasible(k))


def test_search_keeps_the_fastest_feasible_point_of_the_first_bracket():
    # feasible on [0.5, 0.52] and from 0.9 on: the coarse grid (0.3 … 1, ratio 1.35) misses the narrow island
    # except where a grid point falls in it; the answer is the fastest feasible scale it met, never a slower one
    spec = ThroughputSpec()
    grid = np.geomspace(spec.scale_min, spec.scale_max, spec.coarse)

    def feasible(k):
        return 0.5 <= k <= 0.52 or k >= 0.9

    res, _ = _drive(spec, feasible)
    first = min(k for k in grid if feasible(k))
    assert res.found.scale <= first and feasible(res.found.scale)


def test_search_refuses_a_tolerance_met_at_no_scale():
    spec = ThroughputSpec(max_widen=1)
    with pytest.raises(InfeasibleToleranceError) as info:
        _drive(spec, lambda k: False)
    err = info.value
    # the floor: the smallest error held over every scale tried, at the slowest (the scan widened once)
    ratio = (spec.scale_max / spec.scale_min) ** (1 / (spec.coarse - 1))
    slowest = spec.scale_max * ratio**spec.widen
    assert err.direction == "plane" and err.axis == "elbow" and err.floor == pytest.approx(80e-6 / (1 + slowest))
    assert "no duration meets the plane tolerance 50 µm" in str(err) and "synthetic" in str(err)


# --- a move simulated -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def extend_move(scenario, layout):
    stations, options = layout
    spec = ThroughputSpec(plane_tolerance=10e-6)  # tight enough that the tolerance, not the current, limits it
    plan = plan_transfer(scenario.robot, stations, "pick chamber_a, place chamber_a", wafer=spec.wafer,
                         options=options)  # fmt: skip
    move = next(m for m in moves_of(plan.trajectory) if m.label == "pick chamber_a / extend")
    runner = MoveRunner(scenario, spec, move)
    return runner, find_move(runner)


def test_found_move_is_within_one_percent_of_a_scan(extend_move):
    runner, res = extend_move
    k = res.found.scale
    assert res.limit == "tolerance" and res.found.feasible
    # a scan over the whole range (9 % spacing) and a fine one just below the answer (0.4 % spacing). Near the
    # boundary the settling error jitters by a few per cent (quantised encoders, friction at rest), so single
    # feasible scales can lie just below it (docs/throughput.md, "Accuracy"): faster by more than 1 % there must be
    # no two neighbouring feasible scales of the fine scan, and nothing feasible in the coarse one below 0.95 k
    coarse_k = np.geomspace(0.3, 2.5, 24)
    fine_k = np.linspace(0.95 * k, k, 13, endpoint=False)
    scan = runner.run(np.concatenate([coarse_k, fine_k]))
    coarse, fine = scan[:24], scan[24:]
    assert not [c.scale for c in coarse if c.feasible and c.scale < 0.95 * k]
    pairs = [(a.scale, b.scale) for a, b in zip(fine, fine[1:]) if a.feasible and b.feasible and b.scale < 0.99 * k]
    assert not pairs, f"feasible scales faster than the found {k:.4g} by more than 1 %: {pairs}"
    assert any(c.feasible for c in scan if c.scale > k)  # the scan sees the feasible side too
    # the error held falls as the move slows down (the monotonicity the bracketing relies on), on the coarse scan
    held = sorted((c for c in coarse if c.reason in ("", "tolerance")), key=lambda c: c.scale)
    errors = [c.plane_error for c in held]
    assert len(errors) >= 10 and all(b <= a * 1.15 for a, b in zip(errors, errors[1:]))


def test_found_move_meets_the_tolerance_when_simulated(scenario, extend_move):
    runner, res = extend_move
    spec, k = runner.spec, res.found.scale
    traj = time_scaled(runner.move.trajectory, k)
    window_end = traj.duration + spec.settle_window
    run = simulate(Scenario(robot=scenario.robot, trajectory=traj, servo=scenario.servo,
                            conditions=scenario.conditions, mismatch=scenario.mismatch, seed=scenario.seed,
                            duration=window_end + spec.dwell + 0.01))  # fmt: skip
    assert not [e for e in run.events if e.kind == "current_limit"]
    target = forward_kinematics(scenario.robot, traj.sample(traj.duration).q[:3])[:2]
    err = np.linalg.norm(forward_kinematics(scenario.robot, run.q[:, :3])[:, :2] - target, axis=-1)
    rate = scenario.servo.servo_rate_hz
    hold = int(math.ceil(spec.dwell * rate - 1e-9))
    starts = [n for n in range(int(round(traj.duration * rate)), int(window_end * rate) + 1)
              if np.all(err[n : n + hold + 1] <= spec.plane_tolerance)]  # fmt: skip
    assert starts, "the found move is not in position within the window"
    # 1 % faster it is not (the bracket's other end fails)
    lo = res.bracket[0]
    assert lo < k and (k - lo) <= spec.rel_tol * k
    assert not runner.run([lo])[0].feasible


# --- the cycle --------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_study(scenario, layout):
    spec = ThroughputSpec(schedule="foup1 -> chamber_a", **QUICK)
    return throughput(layout, scenario, spec)


def test_cycle_is_the_sum_of_the_moves_until_in_position(small_study):
    res = small_study
    assert res.schedule.route == ("foup1", "chamber_a") and not res.schedule.closed
    labels = [m.label for m in res.moves]
    assert labels == [
        "pick foup1 / extend",
        "pick foup1 / lift",
        "pick foup1 / retract",
        "place chamber_a / approach",
        "place chamber_a / extend",
        "place chamber_a / lower",
        "place chamber_a / retract",
    ]
    times = [m.time for m in res.moves]
    assert res.cycle_time == pytest.approx(sum(times))
    assert res.wafers_per_hour == pytest.approx(3600.0 / sum(times))
    for m in res.moves:  # in position after the move's end, within the settle window plus the dwell
        assert m.duration <= m.time <= m.duration + res.spec.settle_window + res.spec.dwell + 1e-9
        assert m.found.current_ratio < 1.0 and m.found.slip_ratio <= 1.0
    rows = res.timeline()
    assert rows[0]["start_s"] == 0.0 and rows[-1]["in_position_s"] == pytest.approx(res.cycle_time)
    assert all(a["in_position_s"] == pytest.approx(b["start_s"]) for a, b in zip(rows, rows[1:]))
    lift = next(r for r in rows if r["phase"] == "lift")
    assert lift["axes"] == ["z"]
    assert res.critical(3)[0].time == max(times)


def test_robustness_and_report(small_study, scenario, tmp_path):
    rob = robustness(small_study, scenario, samples=3, seed=2, horizon=0.05)
    assert rob.samples == 3 and rob.needed_samples == 1000 and rob.quantile_is_max
    assert rob.cycle_times.shape == (3,) and np.all(rob.cycle_times > 0)
    assert 0.0 <= rob.miss_share <= 1.0 and rob.cycle_margin >= 0.0
    assert rob.cycle_margin == pytest.approx(max(0.0, rob.cycle_times.max() - small_study.cycle_time))
    assert rob.slip_margin == pytest.approx(sum(m.slip_margin for m in rob.moves)) and rob.slip_margin >= 0.0
    for m, found in zip(rob.moves, small_study.moves):
        assert (m.slip_margin > 0) == (m.slip_ratio > 1.0)
        if not found.move.carrying:
            assert m.slip_ratio == 0.0
    paths = write_report(tmp_path / "out", small_study, robustness=rob, inputs={"stations": "fab.toml"})
    names = {p.relative_to(tmp_path / "out").as_posix() for p in paths}
    assert {"report.html", "report.md", "throughput.json", "moves.csv", "figures/timeline.png",
            "figures/scan.png", "figures/robustness.png"} <= names  # fmt: skip
    doc = json.loads((tmp_path / "out" / "throughput.json").read_text())
    assert doc["result"]["wafers_per_hour"] == pytest.approx(small_study.wafers_per_hour)
    assert len(doc["result"]["moves"]) == len(small_study.moves)
    assert "data:image/png;base64," in (tmp_path / "out" / "report.html").read_text()


def test_current_and_slip_fractions_leave_a_margin(small_study, scenario):
    lift = next(m for m in small_study.moves if m.move.phase == "lift" and m.limit == "slip")
    k, ratio = lift.found.scale, lift.found.slip_ratio
    assert 0.5 < ratio <= 1.0  # the found lift is slip-limited (on the coarse search of these tests)
    spec = replace(small_study.spec, slip_fraction=0.5 * ratio)
    again = MoveRunner(scenario, spec, lift.move).run([k])[0]
    assert again.slip_ratio == pytest.approx(ratio) and not again.feasible and again.reason == "slip"
    spec = replace(small_study.spec, current_fraction=0.5 * lift.found.current_ratio)
    assert MoveRunner(scenario, spec, lift.move).run([k])[0].reason == "current"


def test_a_tolerance_no_speed_meets_is_refused(scenario, layout):
    spec = ThroughputSpec(schedule="foup1 -> chamber_a", z_tolerance=1e-9, coarse=3, scale_max=2.0, max_widen=0)
    with pytest.raises(InfeasibleToleranceError) as info:
        throughput(layout, scenario, spec)
    err = info.value
    assert err.direction == "z" and err.floor > err.tolerance and err.axis in ("shoulder", "elbow", "wrist", "z")
    assert "no duration meets the z tolerance 0.001 µm" in str(err) and "µm" in str(err)


# --- bad input --------------------------------------------------------------------------------------------------


def test_schedules(layout):
    stations, _ = layout
    s = schedule_of("foup1 -> aligner -> chamber_a, chamber_a -> foup1", stations, slot=5)
    assert s.route == ("foup1", "aligner", "chamber_a", "foup1") and s.closed
    assert s.sequence(stations) == ("pick foup1:5, place aligner, pick aligner, place chamber_a, pick chamber_a, "
                                    "place foup1:5")  # fmt: skip
    assert default_schedule(stations) == "foup1 -> aligner -> loadlock -> chamber_a -> foup1"
    bad = {
        "foup1 -> aligner -> chamber_a -> aligner": "runs in a cycle that never returns to its start foup1: "
        "aligner -> chamber_a -> aligner",
        "foup1 -> aligner, chamber_a -> loadlock": "no path from foup1 to the transfer chamber_a -> loadlock",
        "foup1 -> nowhere": "station 'nowhere' is not in the layout",
        "foup1 -> aligner, foup1 -> loadlock": "station foup1 has two successors",
        "foup1 -> foup1": "a station to itself",
        "foup1 ->": "expected 'FROM -> TO'",
        " , ": "the schedule is empty",
    }
    for text, words in bad.items():
        with pytest.raises(ScheduleError, match=words.replace("(", r"\(").replace(")", r"\)")):
            schedule_of(text, stations)
    with pytest.raises(ScheduleError, match="slots 1..25"):
        schedule_of("foup1 -> aligner", stations, slot=26)


def test_a_station_out_of_reach_is_refused_before_any_run(scenario):
    far = StationMap((Station("foup1", StationKind.FOUP, math.pi / 2, 0.62, 0.04, 25, 0.01),
                      Station("far", StationKind.CHAMBER, 0.0, 0.90, 0.12)))  # fmt: skip
    with pytest.raises(UnreachableStationError, match="station far .* radius 0.9 m is unreachable"):
        throughput(far, scenario, ThroughputSpec(schedule="foup1 -> far"))


def test_spec_is_checked():
    with pytest.raises(ParameterError) as info:
        ThroughputSpec(plane_tolerance=0.0, scale_max=0.1, coarse=2)
    text = str(info.value)
    assert "plane_tolerance = 0.0: must be a finite length > 0 [m]" in text
    assert "scale_max = 0.1: must be finite and > scale_min" in text and "coarse = 2" in text


def test_cli_refuses_a_bad_schedule_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["throughput", str(FAB), "--scenario", str(SCENARIO), "--out", str(out),
                                   "--schedule", "foup1 -> aligner -> chamber_a -> aligner"])  # fmt: skip
    assert res.exit_code == 2
    assert "runs in a cycle" in res.output
    assert not any(out.rglob("*")) if out.exists() else True
    unused = replace(ThroughputSpec(), schedule="")  # the spec's default schedule is the layout's
    assert unused.schedule == ""


def test_controllers_compared_at_equal_robustness_share_the_tuned_gains(scenario, layout, tmp_path):
    """``gains="tuned"``: every controller tuned to one spec (the reproduction's tunings, its fairness rule: the two
    cascades share the tuned feedback gains), each certified, then the same cycle searched for each; the report
    states the gains and the margins."""
    from scaralab.cycle import compare_controllers
    from scaralab.cycle.study import controller_servo, tuned_controllers
    from scaralab.tuning import tune
    from scaralab.tuning.spec import PlantSet, TuningSpec

    tspec = TuningSpec(plants=PlantSet(elbow_deg=(0.0, 150.0), wrist_deg=(0.0,), payloads_kg=(0.0,)),
                       delay_samples=scenario.conditions.delay_samples)  # fmt: skip
    pair = ("independent", "decoupled_feedforward")
    cache = tmp_path / "tunings"
    servos, tuned = tuned_controllers(scenario, tspec, cache=cache, controllers=pair)
    direct = tune(scenario, tspec, law="independent", cache=cache)  # the same tuning, read back
    assert direct.from_cache and tuned["cascade"].config.cascade == direct.config.cascade
    ind, dec = servos["independent"].cascade, servos["decoupled_feedforward"].cascade
    assert ind == dec  # the pair differs only in the decoupling
    assert servos["independent"].law == "independent" and servos["decoupled_feedforward"].law == pair[1]
    assert ind.shoulder.speed_p == direct.config.cascade.shoulder.speed_p  # tuned, not Table 2
    assert ind.shoulder != controller_servo("independent", scenario.robot, scenario.servo).cascade.shoulder
    assert ind.shoulder.velocity_feedforward == 1.0
    spec = ThroughputSpec(schedule="foup1 -> chamber_a", **QUICK)
    comp = compare_controllers(layout, scenario, spec, controllers=pair, gains="tuned", tuning_spec=tspec,
                               cache=cache)  # fmt: skip
    assert comp.gains == "tuned" and set(comp.results) == set(pair) and not comp.failures
    for name in pair:
        for a in ("shoulder", "elbow", "wrist"):
            m = comp.margins[name][a]
            assert m["passed"] and m["gm_db"] >= tspec.axis(0).min_gain_margin_db - 1e-9
    assert comp.saved_per_cycle(pair[1]) == pytest.approx(
        comp.results[pair[0]].cycle_time - comp.results[pair[1]].cycle_time
    )
    paths = write_report(tmp_path / "out", comp.results[pair[0]], comparison=comp, inputs={"stations": "fab.toml"})
    md = next(p for p in paths if p.name == "report.md").read_text()
    assert "tuned by scaralab.tune to the same specification" in md and "GM [dB] / PM [deg] / M_s" in md
    assert json.loads((tmp_path / "out" / "throughput.json").read_text())["comparison"]["gains"] == "tuned"
    with pytest.raises(ValueError, match="gains = 'best': must be 'table2' or 'tuned'"):
        compare_controllers(layout, scenario, spec, controllers=pair, gains="best")
