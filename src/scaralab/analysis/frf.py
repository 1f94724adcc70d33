"""Frequency responses measured on the compiled closed loop, as a drive measures them (docs/tuning.md, "Tuning from
a measured FRF").

:func:`measure_frf` holds the robot at a pose (a constant reference), injects a periodic excitation — a multisine
(Schroeder or seeded random phases) or a periodic chirp — at one axis of the closed loop simulated by the compiled
engine under the scenario's conditions (encoder quantisation, computation delay, windings, friction), discards the
first period(s) as transient and estimates, line by line, with an H1 estimator averaged over the periods:

* the **plant** P_j: from the joint torque of axis j, held over each servo period, to its measured (quantised)
  position, with the other axes' loops closed — the loop-at-a-time plant. The injection d is the simulator's
  torque disturbance input (:class:`scaralab.sim.conditions.Disturbances` path), constant over each servo period;
  with an ideal current loop it is exactly a current-setpoint injection of d/K_t. The estimate is the closed-loop
  *indirect* one: P = H1(d→y) / H1(d→u) with u = d + X·a the total torque, a the active current command (after
  the delay) and X the current loop's torque per ampere of command, mean over the servo period (locked rotor,
  from R, L, K_t and the current PI: :func:`current_loop_torque`; X = K_t with an ideal current loop). The feedback
  makes u and y correlated with everything in the loop, but not the injection: the ratio is unbiased by it.
* the **open loop** L_j broken at the axis' torque: L = −H1(d→X·a) / H1(d→u) (what :func:`simulated_margins`
  of :mod:`scaralab.tuning.frd` reads the margins from).
* the **coherence** γ² (the smaller of d→y and d→u): the part of the response that repeats period by period.

The analytic object the measurement estimates is :func:`analytic_plant` (the linear model of
:mod:`scaralab.analysis.loops` with a torque input, the other axes closed, axis j's own command cut); the two agree
within 1 dB and 5° up to f_servo/8 wherever γ² > 0.9 (tests/test_frf.py).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np

from ..control.layout import G_IMAX
from ..errors import ScaralabError
from ..model.records import JOINT_NAMES, Robot
from ..sim import engine
from ..sim.simulate import Scenario, finish_run, prepare_run
from . import loops as _loops

__all__ = [
    "FRD_LAWS",
    "FRICTION_READINGS",
    "SIGNALS",
    "Excitation",
    "FrfError",
    "FrfMeasurement",
    "analytic_plant",
    "analytic_plant_of",
    "current_loop_torque",
    "excitation",
    "measure_frf",
    "model_difference",
]

#: the laws whose feedback is decentralised (one axis' command reads only that axis): their loop-at-a-time plant
#: is what a measurement with the other axes' loops closed estimates
FRD_LAWS = ("independent", "decoupled_feedforward")
SIGNALS = ("multisine", "chirp")


class FrfError(ScaralabError, ValueError):
    """A frequency-response measurement cannot be made as asked: names the quantity, the value and the limit."""


@dataclasses.dataclass(frozen=True)
class Excitation:
    """One period of a periodic excitation: ``signal`` (samples,) with peak 1, exciting the DFT bins ``lines``
    (of the period's ``samples``-point DFT; bin k is k·rate/samples Hz)."""

    kind: str
    samples: int
    lines: np.ndarray
    signal: np.ndarray
    phases: str


def excitation(kind: str, samples: int, lines, *, phases: str = "schroeder", seed: int = 0) -> Excitation:
    """A periodic excitation of ``samples`` samples per period over the DFT bins ``lines`` (increasing, 1 ≤ k <
    samples/2).

    ``multisine``: Σ cos(2π k n / samples + φ_k) over the lines, flat amplitude, φ_k Schroeder's
    −π i(i−1)/K (i the line's index, K the number of lines: a low crest factor) or seeded uniform random phases
    (``phases="random"``); ``chirp``: a linear sweep from the first to the last line over one period, the phase
    closed to a multiple of 2π so that the sweep repeats without a jump. Both are scaled to a peak of 1.
    """
    k = np.asarray(lines, int)
    if k.ndim != 1 or k.size < 1 or np.any(np.diff(k) <= 0) or k[0] < 1 or 2 * k[-1] >= samples:
        raise FrfError(f"lines: must be increasing DFT bins in [1, {samples // 2 - 1}] (samples = {samples})")
    n = np.arange(samples)
    if kind == "multisine":
        if phases == "schroeder":
            i = np.arange(1, k.size + 1)
            phi = -math.pi * i * (i - 1) / k.size
        elif phases == "random":
            phi = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, k.size)
        else:
            raise FrfError(f"phases = {phases!r}: must be 'schroeder' or 'random'")
        x = np.cos(2 * math.pi * np.outer(n, k) / samples + phi).sum(axis=1)
    elif kind == "chirp":
        k0, k1 = float(k[0]), float(k[-1])
        if (k[0] + k[-1]) % 2:  # the sweep's total phase 2π(k0 + k1)/2 must be a multiple of 2π
            k1 -= 1.0
        t = n / samples
        x = np.sin(2 * math.pi * (k0 * t + 0.5 * (k1 - k0) * t * t))
        phases = "sweep"
    else:
        raise FrfError(f"signal = {kind!r}: must be one of {', '.join(SIGNALS)}")
    return Excitation(kind, int(samples), k, x / np.max(np.abs(x)), phases)


