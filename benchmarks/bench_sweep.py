"""Sweep speed: the batched compiled engine on the issue's benchmark sweep, against a plain compiled ceiling.

Cases (one untimed warm-up sweep first, so numba's cache is loaded; then ``REPEATS`` timed sweeps; medians):

* ``ct_ideal_mass`` — ``scaralab.sweep("benchmarks/sweeps/ct_ideal_mass.toml", out=TMP)``: 10 000 runs of
  ``benchmarks/scenarios/ct_ideal.toml`` (computed torque, 3 s at 4 kHz, RK4 with 4 substeps) with perturbed link
  and payload masses, the whole call: scenarios, the compiled batches, metrics, chunk files, the final parquet
  table, summary and figures. ``runs_per_s`` = 10 000 / wall time. Target: ≥ 300 runs/s on 2 cores.
* ``ct_ideal_mass_cli`` — the same as ``python -m scaralab sweep benchmarks/sweeps/ct_ideal_mass.toml --out TMP``
  in a subprocess (``CLI_REPEATS`` times; process start, imports and the kernels' cache load included); same
  target.
* ``reference_prange`` — the ceiling of this machine at the moment of the run: ``bench_sim.baseline_loop`` (the
  hand-written computed-torque loop of the same algorithm, no controller state, no recording, no metrics) over
  10 000 runs with the same mass perturbation in one ``numba.prange`` call; runs/s. The issue quotes 331 runs/s for
  numba prange and 292 for C + OpenMP on its machine.
* ``cascade_friction_mass`` — ``benchmarks/sweeps/cascade_friction_mass.toml``: 1000 runs of the full cascade
  (simulated 16 kHz current loops, quantised encoders, friction); runs/s, reported.
* ``dask_workers`` — the computed-torque sweep cut to 2000 runs on a local Dask cluster with 1 worker process and
  with 2 (one thread each), cluster start not timed; runs/s and the speed-up.

The machine is shared: compare only figures of one results file (``ref_ratio`` relates the sweep to the ceiling
measured in the same run).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba as nb
import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SWEEP = HERE / "sweeps" / "ct_ideal_mass.toml"
CASCADE = HERE / "sweeps" / "cascade_friction_mass.toml"
REPEATS = 3
CLI_REPEATS = 2
TARGET_RUNS_PER_S = 300.0
DASK_SAMPLES = 2000


def _bench_sim():
    """bench_sim.py as a module (its baseline loop, its reference, its statistics)."""
    spec_ = importlib.util.spec_from_file_location("bench_sim", HERE / "bench_sim.py")
    sim = importlib.util.module_from_spec(spec_)
    spec_.loader.exec_module(sim)
    return sim


def _stats(samples: list[float]) -> dict:
    return _bench_sim()._stats(samples)


def _time_sweep(spec, repeats: int, **kw) -> dict:
    from scaralab.sweeps import sweep

    warm = dataclasses.replace(spec, samples=min(spec.samples, 200))
    with tempfile.TemporaryDirectory() as d:
        sweep(warm, Path(d) / "warm", figures=False)  # cache load, thread pool start
    walls, ran = [], 0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            res = sweep(spec, Path(d) / "out", **kw)
            walls.append(time.perf_counter() - t0)
            ran = res.ran
            ok = res.summary["status"]["ok"]
    r = _stats(walls)
    r["n_states"] = ran
    r["runs"] = ran
    r["ok"] = ok
    r["runs_per_s"] = ran / r["median_s"]
    return r


def _reference_prange(n_runs: int) -> dict:
    sim = _bench_sim()
    from scaralab.model import paper_robot
    from scaralab.model.params import pack
    from scaralab.model.records import Robot

    loop = sim.baseline_loop

    @nb.njit(parallel=True, nogil=True)
    def many(P, ref_q, ref_qd, ref_qdd, kp, kd, h, substeps, X, OUT):
        for r in nb.prange(P.shape[0]):
            loop(P[r], ref_q, ref_qd, ref_qdd, kp, kd, h, substeps, X[r], OUT[r % OUT.shape[0]])

    rng = np.random.default_rng(7)
    base = paper_robot().to_dict()
    params = []
    for _ in range(n_runs):
        d = {**base, "links": {k: dict(v) for k, v in base["links"].items()}}
        d["links"]["shoulder"]["mass"] = rng.uniform(5.7, 7.0)
        d["links"]["elbow"]["mass"] = rng.uniform(4.5, 6.5)
        params.append(pack(Robot.from_dict(d)))
    P = np.array(params)
    ref_q, ref_qd, ref_qdd = sim._quintic_reference([0, 0, 0, 0.1], [np.pi, 0, 0, 0.1], 1.5, sim.N_SERVO, 1 / 4000)
    kp, kd = sim.WN**2, 2 * sim.ZETA * sim.WN

    def once(n):
        X = np.zeros((n, 8))
        X[:, :4] = ref_q[0]
        OUT = np.zeros((nb.get_num_threads() * 4, sim.N_SERVO, 4))  # racy scratch: only timing matters here
        t0 = time.perf_counter()
        many(P[:n], ref_q, ref_qd, ref_qdd, kp, kd, 1 / 4000, sim.SUBSTEPS, X, OUT)
        return time.perf_counter() - t0

    once(8)
    walls = [once(n_runs) for _ in range(REPEATS)]
    r = _stats(walls)
    r["n_states"] = n_runs
    r["runs_per_s"] = n_runs / r["median_s"]
    return r


def _dask(spec) -> dict:
    from distributed import Client, LocalCluster

    from scaralab.sweeps import sweep

    small = dataclasses.replace(spec, samples=DASK_SAMPLES)
    out = {}
    for n in (1, 2):
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                with tempfile.TemporaryDirectory() as d:  # warm-up: every worker loads the kernels
                    sweep(dataclasses.replace(spec, samples=50, chunk_size=25), Path(d) / "w", scheduler=client)
                walls = []
                for _ in range(REPEATS):
                    with tempfile.TemporaryDirectory() as d:
                        t0 = time.perf_counter()
                        sweep(small, Path(d) / "out", scheduler=client, figures=False)
                        walls.append(time.perf_counter() - t0)
        r = _stats(walls)
        r["n_states"] = DASK_SAMPLES
        r["runs_per_s"] = DASK_SAMPLES / r["median_s"]
        out[f"workers_{n}"] = r
    out["speedup_2_over_1"] = out["workers_2"]["runs_per_s"] / out["workers_1"]["runs_per_s"]
    return out


def _cli(repeats: int) -> dict:
    """``python -m scaralab sweep SWEEP --out TMP`` as a subprocess (process start, imports and the kernels' cache
    load included)."""
    walls = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "scaralab", "sweep", str(SWEEP), "--out", str(Path(d) / "out")],
                check=True,
                cwd=ROOT,
                capture_output=True,
            )
            walls.append(time.perf_counter() - t0)
    r = _stats(walls)
    r["n_states"] = 10000
    r["runs_per_s"] = 10000 / r["median_s"]
    return r


def run() -> dict:
    from scaralab.sweeps import load_sweep

    spec = load_sweep(SWEEP)
    results = {}
    ct = _time_sweep(spec, REPEATS)
    results["reference_prange"] = _reference_prange(spec.total)
    ct["ref_ratio"] = ct["runs_per_s"] / results["reference_prange"]["runs_per_s"]
    ct["pass"] = ct["runs_per_s"] >= TARGET_RUNS_PER_S
    results["ct_ideal_mass"] = ct
    cli = _cli(CLI_REPEATS)
    cli["pass"] = cli["runs_per_s"] >= TARGET_RUNS_PER_S
    results["ct_ideal_mass_cli"] = cli
    results["cascade_friction_mass"] = _time_sweep(load_sweep(CASCADE), 1)
    dask = _dask(spec)
    for k in ("workers_1", "workers_2"):
        results[f"dask_{k}"] = dask[k]
    return {
        "benchmark": "sweep",
        "numba_threads": nb.config.NUMBA_NUM_THREADS,
        "target_runs_per_s": TARGET_RUNS_PER_S,
        "dask_speedup_2_over_1": dask["speedup_2_over_1"],
        "results": results,
        "pass": ct["pass"] and cli["pass"],
    }
