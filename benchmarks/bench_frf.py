"""Tuning from a measured FRF (issue 20, item 3): what one measurement costs and how close it is to the model.

On ``examples/scenarios/shoulder_180_independent.toml`` (the paper robot, Table 2's cascade, 4 kHz servo, 16 kHz
simulated current loops, 4·10⁶-count encoders) with one servo sample of delay and Coulomb/Stribeck friction off
(the linearisation leaves it out; ``friction_on`` measures what it does), at elbow 60°, wrist −30° and at the
extended pose, the three rotary axes, with :func:`scaralab.measure_frf`'s defaults (8 random-phase realisations of a
60-line multisine, 2048 samples a period, two transient periods each: 12.3 s simulated):

* ``measure``: the wall time of one measurement (median over the six), against one plain ``simulate`` of the same
  12.3 s hold in the same process (the ratio is what travels between machines); the worst |Δ| [dB] and |Δ∠| [deg]
  of the measured plant to :func:`scaralab.analysis.frf.analytic_plant` up to f_servo/8 on the lines with coherence
  > 0.9, and how many lines that is;
* ``extended_wrist_one_transient_period``: the extended pose's wrist with one transient period per realisation
  (Table 2's loop has a pole at |z| = 0.9993 there: its ringing outlasts one period);
* ``friction_on``: with the scenario's friction on (the paper robot's LuGre model), a shorter measurement (4 A,
  40 lines, 1024 samples a period: 6.1 s) held still (against the linearisation with the friction left out, and
  with its linearisation at rest) and with the three rotary axes drifting at 0.1 rad/s (against the linearisation
  of sliding axes: :func:`scaralab.analysis.frf.analytic_plant_of`);
* ``simulated_margins``: :func:`scaralab.tuning.frd.simulated_margins` at elbow 60°, wrist −30° (4 A, 40 lines:
  with the defaults a phase crossover at 1.6–1.8 kHz lies in a band of low coherence and is refused) against
  ``loop_analysis``;
* ``frd_tuning``: ``tune_from_frd`` on the six FRDs (default spec, delay 1), checked by the exact loop analysis at
  the measured poses and at the folded pose (not measured).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCENARIO = HERE.parent / "examples" / "scenarios" / "shoulder_180_independent.toml"
AXES = ("shoulder", "elbow", "wrist")


def run() -> dict:
    from scaralab import simulate
    from scaralab.analysis.frf import (
        _constant_scenario,
        analytic_plant,
        analytic_plant_of,
        measure_frf,
        model_difference,
    )
    from scaralab.analysis.loops import loop_analysis
    from scaralab.io import load_scenario
    from scaralab.tuning import TuningSpec
    from scaralab.tuning.frd import simulated_margins, tune_from_frd

    sc = load_scenario(SCENARIO)
    sc = dataclasses.replace(sc, conditions=sc.conditions.model_copy(update={"delay_samples": 1, "friction": False}))
    z = 0.1
    poses = {"elbow 60, wrist -30": [0.0, math.radians(60), math.radians(-30), z], "extended": [0.0, 0.0, 0.0, z]}
    measure_frf(sc, pose=poses["extended"], axis="wrist")  # warm: the loop variant loaded
    rows, frds, walls = [], [], []
    for pname, q in poses.items():
        for a in AXES:
            t = time.perf_counter()
            m = measure_frf(sc, pose=q, axis=a)
            walls.append(time.perf_counter() - t)
            db, deg, n = model_difference(m, analytic_plant(sc, q, a, m.frequencies), f_max_hz=m.servo_rate_hz / 8)
            rows.append({"pose": pname, "axis": a, "worst_db": db, "worst_deg": deg, "lines": n,
                         "lines_below_fs8": int(np.sum(m.frequencies_hz <= m.servo_rate_hz / 8)),
                         "engine_s": m.metadata["wall_s"]})  # fmt: skip
            frds.append(m)
    q_ext = poses["extended"]
    m1 = measure_frf(sc, pose=q_ext, axis="wrist", transient_periods=1)  # one transient period: the ringing stays
    one_transient = dict(zip(("worst_db", "worst_deg", "lines"),
                             model_difference(m1, analytic_plant(sc, q_ext, "wrist", m1.frequencies),
                                              f_max_hz=m1.servo_rate_hz / 8)))  # fmt: skip
    simulated = frds[0].metadata["simulated_s"]
    ref = []
    for _ in range(3):
        t = time.perf_counter()
        simulate(_constant_scenario(sc, np.array(poses["extended"]), simulated))
        ref.append(time.perf_counter() - t)
    fr = dataclasses.replace(sc, conditions=sc.conditions.model_copy(update={"friction": True}))
    friction = []
    short = dict(samples_per_period=1024, n_lines=40, f_max=600.0, amplitude=4.0, seed=3)  # 6.1 s simulated
    for a in AXES:
        q = poses["elbow 60, wrist -30"]
        row = {"axis": a, "measurement": short}
        for how, drift in (("held", None), ("drifting", [0.1, 0.1, 0.1, 0.0])):
            m = measure_frf(fr, pose=q, axis=a, drift=drift, **short)
            fs8 = m.servo_rate_hz / 8
            row[how] = dict(zip(("worst_db", "worst_deg", "lines"),
                                model_difference(m, analytic_plant_of(fr, m), f_max_hz=fs8)))  # fmt: skip
            if drift is None:  # the bristles' linearisation at rest, every axis: what a stuck LuGre axis would be
                rest = analytic_plant(fr, q, a, m.frequencies, friction="rest")
                row[how]["rest_reading_worst_db"] = model_difference(m, rest, f_max_hz=fs8)[0]
            else:
                row[how].update(drift=drift, span_rad=m.metadata["drift_span"][:3],
                                slowest=m.metadata["slowest_drift_speed"])  # fmt: skip
        friction.append(row)
    q = poses["elbow 60, wrist -30"]
    sm = simulated_margins(sc, pose=q, amplitude=4.0, n_lines=40)  # defaults: refused (a crossover at 1.6 kHz)
    la = loop_analysis(sc, pose=q)
    margins = [{"axis": a, "simulated_gm_db": s.gain_margin_db, "model_gm_db": la.axes[a].gain_margin_db,
                "simulated_pm_deg": s.phase_margin_deg, "model_pm_deg": la.axes[a].phase_margin_deg,
                "simulated_ms": s.peak_sensitivity, "model_ms": la.axes[a].peak_sensitivity}
               for a, s in sm.items()]  # fmt: skip
    t = time.perf_counter()
    res = tune_from_frd(sc, frds, TuningSpec(delay_samples=1))
    tune_s = time.perf_counter() - t
    checked = {}
    for pname, pq in {**poses, "folded (not measured)": "folded"}.items():
        la = loop_analysis(res.config, sc.robot, pq, conditions=sc.conditions, delay_samples=1)
        checked[pname] = {
            "stable": la.stable,
            **{
                a: {
                    "gm_db": la.axes[a].gain_margin_db,
                    "pm_deg": la.axes[a].phase_margin_deg,
                    "ms": la.axes[a].peak_sensitivity,
                }
                for a in AXES
            },
        }
    ok = all(c["stable"] and all(c[a]["gm_db"] >= 8 and c[a]["pm_deg"] >= 45 and c[a]["ms"] <= 1.6 for a in AXES)
             for k, c in checked.items() if "not measured" not in k)  # fmt: skip
    med = float(np.median(walls))
    return {
        "benchmark": "frf",
        "target": "measured plant within 1 dB / 5 deg of the linearisation up to f_servo/8 where coherence > 0.9; "
        "FRD-tuned gains meet the spec on the model at the measured poses",
        "measure": {
            "median_s": med,
            "min_s": float(np.min(walls)),
            "max_s": float(np.max(walls)),
            "simulated_s": simulated,
            "plain_simulate_s": float(np.median(ref)),
            "ratio_to_plain_simulate": med / float(np.median(ref)),
            "rows": rows,
        },  # fmt: skip
        "extended_wrist_one_transient_period": one_transient,
        "friction_on": friction,
        "simulated_margins": margins,
        "frd_tuning": {"wall_s": tune_s, "evaluations": res.evaluations, "axes": res.rows()[:3], "model": checked},
        "pass": ok
        and all(r["worst_db"] < 1.0 and r["worst_deg"] < 5.0 for r in rows)
        and all(r["drifting"]["worst_db"] < 1.0 and r["drifting"]["worst_deg"] < 5.0 for r in friction),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2, default=str))