def current_loop_torque(robot: Robot, config, w) -> np.ndarray:
    """X_j(e^{jωT}) (n_w, 4): the motor torque, mean over a servo period, per ampere of the active current command
    [N·m/A, N/A for z] — the current PI closed on the winding (R, L) at the current-loop rate with the rotor locked
    (no back EMF: the drive's back-EMF feedforward cancels most of it), lifted to the servo rate with the command
    held; K_t with an ideal current loop. ``config``: the :class:`~scaralab.control.servo.ServoConfig` whose current
    PI gains and rates are used."""
    w = np.asarray(w, float)
    ts, h, r = config.servo_period, config.base_period, config.current_loop_ratio
    out = np.empty((w.size, 4), complex)
    for j, (d, g) in enumerate(zip(robot.drives.as_tuple(), config.cascade.as_tuple())):
        m = d.motor
        if config.ideal_current_loop:
            out[:, j] = m.torque_constant
            continue
        ad, bd = _loops._zoh(np.array([[-m.resistance / m.inductance, 0.0], [1.0, 0.0]]),
                             np.array([[1.0 / m.inductance], [0.0]]), h)  # fmt: skip
        kp, ki = g.current_p, g.current_i
        # tick state (i, PI integral, ∫ i dt over the period): v = kp (a − i) + ki·I; I ← I + h (a − i)
        f = np.array([[ad[0, 0] - bd[0, 0] * kp, bd[0, 0] * ki, 0.0], [-h, 1.0, 0.0],
                      [ad[1, 0] - bd[1, 0] * kp, bd[1, 0] * ki, 1.0]])  # fmt: skip
        gv = np.array([[bd[0, 0] * kp], [h], [bd[1, 0] * kp]])
        phi, gam = np.eye(3), np.zeros((3, 1))
        for _ in range(r):
            phi, gam = f @ phi, f @ gam + gv
        scale = m.torque_constant / ts
        sys = (phi[:2, :2], gam[:2], phi[2:3, :2] * scale, gam[2:3] * scale)
        out[:, j] = _loops._freq(sys, w, ts)[:, 0, 0]
    return out


def _axis_index(axis) -> int:
    if isinstance(axis, (int, np.integer)) and 0 <= int(axis) < 4:
        return int(axis)
    if isinstance(axis, str) and axis.strip().lower() in JOINT_NAMES:
        return JOINT_NAMES.index(axis.strip().lower())
    raise FrfError(f"axis = {axis!r}: must be one of {', '.join(JOINT_NAMES)} or 0..3")


def _check_pose(robot: Robot, q: np.ndarray) -> None:
    for j, (name, lim) in enumerate(zip(JOINT_NAMES, robot.limits.as_tuple())):
        lo, hi = lim.position
        if not lo <= q[j] <= hi:
            unit = "m" if j == 3 else "rad"
            raise FrfError(
                f"pose: {name} = {q[j]:.6g} {unit} lies outside its joint limits [{lo:.6g}, {hi:.6g}] {unit}"
            )


