"""``simulate``: run a scenario (robot + controller + trajectory + conditions) through the multi-rate engine."""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .._version import __version__
from ..control.layout import C_VEL_MEASURED, G_IMAX
from ..control.servo import ServoConfig, ServoController
from ..errors import ParameterError, ScaralabError
from ..model.dynamics import gravity
from ..model.records import JOINT_NAMES, Robot
from . import engine
from .conditions import Conditions, Mismatch, disturbance_signal, nominal_robot
from .result import Event, SimulationResult
from .safety import Safety, SafetyArrays, check_safety, safety_arrays, safety_events

__all__ = [
    "Engine",
    "Scenario",
    "SimulationDiverged",
    "simulate",
    "ReferenceTrajectory",
    "PreparedRun",
    "prepare_run",
    "reference_arrays",
    "divergence_message",
    "divergence_event",
    "run_metadata",
    "finish_run",
]


class Engine(enum.Enum):
    """Which implementation runs the loop."""

    COMPILED = "compiled"  # numba, cached on disk
    REFERENCE = "reference"  # the same loop source run by the Python interpreter


class ReferenceTrajectory(Protocol):
    """What the simulator needs of a trajectory (every :class:`scaralab.trajectory.Trajectory` has it)."""

    @property
    def duration(self) -> float: ...

    def sample(self, t): ...


class SimulationDiverged(ScaralabError, RuntimeError):
    """The plant state became non-finite or ran away; ``result`` holds everything recorded up to then."""

    def __init__(self, message: str, result: SimulationResult):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class Scenario:
    """One run: the true robot, the controller, the reference, the conditions, the duration and the seed.

    ``nominal`` (the controller's model) defaults to the true robot altered by ``mismatch``; ``safety`` switches on
    the drive safety functions (``docs/safety.md``; None: none, and the loop is the plain one).
    """

    robot: Robot
    trajectory: ReferenceTrajectory
    servo: ServoConfig = ServoConfig()
    conditions: Conditions = Conditions()
    mismatch: Mismatch = Mismatch()
    duration: float | None = None
    seed: int = 0
    name: str = "scenario"
    nominal: Robot | None = None
    spec: dict[str, Any] = field(default_factory=dict)
    safety: Safety | None = None

    def __post_init__(self):
        if self.safety is not None:  # against the robot's joint limits and motors, the run's end and runaway speed
            check_safety(
                self.safety, self.robot, run_end=self.run_duration(), runaway_factor=self.conditions.runaway_factor
            )

    def run_duration(self) -> float:
        return float(self.trajectory.duration if self.duration is None else self.duration)


@dataclass
class PreparedRun:
    """Everything the compiled loop needs for one scenario (the arrays ``simulate`` hands to the engine).

    Built by :func:`prepare_run`; ``simulate`` and the batched sweep engine both start from it, so a run inside a
    sweep gets exactly the arrays a single ``simulate`` gets.
    """

    scenario: Scenario
    nominal: Robot
    pt: tuple
    pl: tuple
    plant: np.ndarray
    model: int
    law: str  # the control law's kernel key (a compiled variant is one plant model and one law kernel)
    cfg: np.ndarray
    gains: np.ndarray
    p_nom: np.ndarray
    state: np.ndarray
    x: np.ndarray
    t: np.ndarray
    ref_q: np.ndarray
    ref_qd: np.ndarray
    ref_qdd: np.ndarray
    dist: np.ndarray
    ratio: int
    substeps: int
    delay: int
    h: float
    runaway: np.ndarray
    duration: float
    safety: SafetyArrays | None = None

    @property
    def n_servo(self) -> int:
        return int(self.ref_q.shape[0])


def _reference(scenario: Scenario, n_servo: int, rate: float):
    t = np.arange(n_servo) / rate
    ref = scenario.trajectory.sample(t)
    ref_q, ref_qd, ref_qdd = (np.ascontiguousarray(np.asarray(a, float)) for a in (ref.q, ref.qd, ref.qdd))
    for name, arr in (("reference q", ref_q), ("reference qd", ref_qd), ("reference qdd", ref_qdd)):
        if arr.shape != (n_servo, 4):
            raise ValueError(f"{name} has shape {arr.shape}: expected ({n_servo}, 4) from trajectory.sample(t)")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} holds non-finite values")
    return t, ref_q, ref_qd, ref_qdd


#: the largest record a run may allocate [GiB] (a servo sample records N_CH × 4 doubles: 1.9 h at 4 kHz)
MAX_RECORD_GIB = 8.0


