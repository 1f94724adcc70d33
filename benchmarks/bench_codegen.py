"""The C export (issue 22): what an export costs and what the exported step costs per tick.

* ``export_sil_<precision>``: ``scaralab.export_c`` of the decoupled-feedforward cascade on the folded → extended
  paper move (the headline law; 0.25 s of test vectors), then ``scaralab.codegen.run_sil`` on the whole move (3 s:
  emit, compile with ``cc -std=c99 -Wall -Wextra -Werror -pedantic -O2``, and the back-to-back run in the
  simulator's Python-level outside loop over the servo ticks, each servo period's current-loop ticks and plant
  steps in one compiled call: ``codegen/sil_plant.py``), wall seconds and CPU seconds (``total_cpu_s``, the
  compiler included), in one process after a warm-up run (numba's cache loaded). The issue's target: export +
  compile + back-to-back run of one 3 s move in three precisions ≤ 20 s on 2 cores (``export_sil_total`` for double
  and float32, ``export_sil_total_three`` below with fixed point and its advisor).
* ``step_<law>_<precision>`` (every law, and computed torque with H∞ outer loops of order 10): host time per call
  of ``<prefix>_step`` and ``<prefix>_current_step``, from a C loop (this file's ``_BENCH_C``, compiled with the
  export's flags) over the export's recorded inputs (0.25 s of the
  shoulder 0 → 180° move, 1000 servo samples, cycled 200 times), median of 7; as a ratio to the servo period
  (250 µs) and the current-loop period (62.5 µs). The issue's target: step in double ≤ 2 µs for the cascade with
  decoupling feedforward. With valgrind, ``callgrind_ir_per_step``: x86-64 instructions per call (callgrind counts
  instructions whatever the machine's load), and at an assumed 1 cycle per instruction on a 200 MHz drive MCU
  (``mcu_us_per_step``; an assumption, not a measurement: an MCU's instruction set and its float32/double FPU
  differ from the host's).
* ``fidelity_<law>_<move>`` (every law and the H∞ computed torque, both whole paper moves, realistic conditions of
  the example scenarios): the back-to-back differences of the commands (``run_sil``'s ``difference_to_peak``: max
  |C − compiled| / the signal's peak on its axis, over the axes) in double and float32, and the closed loop's peak
  tracking error of the rotary axes in float32 against double (the run's peak and the worst axis, relative);
  ``fidelity_float32_accumulators_<law>``: the same float32 differences on the shoulder move with the integrators'
  accumulators in float32 too (why the export keeps them in double). The table in docs/codegen.md.
* ``fixed_<law>`` (the fixed-point laws: the cascades and computed torque with the PID outer loop, the whole
  shoulder 0 → 180° move): ``scaralab.codegen.advise_formats`` (its wall and CPU seconds, the command bounds,
  overflows, limit cycles, the tracking cost in encoder counts, the shoulder's formats) and the back-to-back run
  of the fixed-point C in the simulator on its formats (``run_sil(..., "fixed")``: the differences from the
  compiled double step, which must be within the advisor's bound); ``step_<law>_fixed``: the fixed-point step's
  host time and callgrind count as above; ``export_sil_fixed``: export + compile + back-to-back run of the folded
  move on given formats (the advisor's own time, two runs of the emulation, is ``advise_s``);
  ``export_sil_total_three``: the issue's target in three precisions, double + float32 + the advisor + fixed
  (also in CPU seconds, ``cpu_s``: what the wall would be on idle cores); ``fixed_decoupled_feedforward_deadband``:
  the same with the integrators' input dead bands, for the standstill (``standstill`` in every ``fixed_*`` entry:
  ``FormatAdvice.standstill``); ``fixed_computed_torque_hinf``, ``step_computed_torque_hinf_fixed``: the same for
  computed torque with the H∞ outer loops (order 10 on the rotary axes, state-space blocks in fixed point).
  ``python benchmarks/bench_codegen.py --fixed`` (or ``--standstill``, ``--total``, ``--hinf-fixed``) runs these
  entries alone and merges them into the results file, with the machine and its load average.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import scaralab
from scaralab.codegen import C_FLAGS, advise_formats, export_c, find_compiler, run_sil
from scaralab.control import ServoConfig
from scaralab.experiments.paper import paper_moves
from scaralab.sim import Scenario

MCU_HZ = 200e6
MCU_CPI = 1.0
SERVO_PERIOD_S = 250e-6
CURRENT_PERIOD_S = 62.5e-6
STEP_TARGET_US = 2.0
EXPORT_TARGET_S = 20.0
PASSES = 200
#: the laws with a fixed-point export
FIXED_LAWS = ("independent", "decoupled_feedforward", "computed_torque")

_BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "scaralab_servo.h"

static double num(FILE *f) { double x; int c;
    while ((c = fgetc(f)) == '#') { while ((c = fgetc(f)) != '\n' && c != EOF) {} }
    if (c != EOF) ungetc(c, f);
    if (fscanf(f, "%lf", &x) != 1) exit(2);
    return x; }
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }

int main(int argc, char **argv) {
    FILE *f = fopen(argv[1], "r"); long passes = atol(argv[2]); long n, i, k; int per, ns, j;
    long n_servo; double *in, *cur, t0, t1, t2; scaralab_servo_state s; scaralab_servo_real out[4], v[4];
    scaralab_servo_pos qm[4], qr[4]; scaralab_servo_real qd[4], qdr[4], qddr[4], ic[4], im[4]; double sink = 0.0;
    (void)argc;
    n_servo = (long)num(f); per = (int)num(f); ns = (int)num(f); num(f);
    for (k = 0; k < 12 + 4 * ns; ++k) num(f);
    in = malloc(sizeof(double) * 28 * n_servo); cur = malloc(sizeof(double) * 12 * (n_servo * per + 1));
    for (n = 0; n < n_servo; ++n) { for (k = 0; k < 28; ++k) in[28 * n + k] = num(f);
        for (i = 0; i < per; ++i) for (k = 0; k < 12; ++k) cur[12 * (n * per + i) + k] = num(f); }
    scaralab_servo_init(&s);
    t0 = now();
    for (i = 0; i < passes; ++i) for (n = 0; n < n_servo; ++n) { const double *r = in + 28 * n;
        for (j = 0; j < 4; ++j) { qm[j] = r[j]; qd[j] = (scaralab_servo_real)r[4 + j]; qr[j] = r[8 + j];
            qdr[j] = (scaralab_servo_real)r[12 + j]; qddr[j] = (scaralab_servo_real)r[16 + j]; }
        scaralab_servo_step(&s, qm, qd, qr, qdr, qddr, out); sink += out[0]; }
    t1 = now();
    for (i = 0; i < passes; ++i) for (n = 0; n < n_servo * per; ++n) { const double *r = cur + 12 * n;
        for (j = 0; j < 4; ++j) { ic[j] = (scaralab_servo_real)r[j]; im[j] = (scaralab_servo_real)r[4 + j]; }
        scaralab_servo_current_step(&s, ic, im, v); sink += v[0]; }
    t2 = now();
    printf("%.9g %.9g %ld %ld %g\n", (t1 - t0) / (passes * n_servo), per ? (t2 - t1) / (passes * n_servo * per) : 0.0,
           passes * n_servo, passes * n_servo * per, sink);
    return 0;
}
"""