@dataclasses.dataclass(frozen=True)
class FrfMeasurement:
    """A measured frequency response of one axis at one pose (module docstring).

    ``frequencies`` [rad/s] are the excited lines; ``plant`` P_j [rad/(N·m), m/N for z] and ``open_loop`` L_j are
    complex on them, ``coherence`` γ² in [0, 1]. ``column_q``, ``column_u`` (n_w, 4): H1 from the injection to
    every axis' measured position and total torque (the injection's column of the closed loop; the FRDs of several
    axes at one pose give the MIMO plant, :mod:`scaralab.tuning.frd`; None where not kept). ``q``: the pose;
    ``delay_samples``: the computation delay of the loop that was measured (in L, not in P); ``metadata``: how it
    was measured (signal, amplitude, periods, law, conditions, wall time).
    """

    axis: str
    q: np.ndarray
    servo_rate_hz: float
    delay_samples: int
    frequencies: np.ndarray
    plant: np.ndarray
    open_loop: np.ndarray
    coherence: np.ndarray
    column_q: np.ndarray | None = None
    column_u: np.ndarray | None = None
    metadata: dict = dataclasses.field(default_factory=dict)

    @property
    def axis_index(self) -> int:
        return JOINT_NAMES.index(self.axis)

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.frequencies / (2 * math.pi)

    @property
    def magnitude_db(self) -> np.ndarray:
        return 20.0 * np.log10(np.abs(self.plant))

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.unwrap(np.angle(self.plant)))

    def coherent(self, threshold: float = 0.9) -> np.ndarray:
        """The lines whose coherence exceeds ``threshold`` (a boolean mask)."""
        return self.coherence > threshold


def _constant_scenario(scenario: Scenario, q: np.ndarray, duration: float) -> Scenario:
    from ..trajectory.base import Hold

    cond = scenario.conditions.model_copy(update={"initial_offset": (0.0, 0.0, 0.0, 0.0), "settled_start": True})
    return dataclasses.replace(scenario, trajectory=Hold(q, duration), duration=duration, conditions=cond,
                               safety=None)  # fmt: skip


def _drift_speeds(robot: Robot, j: int, drift) -> np.ndarray:
    """The per-axis drift speeds (4,) of ``drift``: one speed for axis j, or four (0: that axis holds), each finite
    and at most half its axis' velocity limit; not all zero."""
    try:
        if isinstance(drift, (bool, str, bytes)):
            raise TypeError
        arr = np.asarray(drift, float)
    except (TypeError, ValueError):
        raise FrfError(f"drift = {drift!r}: must be one speed (the measured axis) or four (one per axis)") from None
    if arr.ndim == 0:
        v = np.zeros(4)
        v[j] = float(arr)
        if v[j] == 0.0:
            raise FrfError(f"drift = {drift!r}: must not be 0 (None: no drift)")
    elif arr.shape == (4,):
        v = arr.copy()
        if not np.any(v != 0.0):
            raise FrfError(f"drift = {drift!r}: at least one axis must drift (None: no drift)")
    else:
        raise FrfError(f"drift = {drift!r}: must be one speed (the measured axis) or four (one per axis)")
    for k, name in enumerate(JOINT_NAMES):
        unit = "m/s" if k == 3 else "rad/s"
        top = 0.5 * robot.limits.as_tuple()[k].velocity
        if not (math.isfinite(v[k]) and abs(v[k]) <= top):
            raise FrfError(f"drift of the {name} = {v[k]:g} {unit}: must be finite and at most half its velocity "
                           f"limit ({top:g} {unit})")  # fmt: skip
    return v


def _drift_reference(robot: Robot, q: np.ndarray, v: np.ndarray, total: int, rate: float):
    """The reference of a measurement with drift speeds ``v`` (4,): each drifting axis ramps through q at mid-run
    (the others hold), as (t, ref_q, ref_qd, ref_qdd) for :func:`prepare_run`; the ramp's ends checked against the
    joint limits."""
    t = np.arange(total) / rate
    ref_q = q[None, :] + v[None, :] * (t - 0.5 * total / rate)[:, None]
    for end in (ref_q[0], ref_q[-1]):
        try:
            _check_pose(robot, end)
        except FrfError as exc:
            raise FrfError(f"drift over {total / rate:.4g} s: the ramp leaves the joint limits ({exc}): lower the "
                           "drift or measure at another pose") from None  # fmt: skip
    return t, np.ascontiguousarray(ref_q), np.tile(v, (total, 1)), np.zeros((total, 4))


