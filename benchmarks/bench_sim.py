"""Closed-loop simulation speed: the compiled engine against a hand-written numba loop of the same algorithm.

Cases (each timed ``REPEATS`` times after one untimed warm-up call; median, min and max seconds):

* ``ct_ideal`` — ``scaralab.simulate`` of ``scenarios/ct_ideal.toml`` (computed torque, exact model, ideal current
  loop and sensors, 4 kHz, RK4 with 4 substeps, 3 s = 12000 servo samples). Two timings: the engine loop alone
  (``metadata["wall_time_s"]``) and the whole ``simulate()`` call (set-up, reference sampling, result arrays).
* ``baseline`` — one ``@njit(cache=True)`` function written here: 12000 servo steps of computed torque
  τ = M(q)(q̈d + Kp e + Kd ė) + C q̇ + G (true state, ωn = 60 rad/s, ζ = 1), each followed by 4 RK4 substeps of
  M q̈ = τ − C q̇ − G, on a precomputed quintic reference, with the library's dynamics kernels.
* ``cascade_full`` — ``scenarios/cascade_full.toml`` (independent-joint cascade, simulated 16 kHz current loops,
  quantised encoders, one RK4 step per current-loop period), loop time: the issue's "full cascade with simulated
  current loops".
* ``cascade_friction`` — ``scenarios/cascade_friction.toml``: the same with the paper robot's Coulomb and
  Stribeck friction as the smoothed map (``examples/robots/paper_smoothed.toml``: a tanh and an exp per axis and
  RK4 stage while a joint is slow); reported, no target.
* ``cascade_lugre`` — ``scenarios/cascade_lugre.toml``: the same with the friction as LuGre bristles (the paper
  robot's default, ``examples/robots/paper_lugre.toml``; the exponential RK4 of the bristle states,
  docs/simulation.md); reported beside ``cascade_friction``, no target.
* ``ct_ideal_outer8`` — the same scenario with an 8th-order state-space outer loop on every axis (the PD through
  four high-frequency biquads), loop time; target ≤ 1.5 × ``ct_ideal`` (issue "PD plus robust").
* ``ct_ideal_safety``, ``cascade_full_safety`` — the same scenarios with every drive safety function on and none
  tripping (following-error window, soft position and velocity limits from the robot file, i²t, a Z brake;
  docs/safety.md): the safety variant of the loop, bit-identical to the plain run; target ≤ 1.5 × the plain run.
  The plain and the safety runs alternate (``REPEATS`` pairs), and the ratio is the median of the pairs' ratios,
  so that the machine's drift over the benchmark (up to 2× on the shared 2-core machine) cancels.
* ``cli_warm`` — ``python -m scaralab simulate scenarios/ct_ideal.toml`` as a subprocess, once untimed to fill the
  numba disk cache, then ``CLI_REPEATS`` timed runs (whole process wall time).

Targets (issue "servo loops and simulator"): ct_ideal loop ≤ 1.5 × baseline; cascade_full loop ≤ 3 × baseline;
CLI warm start < 2 s.
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

from scaralab.model.kernels import forward_dynamics_scalars, inverse_dynamics_into

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REPEATS = 9
CLI_REPEATS = 5
CT_RATIO_TARGET = 1.5
CASCADE_RATIO_TARGET = 3.0
SS8_RATIO_TARGET = 1.5
SAFETY_RATIO_TARGET = 1.5
CLI_TARGET_S = 2.0

N_SERVO = 12000
SERVO_HZ = 4000.0
SUBSTEPS = 4
WN = 60.0
ZETA = 1.0


def _stats(samples: list[float]) -> dict:
    return {
        "median_s": statistics.median(samples),
        "min_s": min(samples),
        "max_s": max(samples),
        "repeats": len(samples),
        "samples_s": samples,
    }


def _quintic_reference(q0, q1, move_time, n, dt):
    """Joint-space quintic (rest-to-rest) sampled at t = k·dt, held at q1 after ``move_time``."""
    t = np.minimum(np.arange(n) * dt, move_time)
    s = t / move_time
    d = (np.asarray(q1, float) - np.asarray(q0, float))[None, :]
    pos = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    vel = ((30 * s**2 - 60 * s**3 + 30 * s**4) / move_time)[:, None]
    acc = ((60 * s - 180 * s**2 + 120 * s**3) / move_time**2)[:, None]
    moving = (np.arange(n) * dt < move_time)[:, None]
    q = np.asarray(q0, float)[None, :] + d * pos
    return (np.ascontiguousarray(q), np.ascontiguousarray(d * vel * moving), np.ascontiguousarray(d * acc * moving))


@nb.njit(cache=True, nogil=True)
def baseline_loop(p, ref_q, ref_qd, ref_qdd, kp, kd, h, substeps, x, out_q):
    n = ref_q.shape[0]
    a = np.zeros(4)
    tau = np.zeros(4)
    qdd = np.zeros(4)
    k1 = np.zeros(8)
    k2 = np.zeros(8)
    k3 = np.zeros(8)
    k4 = np.zeros(8)
    xt = np.zeros(8)
    hs = h / substeps
    for k in range(n):
        for j in range(4):
            a[j] = ref_qdd[k, j] + kp * (ref_q[k, j] - x[j]) + kd * (ref_qd[k, j] - x[4 + j])
            out_q[k, j] = x[j]
        inverse_dynamics_into(p, x[0:4], x[4:8], a, tau)
        for s in range(substeps):
            qdd[0], qdd[1], qdd[2], qdd[3] = forward_dynamics_scalars(
                p, x[1], x[2], x[4], x[5], x[6], tau[0], tau[1], tau[2], tau[3]
            )
            for j in range(4):
                k1[j] = x[4 + j]
                k1[4 + j] = qdd[j]
            for i in range(8):
                xt[i] = x[i] + 0.5 * hs * k1[i]
            qdd[0], qdd[1], qdd[2], qdd[3] = forward_dynamics_scalars(
                p, xt[1], xt[2], xt[4], xt[5], xt[6], tau[0], tau[1], tau[2], tau[3]
            )
            for j in range(4):
                k2[j] = xt[4 + j]
                k2[4 + j] = qdd[j]
            for i in range(8):
                xt[i] = x[i] + 0.5 * hs * k2[i]
            qdd[0], qdd[1], qdd[2], qdd[3] = forward_dynamics_scalars(
                p, xt[1], xt[2], xt[4], xt[5], xt[6], tau[0], tau[1], tau[2], tau[3]
            )
            for j in range(4):
                k3[j] = xt[4 + j]
                k3[4 + j] = qdd[j]
            for i in range(8):
                xt[i] = x[i] + hs * k3[i]
            qdd[0], qdd[1], qdd[2], qdd[3] = forward_dynamics_scalars(
                p, xt[1], xt[2], xt[4], xt[5], xt[6], tau[0], tau[1], tau[2], tau[3]
            )
            for j in range(4):
                k4[j] = xt[4 + j]
                k4[4 + j] = qdd[j]
            for i in range(8):
                x[i] += hs / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return n


def _time_baseline() -> tuple[dict, float]:
    from scaralab.model import paper_robot
    from scaralab.model.params import pack

    loop = baseline_loop
    p = pack(paper_robot())
    q0 = [0.0, 0.0, 0.0, 0.1]
    q1 = [math.pi, 0.0, 0.0, 0.1]
    ref_q, ref_qd, ref_qdd = _quintic_reference(q0, q1, 1.5, N_SERVO, 1.0 / SERVO_HZ)
    kp, kd = WN**2, 2.0 * ZETA * WN

    def once():
        x = np.zeros(8)
        x[:4] = ref_q[0]
        out_q = np.zeros((N_SERVO, 4))
        t0 = time.perf_counter()
        loop(p, ref_q, ref_qd, ref_qdd, kp, kd, 1.0 / SERVO_HZ, SUBSTEPS, x, out_q)
        dt = time.perf_counter() - t0
        return dt, float(np.max(np.abs(out_q - ref_q)))

    once()  # compile / load the cache
    samples, err = [], 0.0
    for _ in range(REPEATS):
        dt, err = once()
        samples.append(dt)
    r = _stats(samples)
    r["n_servo"] = N_SERVO
    r["max_tracking_error_rad"] = err
    return r, r["median_s"]


def _eighth_order_outer(dt: float):
    """An 8th-order outer loop for the speed case: the ωn = 60 rad/s PD through four high-frequency biquads
    (each (s² + 2·0.5·ω s + ω²)/(s² + 2·0.7·ω s + ω²) at 600, 900, 1400 and 1900 Hz), e and ė in."""
    import control as ct

    from scaralab.control import OuterLoops
    from scaralab.synthesis import outer_loop

    s = ct.tf("s")
    f = 1
    for hz in (600.0, 900.0, 1400.0, 1900.0):
        w = 2 * math.pi * hz
        f = f * (s**2 + 2 * 0.5 * w * s + w**2) / (s**2 + 2 * 0.7 * w * s + w**2)
    k = ct.ss(f) * ct.ss([], [], [], [[WN**2, 2 * ZETA * WN]])
    loop = outer_loop(k, dt, inputs="position_velocity", label="pd-8th-order")
    assert loop.order == 8, loop.order
    return OuterLoops(shoulder=loop, elbow=loop, wrist=loop, z=loop)


def _all_safety(robot):
    """Every safety function on, none tripping on the benchmark moves."""
    from scaralab.sim import AxisSafety, Safety

    axes = {}
    for name, lim in zip(("shoulder", "elbow", "wrist", "z"), robot.limits.as_tuple()):
        axes[name] = AxisSafety(
            following_error=0.05 if name != "z" else 0.01,
            following_error_time=0.01,
            position_limits=lim.position,
            velocity_limit=1.5 * lim.velocity,
            i2t=True,
            brake=name == "z",
        )
    return Safety(**axes)


def _time_simulate(path: Path, *, outer_order8: bool = False) -> dict:
    import dataclasses

    import scaralab
    from scaralab.io.scenario_file import load_scenario

    sc = load_scenario(path)
    if outer_order8:
        servo = sc.servo.model_copy(update={"outer": _eighth_order_outer(sc.servo.servo_period)})
        sc = dataclasses.replace(sc, servo=servo)
    t0 = time.perf_counter()
    res = scaralab.simulate(sc)  # warm-up: cache load / type dispatch in this process
    first_call = time.perf_counter() - t0
    first_loop = res.metadata["wall_time_s"]
    loop_s, call_s = [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        res = scaralab.simulate(sc)
        call_s.append(time.perf_counter() - t0)
        loop_s.append(res.metadata["wall_time_s"])
    r = _stats(loop_s)
    r["simulate_call"] = _stats(call_s)
    r["first_call_in_process_s"] = first_call
    r["first_loop_in_process_s"] = first_loop
    r["n_servo"] = int(res.t.size)
    r["scenario"] = str(path.relative_to(ROOT))
    return r


def _time_safety_pair(path: Path) -> dict:
    """Loop times of the scenario with every safety function on (none tripping), alternating with the plain run."""
    import dataclasses

    import scaralab
    from scaralab.io.scenario_file import load_scenario

    plain = load_scenario(path)
    safe = dataclasses.replace(plain, safety=_all_safety(plain.robot))
    res = scaralab.simulate(safe)  # warm-up of both variants
    scaralab.simulate(plain)
    events = sum(e.kind != "current_limit" for e in res.events)
    safe_s, plain_s = [], []
    for _ in range(REPEATS):
        safe_s.append(scaralab.simulate(safe).metadata["wall_time_s"])
        plain_s.append(scaralab.simulate(plain).metadata["wall_time_s"])
    r = _stats(safe_s)
    r["plain"] = _stats(plain_s)
    r["ratio_to_plain"] = statistics.median(a / b for a, b in zip(safe_s, plain_s))
    r["target_ratio"] = SAFETY_RATIO_TARGET
    r["safety_events"] = int(events)
    r["pass"] = r["ratio_to_plain"] <= SAFETY_RATIO_TARGET and events == 0
    r["scenario"] = str(path.relative_to(ROOT))
    return r


def _time_cli(path: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    cmd = [sys.executable, "-m", "scaralab", "simulate", str(path.relative_to(ROOT))]

    def once():
        t0 = time.perf_counter()
        out = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
        dt = time.perf_counter() - t0
        if out.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
        return dt

    cold = once()  # fills the numba disk cache if it is empty
    r = _stats([once() for _ in range(CLI_REPEATS)])
    r["first_run_s"] = cold
    r["command"] = "python -m scaralab simulate " + str(path.relative_to(ROOT))
    r["target_s"] = CLI_TARGET_S
    r["pass"] = r["median_s"] < CLI_TARGET_S
    return r


def run() -> dict:
    base, base_s = _time_baseline()
    ct = _time_simulate(HERE / "scenarios" / "ct_ideal.toml")
    ct["ratio_to_baseline"] = ct["median_s"] / base_s
    ct["target_ratio"] = CT_RATIO_TARGET
    ct["pass"] = ct["ratio_to_baseline"] <= CT_RATIO_TARGET
    casc = _time_simulate(HERE / "scenarios" / "cascade_full.toml")
    casc["ratio_to_baseline"] = casc["median_s"] / base_s
    casc["target_ratio"] = CASCADE_RATIO_TARGET
    casc["pass"] = casc["ratio_to_baseline"] <= CASCADE_RATIO_TARGET
    ss8 = _time_simulate(HERE / "scenarios" / "ct_ideal.toml", outer_order8=True)
    ss8["ratio_to_ct_ideal"] = ss8["median_s"] / ct["median_s"]
    ss8["target_ratio"] = SS8_RATIO_TARGET
    ss8["pass"] = ss8["ratio_to_ct_ideal"] <= SS8_RATIO_TARGET
    fric = _time_simulate(HERE / "scenarios" / "cascade_friction.toml")
    fric["ratio_to_baseline"] = fric["median_s"] / base_s
    lugre = _time_simulate(HERE / "scenarios" / "cascade_lugre.toml")
    lugre["ratio_to_baseline"] = lugre["median_s"] / base_s
    lugre["ratio_to_cascade_friction"] = lugre["median_s"] / fric["median_s"]
    ct_safe = _time_safety_pair(HERE / "scenarios" / "ct_ideal.toml")
    casc_safe = _time_safety_pair(HERE / "scenarios" / "cascade_full.toml")
    cli = _time_cli(HERE / "scenarios" / "ct_ideal.toml")
    results = {
        "baseline": base,
        "ct_ideal": ct,
        "ct_ideal_outer8": ss8,
        "cascade_full": casc,
        "cascade_friction": fric,
        "cascade_lugre": lugre,
        "ct_ideal_safety": ct_safe,
        "cascade_full_safety": casc_safe,
        "cli_warm": cli,
    }
    return {
        "benchmark": "sim",
        "target": (
            f"ct_ideal loop <= {CT_RATIO_TARGET}x the hand-written numba baseline; cascade_full loop <= "
            f"{CASCADE_RATIO_TARGET}x; ct_ideal with 8th-order state-space outer loops <= {SS8_RATIO_TARGET}x "
            f"ct_ideal; with every safety function on (none tripping) <= {SAFETY_RATIO_TARGET}x the plain run; CLI "
            f"warm start < {CLI_TARGET_S} s"
        ),
        "numba_threads": nb.get_num_threads(),
        "results": results,
        "pass": all(r.get("pass", True) for r in results.values()),
    }