def _n_servo(scenario: Scenario) -> int:
    """Servo samples of the run (its duration at the servo rate), checked."""
    cfg_s = scenario.servo
    duration = scenario.run_duration()
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration = {duration!r} s: must be a finite number > 0")
    n_servo = duration * cfg_s.servo_rate_hz
    gib = n_servo * engine.N_CH * 4 * 8 / 2**30
    if gib > MAX_RECORD_GIB:
        raise ValueError(
            f"duration = {duration!r} s needs {n_servo:.3g} servo samples, {gib:.3g} GiB of records: at most "
            f"{MAX_RECORD_GIB:g} GiB (split the run)"
        )
    n_servo = int(round(n_servo))
    if n_servo < 1:
        raise ValueError(
            f"duration = {duration!r} s is shorter than one servo period ({cfg_s.servo_period!r} s at "
            f"{cfg_s.servo_rate_hz!r} Hz)"
        )
    return n_servo


def reference_arrays(scenario: Scenario):
    """``(t, ref_q, ref_qd, ref_qdd)``: the scenario's reference sampled at its servo instants (what
    :func:`prepare_run` samples; pass it back as ``reference=`` to share it between runs)."""
    return _reference(scenario, _n_servo(scenario), scenario.servo.servo_rate_hz)


def prepare_run(scenario: Scenario, *, reference=None) -> PreparedRun:
    """The engine's inputs for ``scenario`` (validated): controller arrays, plant arrays, reference, disturbance,
    initial state.

    ``reference`` optionally gives ``(t, ref_q, ref_qd, ref_qdd)`` already sampled from this scenario's trajectory
    at its servo rate and duration (a sweep shares one sampled reference between samples whose trajectory is the
    same); the arrays are only read.
    """
    if getattr(scenario, "plan", None) is not None:
        raise ParameterError(
            [("trajectory", "a transfer-sequence scenario runs segment by segment: use simulate(), not one uncut run")]
        )
    robot = scenario.robot
    cfg_s = scenario.servo
    cond = scenario.conditions
    if robot.drives is None:
        raise ParameterError(
            [
                (
                    "robot.drives",
                    f"robot {robot.name!r} has no drives: a simulation needs each axis's motor, encoder and friction. "
                    "Size them from the robot's limits with scaralab.size_drives(robot), or in its robot file add the "
                    '[drives.shoulder], [drives.elbow], [drives.wrist], [drives.z] tables or the line drives = "sized"',
                )
            ]
        )
    n_servo = _n_servo(scenario)
    duration = scenario.run_duration()
    rng = np.random.default_rng(scenario.seed)
    nominal = scenario.nominal or nominal_robot(robot, scenario.mismatch, rng)
    ctrl = ServoController(cfg_s, nominal)
    cfg, gains, p_nom = ctrl.arrays
    cfg[C_VEL_MEASURED] = 1.0 if cond.ideal_velocity else 0.0
    pt, pl, plant, model = engine.plant_arrays(
        robot, friction=cond.friction, ideal_sensors=cond.ideal_sensors, ideal_current=cfg_s.ideal_current_loop
    )
    safety = None
    if scenario.safety is not None:
        if not isinstance(scenario.safety, Safety):
            raise ValueError(f"scenario.safety = {scenario.safety!r}: must be a Safety record or None")
        model += engine.MODEL_SAFETY
        safety = safety_arrays(
            scenario.safety, robot, gains, base_period=cfg_s.base_period, ratio=cfg_s.current_loop_ratio
        )

    ratio = cfg_s.current_loop_ratio
    if reference is None:
        t, ref_q, ref_qd, ref_qdd = _reference(scenario, n_servo, cfg_s.servo_rate_hz)
    else:
        t, ref_q, ref_qd, ref_qdd = reference
        if ref_q.shape != (n_servo, 4):
            raise ValueError(f"reference q has shape {ref_q.shape}: expected ({n_servo}, 4)")
    h = cfg_s.base_period
    dist = disturbance_signal(cond.disturbance, n_servo * ratio, h, rng)

    # initial state: the plant at rest on the reference start; loops settled (holding currents preset)
    x = np.zeros(engine.N_X)
    x[:4] = ref_q[0] + np.asarray(cond.initial_offset, float)
    x[4:8] = ref_qd[0]
    if cond.settled_start:
        # the winding carries the true holding current, at the resistive voltage the current loop then holds
        motors = [d.motor for d in robot.drives.as_tuple()]
        x[8:12] = gravity(robot, ref_q[0]) / [m.torque_constant for m in motors]
        state = ctrl.settled_state(ref_q[0], current=x[8:12], voltage=x[8:12] * [m.resistance for m in motors]).axes
    else:
        state = ctrl.initial_state().axes
    runaway = np.array([cond.runaway_factor * lim.velocity for lim in robot.limits.as_tuple()])
    return PreparedRun(
        scenario=scenario,
        nominal=nominal,
        pt=pt,
        pl=pl,
        plant=plant,
        model=model,
        law=ctrl.law.compiled_key,
        cfg=cfg,
        gains=gains,
        p_nom=p_nom,
        state=state,
        x=x,
        t=t,
        ref_q=ref_q,
        ref_qd=ref_qd,
        ref_qdd=ref_qdd,
        dist=dist,
        ratio=ratio,
        substeps=cond.substeps,
        delay=cond.delay_samples,
        h=h,
        runaway=runaway,
        duration=duration,
        safety=safety,
    )