def measure_frf(
    scenario: Scenario,
    *,
    pose="extended",
    axis="shoulder",
    signal: str = "multisine",
    amplitude: float | None = None,
    periods: int | None = None,
    transient_periods: int = 2,
    samples_per_period: int = 2048,
    f_min: float | None = None,
    f_max: float | None = None,
    phases: str = "random",
    realisations: int | None = None,
    n_lines: int | None = 60,
    seed: int | None = None,
    drift: float | Sequence[float] | None = None,
) -> FrfMeasurement:
    """Measure axis ``axis``'s plant and open loop at ``pose`` on the compiled closed loop of ``scenario``
    (module docstring).

    ``amplitude``: the peak of the injection as a current setpoint [A] (the torque injected is K_t times it;
    default a tenth of the axis' current limit). ``signal``: ``multisine`` (``phases`` ``random``: seeded by
    ``seed``, default the scenario's; or ``schroeder``) or ``chirp``. ``realisations``: multisines of independent
    random phases played one after the other (default 8 with random phases, else 1): the spectra are averaged over
    them, so that what does not repeat from one realisation to the next — encoder quantisation, friction's
    distortion, noise — lowers the coherence instead of biasing the estimate. ``periods``: periods averaged per
    realisation after ``transient_periods`` discarded (default 2: a loop with a pole near the unit circle rings
    for long — Table 2's cascade at the extended pose, spectral radius 0.9993, is 6.4° off with one,
    benchmarks/bench_frf.py; default periods 1 with several realisations, else 4; at least 2 with one
    realisation). ``samples_per_period``: servo samples per period (the line spacing is the servo rate divided by
    it); ``f_min``, ``f_max`` [Hz]: the band (default the second line to 0.45 of the servo rate);
    ``n_lines``: the excited lines, log-spaced over the band (None: every line of the band).
    ``drift`` [rad/s; m/s on z]: one speed (the measured axis) or four (per axis, 0: it holds): measure while the
    axes move at these constant speeds through ``pose`` (each reference a ramp centred on it at mid-run), as drives
    measure an axis with Coulomb friction: sliding, its friction is a constant level whose linearisation is the
    viscous term, where at rest it sticks on its bristles and a torque excitation measures the friction's
    describing function, not the plant (:func:`analytic_plant`'s ``friction``; docs/tuning.md). Each speed must
    keep its sign over the measured periods (checked: a stop or reversal is refused, naming how often and the
    slowest speed; the slowest are in ``metadata``), the ramps stay within the joint limits. Default: no drift.
    Bad input (a pose outside the joint limits, an amplitude at the current limit, a band above the Nyquist
    frequency, too few periods, a law whose loop-at-a-time plant a measurement does not estimate) raises
    :class:`FrfError` naming the quantity, the value and the limit; a run that reaches the current limit too.
    """
    if not isinstance(scenario, Scenario):
        raise FrfError(f"scenario: must be a Scenario, not {type(scenario).__name__}")
    servo, robot = scenario.servo, scenario.robot
    if servo.law not in FRD_LAWS:
        raise FrfError(f"law = {servo.law!r}: a measured loop-at-a-time plant needs decentralised feedback, one of "
                       f"{', '.join(FRD_LAWS)}")  # fmt: skip
    if robot.drives is None:
        raise FrfError(f"robot {robot.name!r} has no drives: a measurement needs each axis' motor data")
    j = _axis_index(axis)
    q = _loops.named_pose(pose)
    _check_pose(robot, q)
    if signal not in SIGNALS:
        raise FrfError(f"signal = {signal!r}: must be one of {', '.join(SIGNALS)}")
    if realisations is None:
        realisations = 8 if signal == "multisine" and phases == "random" else 1
    if int(realisations) != realisations or realisations < 1:
        raise FrfError(f"realisations = {realisations!r}: must be an integer >= 1")
    realisations = int(realisations)
    if periods is None:
        periods = 1 if realisations > 1 else 4
    if int(periods) != periods or periods < 1 or (realisations == 1 and periods < 2):
        raise FrfError(f"periods = {periods!r}: at least 2 periods are averaged with one realisation, 1 with several "
                       "(the coherence needs 2 averages)")  # fmt: skip
    if int(transient_periods) != transient_periods or transient_periods < 1:
        raise FrfError(f"transient_periods = {transient_periods!r}: at least 1 period is discarded as transient")
    n = int(samples_per_period)
    if n != samples_per_period or n < 64:
        raise FrfError(f"samples_per_period = {samples_per_period!r}: must be an integer >= 64")
    rate = servo.servo_rate_hz
    f0 = rate / n
    nyq = rate / 2.0
    lo = 2.0 * f0 if f_min is None else float(f_min)
    hi = 0.45 * rate if f_max is None else float(f_max)
    if not (math.isfinite(hi) and hi < nyq):
        raise FrfError(f"f_max = {hi!r} Hz: must lie below the servo Nyquist frequency {nyq:g} Hz")
    if not (math.isfinite(lo) and f0 <= lo < hi):
        raise FrfError(f"f_min = {lo!r} Hz: must lie in [{f0:.6g} Hz (the line spacing), f_max = {hi:g} Hz)")
    lines = np.arange(math.ceil(lo / f0 - 1e-9), math.floor(hi / f0 + 1e-9) + 1)
    lines = lines[(lines >= 1) & (2 * lines < n)]
    if n_lines is not None:
        if int(n_lines) != n_lines or n_lines < 2:
            raise FrfError(f"n_lines = {n_lines!r}: must be an integer >= 2")
        if lines.size > n_lines:  # log-spaced bins: more power per line, the same decades covered
            lines = np.unique(np.round(np.geomspace(lines[0], lines[-1], int(n_lines))).astype(int))
    if lines.size < 2:
        raise FrfError(f"band {lo:g}–{hi:g} Hz holds {lines.size} line(s) at {f0:.6g} Hz spacing: at least 2")
    if realisations > 1 and (signal != "multisine" or phases != "random"):
        raise FrfError(f"realisations = {realisations}: several realisations need random phases (signal "
                       "'multisine', phases 'random'); a Schroeder multisine or a chirp has one")  # fmt: skip
    rng = np.random.default_rng(scenario.seed if seed is None else int(seed))
    excs = [excitation(signal, n, lines, phases=phases, seed=int(rng.integers(2**31))) for _ in range(realisations)]
    per = int(periods) + int(transient_periods)
    total = realisations * per * n
    base = _constant_scenario(scenario, q, total / rate)
    reference, speeds = None, None
    if drift is not None:
        speeds = _drift_speeds(robot, j, drift)
        reference = _drift_reference(robot, q, speeds, total, rate)
    run = prepare_run(base, reference=reference)
    limit = float(run.gains[j, G_IMAX])
    hold = float(abs(run.x[8 + j]))  # the holding current (gravity on z)
    amp = 0.1 * limit if amplitude is None else float(amplitude)
    if not (math.isfinite(amp) and amp > 0.0):
        raise FrfError(f"amplitude = {amplitude!r} A: must be a finite current > 0")
    if amp + hold >= limit:
        raise FrfError(f"amplitude = {amp:g} A plus the holding current {hold:.4g} A reaches the {JOINT_NAMES[j]}'s "
                       f"current limit {limit:g} A: lower it")  # fmt: skip
    kt = robot.drives.as_tuple()[j].motor.torque_constant
    # torque per servo sample, held over the period: each realisation played for ``per`` periods
    d_servo = np.concatenate([np.tile(e.signal, per) for e in excs]) * (amp * kt)
    run.dist[:, j] += np.repeat(d_servo, run.ratio)

    rec = np.zeros((run.n_servo, engine.N_CH, 4))
    fail = np.zeros(4)
    args = (run.pt, run.pl, run.plant, run.cfg, run.gains, run.p_nom, run.state, run.x, run.ref_q, run.ref_qd,
            run.ref_qdd, run.dist, run.ratio, run.substeps, run.delay, run.h, run.runaway, rec, fail)  # fmt: skip
    wall = time.perf_counter()
    loop = engine.compiled_loop(run.model, run.law)
    with engine.first_compile(loop):
        n_done = loop(*args, run.model, False, *engine.no_safety_arrays())
    wall = time.perf_counter() - wall
    res = finish_run(run, rec, n_done, fail, "compiled", wall)  # raises SimulationDiverged on a divergence
    peak = float(np.max(np.abs(res.current_cmd[:, j])))
    if peak >= limit * (1 - 1e-9):
        raise FrfError(f"the {JOINT_NAMES[j]}'s current command reached its limit {limit:g} A during the measurement "
                       f"(amplitude {amp:g} A): lower the amplitude")  # fmt: skip
    q_meas = res.q_meas
    slowest = None
    if speeds is not None:
        start = int(transient_periods) * n  # the measured periods of each realisation
        moving = np.flatnonzero(speeds)
        along = np.asarray(res.qd)[:, moving] * np.sign(speeds[moving])
        measured = along.reshape(realisations, per * n, moving.size)[:, start:]
        worst = np.min(measured, axis=(0, 1))
        slowest = {JOINT_NAMES[k]: float(w * np.sign(speeds[k])) for k, w in zip(moving, worst)}
        if np.min(worst) <= 0.0:
            k = int(moving[np.argmin(worst)])
            unit = "m/s" if k == 3 else "rad/s"
            count = int(np.sum(measured[..., int(np.argmin(worst))] <= 0.0))
            raise FrfError(
                f"drift of the {JOINT_NAMES[k]} = {speeds[k]:g} {unit}: it stopped or reversed on {count} of "
                f"{measured.shape[0] * measured.shape[1]} measured samples (slowest {slowest[JOINT_NAMES[k]]:.4g} "
                f"{unit}): raise the drift or lower the amplitude ({amp:g} A)"
            )
        q_meas = q_meas - (run.ref_q - q[None, :])  # the ramps out: what is left is periodic

    def spectra(sig):
        """(units, lines): the periods' DFTs at the lines; with several realisations, each realisation's periods
        averaged (a unit per realisation), else a unit per period."""
        s = np.asarray(sig, float).reshape(realisations, per, n)[:, int(transient_periods) :]
        f = np.fft.rfft(s - s.mean(axis=2, keepdims=True), axis=2)[..., lines]
        return f.mean(axis=1) if realisations > 1 else f[0]

    dd = spectra(d_servo)
    x_all = current_loop_torque(robot, servo, 2 * math.pi * f0 * lines)
    yy = np.stack([spectra(q_meas[:, k]) for k in range(4)], axis=-1)  # (units, lines, 4)
    uu = x_all * np.stack([spectra(res.current_cmd[:, k]) for k in range(4)], axis=-1)  # the controllers' torques X·a
    tt = uu.copy()
    tt[..., j] += dd  # the total torques
    s_dd = np.mean(np.abs(dd) ** 2, axis=0)
    h_dy, h_du, h_dt = (np.mean(np.conj(dd)[..., None] * v, axis=0) / s_dd[:, None] for v in (yy, uu, tt))
    s_yy, s_tt = (np.mean(np.abs(v[..., j]) ** 2, axis=0) for v in (yy, tt))
    coh = np.minimum(np.abs(h_dy[:, j]) ** 2 * s_dd / s_yy, np.abs(h_dt[:, j]) ** 2 * s_dd / s_tt)
    plant = h_dy[:, j] / h_dt[:, j]
    open_loop = -h_du[:, j] / h_dt[:, j]
    meta = {
        "signal": signal, "phases": excs[0].phases, "amplitude_a": amp, "amplitude_torque": amp * kt,
        "periods": int(periods), "transient_periods": int(transient_periods), "realisations": realisations,
        "samples_per_period": n,
        "line_spacing_hz": f0, "f_min_hz": float(lines[0] * f0), "f_max_hz": float(lines[-1] * f0),
        "peak_current_a": peak, "current_limit_a": limit, "law": servo.law, "scenario": scenario.name,
        "conditions": scenario.conditions.model_dump(mode="json"), "ideal_current_loop": servo.ideal_current_loop,
        "simulated_s": total / rate, "wall_s": wall, "drift": None if speeds is None else speeds.tolist(),
        "drift_span": None if speeds is None else (speeds * total / rate).tolist(),
        "slowest_drift_speed": slowest,
    }  # fmt: skip
    return FrfMeasurement(JOINT_NAMES[j], q, rate, int(run.delay), 2 * math.pi * f0 * lines, plant, open_loop,
                          np.clip(coh, 0.0, 1.0), h_dy, h_dt, meta)  # fmt: skip


