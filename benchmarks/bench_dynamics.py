"""Throughput of the closed-form dynamics on a large batch of random states of the paper robot.

Times ``inverse_dynamics`` and ``mass_matrix`` on 10⁶ states (N, 4) and, for comparison, the independent recursive
Newton–Euler ``rnea`` on 10⁴ states.  Each function is called once first (numba compilation or cache load is not
timed), then timed ``REPEATS`` times with ``time.perf_counter``; median, min and max seconds are reported.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

N_STATES = 1_000_000
N_RNEA = 10_000
REPEATS = 7
SEED = 12345
#: Target for the 10⁶-state calls: "well under a second on 2 cores", taken as a median below 0.5 s.
TARGET_S = 0.5


def _time(fn, repeats: int = REPEATS) -> dict:
    fn()  # warm-up: compile / load the numba cache, touch the memory
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return {
        "median_s": statistics.median(samples),
        "min_s": min(samples),
        "max_s": max(samples),
        "repeats": repeats,
        "samples_s": samples,
    }


def _states(rng, n):
    q = np.column_stack([rng.uniform(-np.pi, np.pi, (n, 3)), rng.uniform(0.0, 0.35, n)])
    qd = rng.uniform(-5.0, 5.0, (n, 4))
    qdd = rng.uniform(-30.0, 30.0, (n, 4))
    return q, qd, qdd


def run() -> dict:
    import numba

    from scaralab.model import inverse_dynamics, mass_matrix, paper_robot, rnea

    robot = paper_robot()
    rng = np.random.default_rng(SEED)
    q, qd, qdd = _states(rng, N_STATES)
    qs, qds, qdds = q[:N_RNEA], qd[:N_RNEA], qdd[:N_RNEA]
    cases = {
        "inverse_dynamics": (N_STATES, lambda: inverse_dynamics(robot, q, qd, qdd)),
        "mass_matrix": (N_STATES, lambda: mass_matrix(robot, q)),
        "rnea": (N_RNEA, lambda: rnea(robot, qs, qds, qdds)),
    }
    results = {}
    for name, (n, fn) in cases.items():
        r = _time(fn)
        r["n_states"] = n
        r["per_state_ns"] = 1e9 * r["median_s"] / n
        if n == N_STATES:
            r["target_s"] = TARGET_S
            r["pass"] = r["median_s"] < TARGET_S
        results[name] = r
    return {
        "benchmark": "dynamics",
        "robot": robot.name,
        "seed": SEED,
        "numba_threads": numba.get_num_threads(),
        "cpu_count_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "target": f"10^6 states well under a second on 2 cores (median < {TARGET_S} s)",
        "results": results,
        "pass": all(r.get("pass", True) for r in results.values()),
    }
