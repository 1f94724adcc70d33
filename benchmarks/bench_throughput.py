"""Throughput study speed and the search's accuracy (issue "Wafers per hour: the fastest transfer that still
settles, found in closed loop").

Cases:

* ``study`` — the full throughput study of ``examples/stations/fab.toml`` with one controller
  (``examples/throughput/scenario.toml``: the decoupled cascade under realistic conditions): ``scaralab.throughput``
  of the layout's default schedule (FOUP → aligner → load lock → chamber → FOUP, 28 moves), the robustness re-run
  (16 draws of model error and payload) and the report written; wall and CPU seconds, the number of runs. Target:
  ≤ 60 s on 2 cores. A 3 s cascade run with simulated current loops (``benchmarks/scenarios/cascade_full.toml``)
  is timed in the same process beforehand as the machine's yardstick (``reference_run_s``); the load average is
  recorded (the machine is shared).
* ``dense_scan`` — one move (``pick chamber_a / extend``, a 10 µm plane tolerance, so that the tolerance limits
  it): the search's answer against a dense scan of 0.5 % log spacing over 0.3 … 2.5; the true minimum is the
  fastest scale of the scan from which it stays feasible over the next 1 % (near the boundary the settling error
  jitters by a few per cent, so single scales just below it pass: the fastest feasible scale of the scan is
  recorded too). Target: the found scale within 1 % of the true minimum. The scan's monotonicity is recorded: how
  often the feasibility changes along the scan, and how often the error held grows as the move slows down.
* ``controllers`` (left out with ``--no-compare``) — the four controllers of ``scaralab.cycle.CONTROLLERS`` on the
  same layout and conditions, with the friction-only grip (μ = 0.25) and with a vacuum grip (60 kPa on 300 mm² of
  pads): wafers per hour, the seconds per cycle each saves against the independent cascade.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
FAB = ROOT / "examples" / "stations" / "fab.toml"
SCENARIO = ROOT / "examples" / "throughput" / "scenario.toml"
YARDSTICK = HERE / "scenarios" / "cascade_full.toml"
STUDY_TARGET_S = 60.0
SCAN_TARGET = 0.01


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _study(layout, sc):
    from scaralab.cycle import ThroughputSpec, robustness, throughput
    from scaralab.cycle.report import write_report

    res, w1, c1 = _timed(lambda: throughput(layout, sc, ThroughputSpec()))
    rob, w2, c2 = _timed(lambda: robustness(res, sc, samples=16, seed=0))
    with tempfile.TemporaryDirectory() as tmp:
        _, w3, c3 = _timed(lambda: write_report(Path(tmp) / "out", res, robustness=rob))
    wall = w1 + w2 + w3
    return res, rob, {
        "median_s": wall, "min_s": wall, "max_s": wall,
        "wall_s": {"search": w1, "robustness": w2, "report": w3},
        "cpu_s": {"search": c1, "robustness": c2, "report": c3, "total": c1 + c2 + c3},
        "runs": {"search": res.runs, "robustness": 16 * len(res.moves)},
        "moves": len(res.moves),
        "cycle_time_s": res.cycle_time,
        "wafers_per_hour": res.wafers_per_hour,
        "planned_cycle_time_s": res.planned_cycle,
        "time_by_limit_s": _by_limit(res),
        "robustness": {"miss_share": rob.miss_share, "miss_by_reason": rob.miss_by_reason(),
                       "cycle_margin_s": rob.cycle_margin, "samples": rob.samples},
        "target_s": STUDY_TARGET_S,
        "pass": wall <= STUDY_TARGET_S,
    }  # fmt: skip


def _by_limit(res) -> dict:
    out: dict[str, float] = {}
    for m in res.moves:
        out[m.limit] = out.get(m.limit, 0.0) + m.time
    return out


def _dense(layout, sc):
    from scaralab.cycle import MoveRunner, ThroughputSpec, find_move, moves_of
    from scaralab.trajectory import plan_transfer

    stations, options = layout
    spec = ThroughputSpec(plane_tolerance=10e-6)
    plan = plan_transfer(sc.robot, stations, "pick chamber_a, place chamber_a", wafer=spec.wafer, options=options)
    move = next(m for m in moves_of(plan.trajectory) if m.label == "pick chamber_a / extend")
    runner = MoveRunner(sc, spec, move)
    found, w_found, _ = _timed(lambda: find_move(runner))
    n = int(np.ceil(np.log(2.5 / 0.3) / np.log(1.005))) + 1
    scales = np.geomspace(0.3, 2.5, n)
    scan, w_scan, _ = _timed(lambda: runner.run(scales))
    ok = np.array([c.feasible for c in scan])
    k_any = float(scales[ok][0]) if ok.any() else float("nan")
    # the fastest scale from which the scan stays feasible over the next 1 % of scale (a feasible region, not a
    # single scale that the settling error's jitter lets through)
    span = int(np.ceil(np.log(1.01) / np.log(1.005)))
    steady = [i for i in range(len(scales) - span) if ok[i : i + span + 1].all()]
    k_true = float(scales[steady[0]]) if steady else float("nan")
    k = found.found.scale
    err = np.array([c.plane_error for c in scan])
    tol_or_ok = np.array([c.reason in ("", "tolerance") for c in scan])
    grows = int(np.sum(np.diff(err[tol_or_ok]) > 0))
    rel = k / k_true - 1.0
    return {
        "median_s": w_found, "min_s": w_found, "max_s": w_found,
        "move": move.label,
        "planned_duration_s": move.planned_duration,
        "found_scale": k,
        "found_duration_s": found.duration,
        "found_runs": len(found.candidates),
        "limit": found.limit,
        "scan_points": int(n),
        "scan_wall_s": w_scan,
        "scan_fastest_feasible_scale": k_any,
        "scan_fastest_steadily_feasible_scale": k_true,
        "found_over_scan_minus_1": rel,
        "found_over_fastest_feasible_minus_1": k / k_any - 1.0,
        "feasibility_changes_along_scan": int(np.sum(ok[1:] != ok[:-1])),
        "held_error_increases_as_slower": grows,
        "held_error_points": int(tol_or_ok.sum()),
        "scan": [{"scale": float(s), "feasible": bool(c.feasible), "reason": c.reason,
                  "plane_error_um": c.plane_error * 1e6, "current_ratio": c.current_ratio}
                 for s, c in zip(scales, scan)],
        "target": SCAN_TARGET,
        "pass": bool(abs(rel) <= SCAN_TARGET),
    }  # fmt: skip


def _controllers(layout, sc, gains: str = "table2"):
    from scaralab.cycle import CONTROLLERS, ThroughputSpec, compare_controllers, controller_servo
    from scaralab.sim import Scenario
    from scaralab.sim.batch import warm_up
    from scaralab.trajectory import WaferGrip

    # every controller's loop variant compiled (or loaded) before the timing
    warm_up([Scenario(robot=sc.robot, trajectory=sc.trajectory, servo=controller_servo(n, sc.robot, sc.servo),
                      conditions=sc.conditions) for n in CONTROLLERS])  # fmt: skip
    out = {}
    for grip_name, grip in (("friction", WaferGrip()),
                            ("vacuum_60kPa_300mm2", WaferGrip(vacuum_pressure=60e3, pad_area=300e-6))):  # fmt: skip
        comp, wall, cpu = _timed(
            lambda: compare_controllers(layout, sc, ThroughputSpec(wafer=grip), gains=gains, cache=True)
        )
        d = comp.as_dict()
        d.update({"median_s": wall, "min_s": wall, "max_s": wall, "cpu_s": cpu,
                  "time_by_limit_s": {n: _by_limit(r) for n, r in comp.results.items()}})  # fmt: skip
        out[grip_name] = d
    return out


def run() -> dict:
    from scaralab.io import load_scenario
    from scaralab.io.stations_file import load_stations
    from scaralab.sim import simulate

    load_before = list(os.getloadavg())
    ysc = load_scenario(YARDSTICK)
    simulate(ysc)
    yard = min(simulate(ysc).metadata["wall_time_s"] for _ in range(3))
    layout = load_stations(FAB)
    sc = load_scenario(SCENARIO)
    from scaralab.cycle import ThroughputSpec, throughput

    throughput(
        layout, sc, ThroughputSpec(schedule="foup1 -> chamber_a", coarse=3, scale_max=2.0, max_widen=0, rel_tol=0.4)
    )
    _, _, study = _study(layout, sc)
    study["over_reference_run"] = study["median_s"] / yard
    results = {"study": study, "dense_scan": _dense(layout, sc)}
    if "--no-compare" not in sys.argv:
        results.update({f"controllers_{k}": v for k, v in _controllers(layout, sc).items()})
    if "--tuned" in sys.argv:  # each controller tuned to the default spec first (minutes, then the tuning cache)
        results.update({f"controllers_tuned_{k}": v for k, v in _controllers(layout, sc, "tuned").items()})
    return {
        "benchmark": "throughput",
        "target": f"full study of fab.toml with one controller <= {STUDY_TARGET_S} s on 2 cores; the found move "
        f"within {SCAN_TARGET * 100:g} % of a dense scan's minimum",
        "reference_run_s": yard,
        "load_average_before": load_before,
        "load_average_after": list(os.getloadavg()),
        "results": results,
        "pass": study["pass"] and results["dense_scan"]["pass"],
    }