def _scenario(law, move) -> Scenario:
    robot = scaralab.paper_robot()
    servo = law if isinstance(law, ServoConfig) else ServoConfig(law=law)
    return Scenario(robot=robot, trajectory=move.trajectory, servo=servo, duration=move.duration,
                    name=move.name)  # fmt: skip


def _hinf() -> ServoConfig:
    """Computed torque with H∞ outer loops (order 10 after Tustin) on the rotary axes, as tests/test_codegen.py."""
    from scaralab.control.servo import OuterLoops
    from scaralab.synthesis import design_hinf, outer_loop

    robot, dt = scaralab.paper_robot(), ServoConfig().servo_period
    loops = {
        axis: outer_loop(design_hinf(robot, axis, bandwidth_hz=20.0, analyse=False).controller, dt, label="hinf")
        for axis in ("shoulder", "elbow", "wrist")
    }
    return ServoConfig(law="computed_torque", outer=OuterLoops(**loops))


def _export_sil(precision: str, formats=None) -> dict:
    folded, _ = paper_moves(scaralab.paper_robot())
    scenario = _scenario("decoupled_feedforward", folded)
    extra = {} if formats is None else {"formats": formats}
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), _cpu()
        export_c(scenario, Path(tmp) / "c", precision, **extra)
        t1 = time.perf_counter()
        sil = run_sil(scenario, precision, folder=Path(tmp) / "sil", **extra)
        t2, c2 = time.perf_counter(), _cpu()
    return {"export_s": t1 - t0, "sil_s": t2 - t1, "sil_loop_s": sil.result.metadata["wall_time_s"],
            "total_s": t2 - t0, "total_cpu_s": c2 - c0, "difference_to_peak": sil.difference_to_peak(),
            "median_s": t2 - t0, "min_s": t2 - t0, "max_s": t2 - t0}  # fmt: skip