#: what :func:`analytic_plant` does with the Coulomb/Stribeck friction: leave it out, or add its linearisation at
#: rest (:func:`scaralab.analysis.loops.rest_friction`: LuGre's bristle spring and micro-damping) on the axes that
#: do not slide
FRICTION_READINGS = ("off", "rest")


def analytic_plant(scenario: Scenario, pose, axis, frequencies, *, config=None, friction: str = "off",
                   sliding=()) -> np.ndarray:  # fmt: skip
    """The linear model's loop-at-a-time plant of ``axis`` at ``pose`` on ``frequencies`` [rad/s]: from the joint
    torque held over the servo period to the sampled position, the other axes' loops closed (``config``'s gains,
    default the scenario's), axis j's own current command cut — exact at the servo samples
    (:mod:`scaralab.analysis.loops`: plant with a torque input, delay line, sensing, the law's linear model).

    ``friction`` (with the scenario's friction on; :data:`FRICTION_READINGS`): ``"off"`` leaves the Coulomb/Stribeck
    friction out (viscous only); ``"rest"`` adds the linearisation at rest (with LuGre, the small-signal plant while
    the bristles stick) on every axis but those named in ``sliding`` (names or indices: axes that move at a constant
    speed, their friction a constant level, left out: what :func:`measure_frf` with ``drift`` estimates)."""
    import control as ct

    if friction not in FRICTION_READINGS:
        raise FrfError(f"friction = {friction!r}: must be one of {', '.join(FRICTION_READINGS)}")
    cfg = scenario.servo if config is None else config
    _, robot, cond, nominal = _loops._resolve(scenario, None, None, None)
    j = _axis_index(axis)
    rest = np.full(4, friction == "rest")
    for k in sliding:
        rest[_axis_index(k)] = False
    q = _loops.named_pose(pose)
    ts = cfg.servo_period
    law = cfg.control_law
    nmat = np.array(law.command_matrix(cfg, nominal, q), float)
    nmat[j, :] = 0.0  # axis j's loop open: its command never reaches its current loop
    eye = np.eye(4)
    names = _loops._names
    parts = [_loops._plant(robot, q, cfg, cond, nominal, rest, torque_input=True),
             _loops._delay_line(cond.delay_samples, ts), *_loops._sensing(cfg, cond),
             law.linear_controller(cfg, nominal, q), _loops._ss([], [], [], -eye, ts, names("q"), names("e"), "error"),
             _loops._ss([], [], [], nmat, ts, names("uc"), names("c"), "N")]  # fmt: skip
    sys = ct.interconnect(parts, inplist=[f"t{j}"], outlist=[f"q{j}"], check_unused=False, name="plant_j")
    abcd = tuple(np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    return _loops._freq(abcd, np.asarray(frequencies, float), ts)[:, 0, 0]


def analytic_plant_of(scenario: Scenario, meas: FrfMeasurement, *, config=None) -> np.ndarray:
    """:func:`analytic_plant` of what ``meas`` measured: at its pose and axis and lines, and with the scenario's
    friction on, the reading that matches how it was measured — the drifting axes sliding, the others at rest, for
    a measurement with ``drift``; the friction left out for one without (at rest the Coulomb/Stribeck friction has
    no linearisation a torque excitation of this amplitude measures: docs/tuning.md)."""
    drift = meas.metadata.get("drift")
    if drift is None or not scenario.conditions.friction:
        return analytic_plant(scenario, meas.q, meas.axis, meas.frequencies, config=config)
    sliding = tuple(k for k, v in enumerate(drift) if v != 0.0)
    return analytic_plant(scenario, meas.q, meas.axis, meas.frequencies, config=config, friction="rest",
                          sliding=sliding)  # fmt: skip


def model_difference(meas: FrfMeasurement, model: np.ndarray, *, f_max_hz: float, coherence: float = 0.9):
    """(worst |Δ| [dB], worst |Δ∠| [deg], lines compared) of ``meas.plant`` against ``model`` on its lines, below
    ``f_max_hz`` where the coherence exceeds ``coherence``."""
    sel = (meas.frequencies_hz <= f_max_hz) & meas.coherent(coherence)
    ratio = meas.plant[sel] / np.asarray(model)[sel]
    if not ratio.size:
        return float("nan"), float("nan"), 0
    return (float(np.max(np.abs(20 * np.log10(np.abs(ratio))))), float(np.max(np.abs(np.angle(ratio, deg=True)))),
            int(ratio.size))  # fmt: skip
