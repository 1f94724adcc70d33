"""A scenario's controller run against a plant of the caller's (MuJoCo, a hardware-in-the-loop rig, any model).

:func:`simulate_with_plant` does everything around the plant exactly as the engine (:mod:`scaralab.sim.engine`)
does, so that a plant equal to scaralab's gives scaralab's result (``tests/test_outside_plant.py``: to 1e-9 rad
against MuJoCo through ``examples/mujoco_plant.py``, and bit for bit against scaralab's own plant written as an
outside one):

- the same preparation as :func:`scaralab.simulate`: the nominal robot drawn from ``scenario.mismatch`` with the
  scenario's seed, the reference sampled at the servo instants, the disturbance signal, the initial state (on the
  reference start plus ``initial_offset``; with ``settled_start`` the loops settled, the windings carrying the
  true holding current at their resistive voltage);
- the tick grid: tick k at k·h (h = one current-loop period), the servo loop on every ``current_loop_ratio``-th
  tick; at a servo tick the encoders sample the plant (quantised: floor(q/quantum)·quantum, unless
  ``ideal_sensors``), the servo loop computes a current command that enters the computation-delay line
  (``delay_samples``), and the signals are recorded (the plant state *before* the tick's step, as the engine
  records it); on every tick the current loop runs on the measured winding current (not with an ideal current
  loop), then the plant steps by h with the inputs held;
- the divergence check after each servo period (a non-finite state, or a speed beyond ``runaway_factor`` times the
  velocity limit), raising :class:`~scaralab.sim.simulate.SimulationDiverged` with the partial result;
- the result: a :class:`~scaralab.sim.result.SimulationResult` like ``simulate``'s (metadata ``engine =
  "outside"``), current-limit events included.

What the plant must do (:class:`OutsidePlant`): ``reset(state)`` once with the initial state, then ``step(u, dt)``
every tick, returning the state at the end of the tick. With an ideal current loop it applies ``u.torque`` —
the *true* torque constant times the active current command (the controller's ``Command.torque`` uses its nominal
K_t, which differs under a torque-constant mismatch); with simulated windings it integrates them from
``u.voltage`` and returns their currents. It adds ``u.disturbance`` to the joint torques, and models its own
friction: the scenario's friction (``conditions.friction``) and ``substeps`` belong to scaralab's plant and are not
applied here. Drive safety functions run inside the compiled loop only; a scenario with them is refused.

The controller, too, may be the caller's (``controller=``, an :class:`OutsideController`: generated C code in the
loop, :mod:`scaralab.codegen`): it gets the prepared run once, then the encoder readings at every servo tick and
the current commands and measured currents at every current-loop tick, and returns the commands. The default,
:class:`LawController`, is the scenario's own law (its compiled step and the drive's current loop), so that
``simulate_with_plant(s, EnginePlant(s))`` stays the engine's run bit for bit.

Speed: scaralab's own plant (an :class:`EnginePlant` whose ``step`` is not overridden) is advanced by
:meth:`EnginePlant.advance` directly (the engine's compiled ``plant_substeps``, without the per-tick
:class:`PlantInput` / :class:`PlantState`); and a controller that offers ``current_period(plant, i_act, dist, dt,
ideal)`` (the SIL controller of :mod:`scaralab.codegen.sil`: its C current step and the plant in one compiled call)
runs a whole servo period's current-loop ticks and plant steps in one call, returning the plant state at the end and
the first tick's measured current and voltage (None: tick by tick). Both give the per-tick protocol's result bit
for bit (``tests/test_codegen.py``, ``test_the_period_in_one_c_call_equals_the_tick_by_tick_loop_bit_for_bit``;
``tests/test_outside_plant.py``, whose plants that override ``step`` take the protocol).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..control.blocks import current_step
from ..control.laws import kernel_step
from ..control.layout import G_KT, N_WORK, S_ICMD, S_TAUFF, S_WEST
from ..errors import ParameterError
from . import engine
from .result import SimulationResult
from .simulate import PreparedRun, Scenario, finish_run, prepare_run

__all__ = [
    "PlantState",
    "PlantInput",
    "OutsidePlant",
    "EnginePlant",
    "ServoOutput",
    "OutsideController",
    "LawController",
    "simulate_with_plant",
]


@dataclass(frozen=True)
class PlantState:
    """The plant's state in scaralab's order (θS, θE, θW, z): positions [rad, m], velocities [rad/s, m/s] and
    winding currents [A] (read only with simulated windings), each (4,)."""

    q: np.ndarray
    qd: np.ndarray
    current: np.ndarray


@dataclass(frozen=True)
class PlantInput:
    """What the plant gets for one tick, held over it, each (4,) in scaralab's order.

    current : the active current command [A] (the command computed ``delay_samples`` servo samples earlier)
    torque : the torque [N·m] or force [N] an ideal current loop applies: the true K_t × ``current``
    voltage : the current loop's voltage command [V] (zero with an ideal current loop)
    disturbance : the scenario's disturbance torque/force of the tick [N·m, N], to add to the joint torques
    ideal_current_loop : True: apply ``torque``; False: drive the windings with ``voltage``
    """

    current: np.ndarray
    torque: np.ndarray
    voltage: np.ndarray
    disturbance: np.ndarray
    ideal_current_loop: bool


class OutsidePlant(Protocol):
    """A plant :func:`simulate_with_plant` can drive."""

    def reset(self, state: PlantState) -> None:
        """Start from ``state`` (called once, before the first tick)."""

    def step(self, u: PlantInput, dt: float) -> PlantState:
        """Advance by one tick ``dt`` [s] with ``u`` held; return the state at the end of the tick."""


class EnginePlant:
    """scaralab's own plant (the engine's RK4 step of the mechanics, windings and friction of ``scenario``'s robot
    and conditions) as an outside plant: a template for yours, and the reference that proves
    :func:`simulate_with_plant` does what the engine does (with it, the result equals ``simulate``'s bit for bit)."""

    def __init__(self, scenario: Scenario):
        cond = scenario.conditions
        self.pt, self.pl, _, self.model = engine.plant_arrays(
            scenario.robot,
            friction=cond.friction,
            ideal_sensors=cond.ideal_sensors,
            ideal_current=scenario.servo.ideal_current_loop,
        )
        self.substeps = cond.substeps
        self.x: tuple = ()

    def reset(self, state: PlantState) -> None:
        self.x = tuple(float(v) for v in (*state.q, *state.qd, *state.current))
        self.z = (0.0, 0.0, 0.0, 0.0)  # LuGre bristle deflections (the engine's x[12:16]): unloaded at the start

    def advance(self, current: np.ndarray, voltage: np.ndarray, disturbance: np.ndarray, dt: float) -> np.ndarray:
        """:meth:`step` on the inputs themselves (the active current command, the voltage command, the disturbance,
        each (4,)): the state (12,) = q, q̇, i at the end of the tick. The engine's compiled
        :func:`~scaralab.sim.engine.plant_substeps` (the ``substeps`` RK4 steps, every plant model) in one call;
        :func:`simulate_with_plant` calls it directly for an :class:`EnginePlant` (no :class:`PlantInput` and
        :class:`PlantState` built per tick)."""
        inputs = (*current.tolist(), *voltage.tolist(), *disturbance.tolist())
        xs = engine.plant_substeps(self.model, self.pt, self.pl, self.x + self.z, inputs, dt / self.substeps,
                                   self.substeps)  # fmt: skip
        self.x, self.z = xs[:12], xs[12:]
        return np.array(self.x)

    def step(self, u: PlantInput, dt: float) -> PlantState:
        x = self.advance(*(np.asarray(a, dtype=float) for a in (u.current, u.voltage, u.disturbance)), dt)
        return PlantState(q=x[:4], qd=x[4:8], current=x[8:12])


@dataclass(frozen=True)
class ServoOutput:
    """What a controller returns for one servo tick, each (4,): the current command [A] (it enters the delay
    line), the velocity estimate and the model torque (recorded as ``qd_est`` and ``torque_ff``)."""

    current: np.ndarray
    velocity_estimate: np.ndarray
    model_torque: np.ndarray


class OutsideController(Protocol):
    """A controller :func:`simulate_with_plant` can run in the loop. It may also offer ``current_period`` (see the
    module: a servo period of its current loop and scaralab's own plant in one call; the SIL controller does)."""

    def reset(self, run: PreparedRun) -> None:
        """Start from ``run.state`` (the law's initial state, :func:`~scaralab.sim.simulate.prepare_run`), with
        ``run.ref_q``, ``run.ref_qd``, ``run.ref_qdd`` the reference at the servo instants (called once)."""

    def servo(self, n: int, q_meas: np.ndarray, qd_meas: np.ndarray) -> ServoOutput:
        """Servo sample ``n`` from the encoder positions and the measured velocities (used only with an ideal
        velocity sensor)."""

    def current(self, i_cmd: np.ndarray, i_meas: np.ndarray) -> np.ndarray:
        """One current-loop tick: the voltage command [V] (4,) for the active current command and the measured
        winding current (called only with simulated windings)."""


class LawController:
    """The scenario's own control law as an :class:`OutsideController`: its compiled step on the prepared run's
    arrays (advancing ``run.state`` in place) and the drive's current loop (:func:`scaralab.control.blocks.
    current_step`)."""

    def reset(self, run: PreparedRun) -> None:
        self.cfg, self.gains, self.nominal, self.state = run.cfg, run.gains, run.p_nom, run.state
        self.ref = (run.ref_q, run.ref_qd, run.ref_qdd)
        self.step = kernel_step(run.law)
        self.work = np.zeros((N_WORK, 4))
        self.v = np.zeros(4)

    def servo(self, n: int, q_meas: np.ndarray, qd_meas: np.ndarray) -> ServoOutput:
        s = self.state
        self.step(self.cfg, self.gains, self.nominal, s, q_meas, qd_meas, *self.ref, n, self.work)
        return ServoOutput(s[:, S_ICMD].copy(), s[:, S_WEST].copy(), s[:, S_TAUFF].copy())

    def current(self, i_cmd: np.ndarray, i_meas: np.ndarray) -> np.ndarray:
        current_step(self.cfg, self.gains, self.state, i_cmd, i_meas, self.v)
        return self.v.copy()


def _checked_state(s, tick: int) -> PlantState:
    if not isinstance(s, PlantState):
        raise TypeError(f"plant.step returned {type(s).__name__} at tick {tick}: it must return a PlantState")
    for name in ("q", "qd", "current"):
        v = np.asarray(getattr(s, name), float)
        if v.shape != (4,):
            raise ValueError(f"plant state {name} at tick {tick} has shape {v.shape}: expected (4,), scaralab's order")
    return s


def simulate_with_plant(
    scenario: Scenario, plant: OutsidePlant, *, controller: OutsideController | None = None
) -> SimulationResult:
    """Run ``scenario``'s controller (or ``controller``: :class:`OutsideController`) against ``plant`` (see the
    module) and return the :class:`SimulationResult`."""
    if scenario.safety is not None:
        raise ParameterError(
            [("scenario.safety", "drive safety functions run inside the compiled loop only: simulate() runs them")]
        )
    run = prepare_run(scenario)
    gains = run.gains
    ideal = scenario.servo.ideal_current_loop
    ratio, delay, h = run.ratio, run.delay, run.h
    quantum = run.plant[:, engine.PL_QUANT]
    kt_true = run.plant[:, engine.PL_KT].copy()
    n_servo = run.n_servo
    rec = np.zeros((n_servo, engine.N_CH, 4))
    fail = np.zeros(4)
    ctrl = LawController() if controller is None else controller
    v = np.zeros(4)
    line = np.repeat(run.state[:, S_ICMD][None, :], max(delay, 1), axis=0)  # the engine's delay line
    i_act = run.state[:, S_ICMD].copy()
    ctrl.reset(run)
    x = run.x
    plant.reset(PlantState(q=x[:4].copy(), qd=x[4:8].copy(), current=x[8:12].copy()))
    q, qd, cur = x[:4].copy(), x[4:8].copy(), x[8:12].copy()
    # scaralab's own plant is advanced by its compiled step directly (EnginePlant.advance); any other plant (a
    # subclass that overrides step included) gets the PlantInput / PlantState protocol, checked on every tick
    direct = type(plant).step is EnginePlant.step and isinstance(plant, EnginePlant)
    fast_period = direct and callable(getattr(ctrl, "current_period", None))
    has_quantum = quantum > 0.0
    q_div = np.where(has_quantum, quantum, 1.0)
    dist = run.dist
    wall = time.perf_counter()
    n_done = n_servo
    for n in range(n_servo):
        k = n * ratio
        qm = np.where(has_quantum, np.floor(q / q_div) * quantum, q)
        out = ctrl.servo(n, qm, qd.copy())
        if delay > 0:
            slot = n % delay
            i_act = line[slot].copy()
            line[slot] = out.current
        else:
            i_act = np.array(out.current, dtype=float)
        r = rec[n]
        r[engine.CH_Q], r[engine.CH_QD], r[engine.CH_QM] = q, qd, qm
        r[engine.CH_WEST], r[engine.CH_ICMD] = out.velocity_estimate, i_act
        r[engine.CH_TAU], r[engine.CH_TAUFF] = i_act * gains[:, G_KT], out.model_torque
        r[engine.CH_DIST] = dist[k]
        period = ctrl.current_period(plant, i_act, dist[k : k + ratio], h, ideal) if fast_period else None
        if period is not None:  # the whole servo period in one compiled call
            xa, rec[n, engine.CH_I], rec[n, engine.CH_V] = period
            q, qd, cur = xa[:4], xa[4:8], xa[8:12]
        for sub in range(0 if period is not None else ratio):
            i_meas = i_act if ideal else cur
            if not ideal:
                v = np.asarray(ctrl.current(i_act, i_meas), dtype=float)
            if sub == 0:
                rec[n, engine.CH_I], rec[n, engine.CH_V] = i_meas, v
            if direct:
                xa = plant.advance(i_act, v, dist[k + sub], h)
                q, qd, cur = xa[:4], xa[4:8], xa[8:12]
            else:
                u = PlantInput(
                    current=i_act.copy(),
                    torque=kt_true * i_act,
                    voltage=v.copy(),
                    disturbance=dist[k + sub].copy(),
                    ideal_current_loop=ideal,
                )
                s = _checked_state(plant.step(u, h), k + sub)
                q, qd, cur = (np.array(a, dtype=float) for a in (s.q, s.qd, s.current))
        status = _divergence(q, qd, cur, ideal, run.runaway, fail, (n + 1) * ratio)
        if status:
            n_done = n + 1
            break
    wall = time.perf_counter() - wall
    return finish_run(run, rec, n_done, fail, "outside", wall)


def _divergence(q, qd, cur, ideal: bool, runaway: np.ndarray, fail: np.ndarray, tick: int) -> bool:
    """The engine's check after a servo period: a non-finite state (winding currents only with simulated
    windings; the engine's are zero otherwise), or a speed beyond its runaway limit. Fills ``fail``."""
    if np.isfinite(q).all() and np.isfinite(qd).all() and (ideal or np.isfinite(cur).all()):
        if (np.abs(qd) <= runaway).all():
            return False
    x = np.concatenate([q, qd, np.zeros(4) if ideal else cur])
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        fail[:] = (engine.STATUS_NONFINITE, tick, bad[0] % 4, x[bad[0]])
        return True
    fast = np.flatnonzero(np.abs(qd) > runaway)
    if fast.size:
        fail[:] = (engine.STATUS_RUNAWAY, tick, fast[0], qd[fast[0]])
        return True
    return False