def _step_cost(law: str, precision: str, formats=None) -> dict:
    _, shoulder = paper_moves(scaralab.paper_robot())
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "c"
        export_c(_scenario(law, shoulder), folder, precision, **({} if formats is None else {"formats": formats}))
        (folder / "bench.c").write_text(_BENCH_C)
        exe = folder / "bench"
        subprocess.run([find_compiler(), *C_FLAGS, "-o", str(exe), str(folder / "bench.c"),
                        str(folder / "scaralab_servo.c"), "-lm"], check=True, capture_output=True)  # fmt: skip
        samples = []
        for _ in range(7):
            out = subprocess.run([str(exe), str(folder / "vectors.txt"), str(PASSES)], check=True, capture_output=True,
                                 text=True).stdout.split()  # fmt: skip
            samples.append((float(out[0]), float(out[1])))
        step = statistics.median(s[0] for s in samples)
        current = statistics.median(s[1] for s in samples)
        res = {
            "step_us": step * 1e6,
            "current_step_us": current * 1e6,
            "step_of_servo_period": step / SERVO_PERIOD_S,
            "current_step_of_current_period": current / CURRENT_PERIOD_S,
            "step_samples_us": [s[0] * 1e6 for s in samples],
            "median_s": step,
            "min_s": min(s[0] for s in samples),
            "max_s": max(s[0] for s in samples),
        }
        if shutil.which("valgrind"):
            res.update(_callgrind(exe, folder))
        if law == "decoupled_feedforward" and precision == "double":  # the target
            res["target_us"], res["pass"] = STEP_TARGET_US, step * 1e6 <= STEP_TARGET_US
    return res


def _callgrind(exe: Path, folder: Path) -> dict:
    out = {}
    for fn, key in (("scaralab_servo_step", "step"), ("scaralab_servo_current_step", "current_step")):
        log = folder / f"cg.{key}.out"
        cmd = ["valgrind", "--tool=callgrind", f"--toggle-collect={fn}", f"--callgrind-out-file={log}", str(exe),
               str(folder / "vectors.txt"), "1"]  # fmt: skip
        printed = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.split()
        total = next(int(line.split()[1]) for line in log.read_text().splitlines() if line.startswith("summary:"))
        calls = int(printed[2] if key == "step" else printed[3])  # one pass over the vectors' samples
        ir = total / calls
        out[f"callgrind_ir_per_{key}"] = ir
        out[f"mcu_us_per_{key}"] = ir * MCU_CPI / MCU_HZ * 1e6
    out["mcu_assumption"] = f"{MCU_CPI:g} cycle per x86-64 instruction at {MCU_HZ / 1e6:g} MHz"
    return out


def _peak_errors(sil):
    import numpy as np

    return np.max(np.abs(sil.result.q_ref - sil.result.q), axis=0)[:3]


def _fidelity(servo, move) -> dict:
    scenario = _scenario(servo, move)
    s64, s32 = run_sil(scenario, "double"), run_sil(scenario, "float32")
    e64, e32 = _peak_errors(s64), _peak_errors(s32)
    wall = s64.result.metadata["wall_time_s"] + s32.result.metadata["wall_time_s"]
    return {
        "double": s64.difference_to_peak(),
        "float32": s32.difference_to_peak(),
        "float32_peak_error_change_run": float(abs(e32.max() - e64.max()) / e64.max()),
        "float32_peak_error_change_worst_axis": float(max(abs(e32 - e64) / e64)),
        "median_s": wall, "min_s": wall, "max_s": wall,
    }  # fmt: skip