def divergence_message(status: int, axis: int, value: float, t_fail: float, runaway: np.ndarray) -> str:
    """The message of a diverged run (engine ``fail`` status, axis, value, time)."""
    what = "became non-finite" if status == engine.STATUS_NONFINITE else f"exceeds the runaway limit ±{runaway[axis]:g}"
    return (
        f"simulation diverged at t = {t_fail:.6g} s: {JOINT_NAMES[axis]} "
        f"{'velocity' if status == engine.STATUS_RUNAWAY else 'state'} = {value:.6g} {what}"
    )


def simulate(scenario: Scenario, *, engine_kind: Engine = Engine.COMPILED) -> SimulationResult:
    """Run ``scenario`` and return its :class:`SimulationResult`.

    Raises :class:`SimulationDiverged` (with the partial result attached) if the run blows up.
    """
    if not isinstance(engine_kind, Engine):
        raise ValueError(f"engine_kind = {engine_kind!r}: must be an Engine member")
    if getattr(scenario, "plan", None) is not None:  # a transfer sequence runs segment by segment (sim/sequence.py)
        from .sequence import simulate_sequence

        return simulate_sequence(scenario, engine_kind=engine_kind)
    run = prepare_run(scenario)
    n_servo, gains, h = run.n_servo, run.gains, run.h
    rec = np.zeros((n_servo, engine.N_CH, 4))
    fail = np.zeros(4)
    safety = run.safety
    if safety is None:
        ref_args = (run.ref_q, run.ref_qd, run.ref_qdd)
        safety_args = engine.no_safety_arrays()  # run_loop's placeholders: the plain loop never reads them
    else:
        # the loop writes the reference each axis follows into its own copies, and derates its own current limits
        ref_args = tuple(a.copy() for a in (run.ref_q, run.ref_qd, run.ref_qdd))
        drive_state = np.zeros((n_servo, 4))
        safety_args = (safety.scfg, safety.sst, safety.sev, drive_state)
        gains = gains.copy()
    wall = time.perf_counter()
    # fmt: off
    args = (run.pt, run.pl, run.plant, run.cfg, gains, run.p_nom, run.state, run.x, *ref_args, run.dist, run.ratio,
            run.substeps, run.delay, h, run.runaway, rec, fail)
    # fmt: on
    if engine_kind is Engine.COMPILED:
        loop = engine.compiled_loop(run.model, run.law)
        with engine.first_compile(loop):
            n_done = loop(*args, run.model, False, *safety_args)
    else:
        safe = engine.is_safety_model(run.model)
        n_done = engine.run_loop(*args, run.model, safe, run.law, False, *safety_args)
    wall = time.perf_counter() - wall

    safety_series = {}
    extra_events = []
    if safety is not None:
        extra_events = safety_events(safety, h)
        safety_series = {"q_cmd": ref_args[0], "qd_cmd": ref_args[1], "drive_state": drive_state}
    return finish_run(run, rec, n_done, fail, engine_kind.value, wall, events=extra_events, series=safety_series)


def divergence_event(fail, h: float, runaway: np.ndarray) -> Event:
    """The "diverged" event of the engine's ``fail`` = [status, tick, axis, value] (``h`` the tick [s]); its detail
    is :func:`divergence_message`."""
    status, tick, axis, value = int(fail[0]), int(fail[1]), int(fail[2]), float(fail[3])
    t_fail = tick * h
    return Event("diverged", t_fail, JOINT_NAMES[axis], value, divergence_message(status, axis, value, t_fail, runaway))


