"""Throughput of the closed-form dynamics on a large batch of random states of the paper robot, and single calls.

Times ``inverse_dynamics`` and ``mass_matrix`` on 10⁶ states (N, 4) and, for comparison, the independent recursive
Newton–Euler ``rnea`` on 10⁴ states.  Each function is called once first (numba compilation or cache load is not
timed), then timed ``REPEATS`` times with ``time.perf_counter``; median, min and max seconds are reported.

Single calls: ``inverse_dynamics``, ``mass_matrix``, ``forward_dynamics``, ``jacobian`` and ``forward_kinematics``
on one state (1-D float64 arrays of 4 components), ``SINGLE_WARMUP`` untimed calls, then ``timeit.repeat`` of
``SINGLE_NUMBER`` calls ``SINGLE_REPEATS`` times; the median per call is compared with ``SINGLE_TARGET_US``.
"""

from __future__ import annotations

import os
import statistics
import time
import timeit

import numpy as np

N_STATES = 1_000_000
N_RNEA = 10_000
REPEATS = 7
SEED = 12345
#: Target for the 10⁶-state calls: "well under a second on 2 cores", taken as a median below 0.5 s.
TARGET_S = 0.5
#: Batch throughput kept for inverse_dynamics on the 10⁶ states [states/s].
TARGET_STATES_PER_S = 25e6
SINGLE_WARMUP = 1000
SINGLE_NUMBER = 10_000
SINGLE_REPEATS = 25
#: Target for one call on one state [µs] (median).
SINGLE_TARGET_US = 2.0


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


def _time_single(fn) -> dict:
    for _ in range(SINGLE_WARMUP):
        fn()
    per_call = [t / SINGLE_NUMBER for t in timeit.repeat(fn, number=SINGLE_NUMBER, repeat=SINGLE_REPEATS)]
    med = statistics.median(per_call)
    return {
        "median_s": med,
        "min_s": min(per_call),
        "max_s": max(per_call),
        "median_us": 1e6 * med,
        "repeats": SINGLE_REPEATS,
        "calls_per_repeat": SINGLE_NUMBER,
        "samples_us": [1e6 * t for t in per_call],
        "n_states": 1,
        "target_us": SINGLE_TARGET_US,
        "pass": 1e6 * med <= SINGLE_TARGET_US,
    }


def _states(rng, n):
    q = np.column_stack([rng.uniform(-np.pi, np.pi, (n, 3)), rng.uniform(0.0, 0.35, n)])
    qd = rng.uniform(-5.0, 5.0, (n, 4))
    qdd = rng.uniform(-30.0, 30.0, (n, 4))
    return q, qd, qdd


def run() -> dict:
    import numba

    from scaralab.model import (
        forward_dynamics,
        forward_kinematics,
        inverse_dynamics,
        jacobian,
        mass_matrix,
        paper_robot,
        rnea,
    )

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
            r["states_per_s"] = n / r["median_s"]
            r["pass"] = r["median_s"] < TARGET_S
            if name == "inverse_dynamics":
                r["target_states_per_s"] = TARGET_STATES_PER_S
                r["pass"] = r["pass"] and r["states_per_s"] >= TARGET_STATES_PER_S
        results[name] = r
    q1, qd1, x1 = (np.ascontiguousarray(a[0]) for a in (q, qd, qdd))
    single = {
        "inverse_dynamics": lambda: inverse_dynamics(robot, q1, qd1, x1),
        "mass_matrix": lambda: mass_matrix(robot, q1),
        "forward_dynamics": lambda: forward_dynamics(robot, q1, qd1, x1),
        "jacobian": lambda: jacobian(robot, q1),
        "forward_kinematics": lambda: forward_kinematics(robot, q1),
    }
    for name, fn in single.items():
        results[f"single_{name}"] = _time_single(fn)
    return {
        "benchmark": "dynamics",
        "robot": robot.name,
        "seed": SEED,
        "numba_threads": numba.get_num_threads(),
        "cpu_count_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "target": (
            f"10^6 states well under a second on 2 cores (median < {TARGET_S} s), inverse_dynamics at >= "
            f"{TARGET_STATES_PER_S / 1e6:.0f} M states/s; one call on one state <= {SINGLE_TARGET_US} us (median)"
        ),
        "results": results,
        "pass": all(r.get("pass", True) for r in results.values()),
    }