def _fixed(law, integrator_deadband: bool = False) -> tuple[dict, object]:
    import numpy as np

    _, shoulder = paper_moves(scaralab.paper_robot())
    scenario = _scenario(law, shoulder)
    t0, c0 = time.perf_counter(), time.process_time()
    advice = advise_formats(scenario, integrator_deadband=integrator_deadband)
    t1, c1 = time.perf_counter(), time.process_time()
    sil = run_sil(scenario, "fixed", formats=advice)
    diff = sil.difference_to_peak()
    e_c = np.max(np.abs(sil.result.q_ref - sil.result.q), axis=0)
    res = {
        "advise_s": t1 - t0,
        "advise_cpu_s": c1 - c0,
        "command_bound": advice.command_bound,
        "sil_difference_to_peak": diff,
        "pass": all(diff[k] <= v * (1 + 1e-9) for k, v in advice.command_bound.items()) and advice.overflows == 0,
        "overflows": advice.overflows,
        "limit_cycles": [f"{s.name} of the {s.axis}" for s in advice.limit_cycles],
        "limit_cycle_rows": [r for r in advice.table() if r["limit_cycle"] == "yes"],
        "rest_window_s": advice.rest_window,
        "peak_error_double": advice.peak_error_double.tolist(),
        "peak_error_fixed": advice.peak_error_fixed.tolist(),
        "peak_error_fixed_c": e_c.tolist(),
        "tracking_cost_counts": advice.tracking_cost_counts.tolist(),
        "standstill": list(advice.standstill),
        "standstill_text": advice.standstill_text(),
        "limit_cycle_causes": {f"{s.name} of the {s.axis}": s.limit_cycle_cause for s in advice.limit_cycles},
        "shoulder_table": advice.table(axes=("shoulder",)),
        "shoulder_text": advice.text(axes=("shoulder",)),
        "median_s": t1 - t0, "min_s": t1 - t0, "max_s": t1 - t0,
    }  # fmt: skip
    return res, advice


def run() -> dict:
    _export_sil("double")  # warm-up: numba's cache of the law's step and the plant loaded, the compiler's files cached
    results = {f"export_sil_{p}": _export_sil(p) for p in ("double", "float32")}
    total = sum(r["total_s"] for r in results.values())
    results["export_sil_total"] = {"median_s": total, "min_s": total, "max_s": total, "target_s": EXPORT_TARGET_S,
                                   "pass": total <= EXPORT_TARGET_S, "precisions": ["double", "float32"]}  # fmt: skip
    laws = {name: name for name in ("independent", "decoupled_feedforward", "computed_torque", "dob")}
    laws["computed_torque_hinf"] = _hinf()
    for name, law in laws.items():
        for p in ("double", "float32"):
            results[f"step_{name}_{p}"] = _step_cost(law, p)
    moves = paper_moves(scaralab.paper_robot())
    for name, law in laws.items():
        for move in moves:
            results[f"fidelity_{name}_{move.name}"] = _fidelity(law, move)
    for law in ("independent", "decoupled_feedforward"):
        sil = run_sil(_scenario(law, moves[1]), "float32", accumulators="float32")
        wall = sil.result.metadata["wall_time_s"]
        results[f"fidelity_float32_accumulators_{law}"] = {"float32": sil.difference_to_peak(), "median_s": wall,
                                                           "min_s": wall, "max_s": wall}  # fmt: skip
    results.update(run_fixed(results))
    results.update(run_standstill())
    ok = all(r.get("pass", True) for r in results.values())
    return {"results": results, "pass": ok, "mcu_hz": MCU_HZ, "mcu_cpi": MCU_CPI}


def run_fixed(earlier: dict | None = None) -> dict:
    """The fixed-point entries (see the module), and ``export_sil_total_three`` (:func:`run_total_three`)."""
    results = {}
    for law in FIXED_LAWS:
        results[f"fixed_{law}"], advice = _fixed(law)
        results[f"step_{law}_fixed"] = _step_cost(law, "fixed", formats=advice)
    results.update(run_hinf_fixed())
    results.update(run_total_three(earlier))
    return results


def run_hinf_fixed() -> dict:
    """``fixed_computed_torque_hinf`` and ``step_computed_torque_hinf_fixed``: computed torque with the H∞ outer
    loops (:func:`_hinf`) in fixed point, as the ``fixed_<law>`` and ``step_<law>_fixed`` entries."""
    servo = _hinf()
    res, advice = _fixed(servo)
    return {"fixed_computed_torque_hinf": res,
            "step_computed_torque_hinf_fixed": _step_cost(servo, "fixed", formats=advice)}  # fmt: skip