def finish_run(run: PreparedRun, rec, n_done: int, fail, engine_name: str, wall: float, *, events=(), series=None):
    """The :class:`SimulationResult` of a finished loop: ``rec`` (n_servo, N_CH, 4) as the engine records it,
    ``n_done`` samples of it written, ``fail`` the engine's [status, tick, axis, value]; ``events`` (besides the
    current-limit ones, found here) and ``series`` (optional series by name, (n_servo, 4) each) are added.

    Raises :class:`SimulationDiverged` with the partial result when ``fail`` reports a divergence.
    """
    t, h = run.t, run.h
    events = sorted([*_limit_events(rec[:n_done], t[:n_done], run.gains), *events], key=lambda e: e.time)
    series = series or {}
    status = int(fail[0])
    metadata = run_metadata(run, engine_name, wall, partial=status != engine.STATUS_OK)
    ref_q, ref_qd, ref_qdd = run.ref_q, run.ref_qd, run.ref_qdd
    if status != engine.STATUS_OK:
        ev = divergence_event(fail, h, run.runaway)
        msg = ev.detail
        events.append(ev)
        raise SimulationDiverged(
            msg, _result(rec[:n_done], t[:n_done], ref_q, ref_qd, ref_qdd, events, metadata, series)
        )
    return _result(rec, t, ref_q, ref_qd, ref_qdd, events, metadata, series)


def run_metadata(run: PreparedRun, engine_name: str, wall: float, *, partial: bool) -> dict[str, Any]:
    """The metadata of a run's :class:`SimulationResult` (what it ran, on what, with which settings).

    ``engine_name``: the implementation that ran the loop (an :class:`Engine` value, or ``"outside"`` for a plant
    of the caller's, :mod:`scaralab.sim.outside`); ``partial``: the run diverged and holds the samples up to then.
    """
    scenario = run.scenario
    cfg_s, cond = scenario.servo, scenario.conditions
    return {
        "scenario": scenario.name,
        "spec": scenario.spec,
        "seed": scenario.seed,
        "scaralab_version": __version__,
        "engine": engine_name,
        "robot": scenario.robot.name,
        "robot_record": scenario.robot.to_dict(),
        "nominal_robot": run.nominal.name,
        "controller": cfg_s.law,
        "servo_rate_hz": cfg_s.servo_rate_hz,
        "current_loop_ratio": run.ratio,
        "substeps": cond.substeps,
        "duration": run.duration,
        "move_time": float(scenario.trajectory.duration),
        "wall_time_s": wall,
        "servo_config": cfg_s.model_dump(mode="json"),
        "conditions": cond.model_dump(mode="json"),
        "mismatch": scenario.mismatch.model_dump(mode="json"),
        "safety": None if scenario.safety is None else scenario.safety.model_dump(mode="json"),
        "partial": partial,  # a diverged run: the samples up to the divergence only
    }


def _limit_events(rec: np.ndarray, t: np.ndarray, gains: np.ndarray):
    for j in range(4):
        lim = gains[j, G_IMAX]
        hit = np.flatnonzero(np.abs(rec[:, engine.CH_ICMD, j]) >= lim * (1 - 1e-12))
        if hit.size:
            k = int(hit[0])
            yield Event(
                "current_limit",
                float(t[k]),
                JOINT_NAMES[j],
                float(rec[k, engine.CH_ICMD, j]),
                f"current command reached its limit ±{lim:g} A ({hit.size} samples in all)",
            )


def _result(rec, t, ref_q, ref_qd, ref_qdd, events, metadata, safety_series) -> SimulationResult:
    n = rec.shape[0]
    c = engine
    return SimulationResult(
        t=t[:n].copy(),
        q_ref=ref_q[:n].copy(),
        qd_ref=ref_qd[:n].copy(),
        qdd_ref=ref_qdd[:n].copy(),
        q=rec[:, c.CH_Q].copy(),
        qd=rec[:, c.CH_QD].copy(),
        q_meas=rec[:, c.CH_QM].copy(),
        qd_est=rec[:, c.CH_WEST].copy(),
        current_cmd=rec[:, c.CH_ICMD].copy(),
        torque_cmd=rec[:, c.CH_TAU].copy(),
        current=rec[:, c.CH_I].copy(),
        voltage=rec[:, c.CH_V].copy(),
        torque_ff=rec[:, c.CH_TAUFF].copy(),
        disturbance=rec[:, c.CH_DIST].copy(),
        events=tuple(events),
        metadata=metadata,
        **{k: v[:n].copy() for k, v in safety_series.items()},
    )