def run_total_three(earlier: dict | None = None) -> dict:
    """``export_sil_fixed`` and ``export_sil_total_three``: the issue's target in three precisions on the folded
    move, the advisor included, in wall seconds and in CPU seconds of this process and its children (the
    compiler; the CPU seconds are what the wall would be on an otherwise idle core). ``earlier``: run()'s double
    and float32 entries; without them they are measured here, after a warm-up."""
    results = {}
    folded, _ = paper_moves(scaralab.paper_robot())
    t0, c0 = time.perf_counter(), _cpu()
    advice = advise_formats(_scenario("decoupled_feedforward", folded))
    advise_s, advise_cpu_s = time.perf_counter() - t0, _cpu() - c0
    results["export_sil_fixed"] = {**_export_sil("fixed", formats=advice), "advise_s": advise_s,
                                   "advise_cpu_s": advise_cpu_s}  # fmt: skip
    if earlier is None:
        _export_sil("double")  # warm-up
        earlier = {f"export_sil_{p}": _export_sil(p) for p in ("double", "float32")}
        results.update(earlier)
    parts = {"double": earlier["export_sil_double"]["total_s"], "float32": earlier["export_sil_float32"]["total_s"],
             "fixed_advise": advise_s, "fixed": results["export_sil_fixed"]["total_s"]}  # fmt: skip
    cpu = {"double": earlier["export_sil_double"].get("total_cpu_s"),
           "float32": earlier["export_sil_float32"].get("total_cpu_s"), "fixed_advise": advise_cpu_s,
           "fixed": results["export_sil_fixed"]["total_cpu_s"]}  # fmt: skip
    total = sum(parts.values())
    total_cpu = sum(cpu.values()) if None not in cpu.values() else None
    results["export_sil_total_three"] = {"median_s": total, "min_s": total, "max_s": total, "parts_s": parts,
                                         "cpu_s": total_cpu, "parts_cpu_s": cpu, "target_s": EXPORT_TARGET_S,
                                         "pass": total <= EXPORT_TARGET_S, "pass_cpu": total_cpu is not None
                                         and total_cpu <= EXPORT_TARGET_S,
                                         "precisions": ["double", "float32", "fixed"]}  # fmt: skip
    return results


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the C compiler, make)."""
    import resource

    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def run_standstill() -> dict:
    """``fixed_decoupled_feedforward_deadband``: the decoupled cascade's fixed-point design with the integrators'
    input dead bands (``advise_formats(..., integrator_deadband=True)``) on the shoulder move, its standstill and
    tracking against the plain design's (``fixed_decoupled_feedforward``)."""
    res, _ = _fixed("decoupled_feedforward", integrator_deadband=True)
    return {"fixed_decoupled_feedforward_deadband": res}


def update_fixed(what: str = "--fixed") -> dict:
    """Run :func:`run_fixed` and :func:`run_standstill` (``--fixed``), or :func:`run_standstill` alone
    (``--standstill``), or :func:`run_total_three` alone (``--total``), and merge their entries into
    results/codegen.json (the machine it ran on, with its load average, as ``machine_fixed``,
    ``machine_standstill`` or ``machine_total``): ``python benchmarks/bench_codegen.py --fixed``."""
    import json
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from run_all import machine_info

    path = Path(__file__).parent / "results" / "codegen.json"
    data = json.loads(path.read_text())
    load = os.getloadavg()
    run_part = {"--standstill": run_standstill, "--total": run_total_three, "--hinf-fixed": run_hinf_fixed}.get(what)
    fixed = run_part() if run_part else {**run_fixed(), **run_standstill()}
    data["results"].update(fixed)
    key = {"--standstill": "machine_standstill", "--total": "machine_total",
           "--hinf-fixed": "machine_hinf_fixed"}.get(what, "machine_fixed")  # fmt: skip
    data[key] = {**machine_info(), "load_average_before": load, "load_average_after": os.getloadavg()}
    data["pass"] = all(r.get("pass", True) for r in data["results"].values())
    path.write_text(json.dumps(data, indent=2) + "\n")
    return fixed


if __name__ == "__main__":
    import sys

    for flag in ("--fixed", "--standstill", "--total", "--hinf-fixed"):
        if flag in sys.argv[1:]:
            update_fixed(flag)
