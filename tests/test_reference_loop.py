"""The compiled engine against a loop written again, in plain NumPy, from the documented semantics.

``Engine.REFERENCE`` (tests/test_sim.py) runs the engine's own loop source interpreted and calls the same compiled
servo, RK4 and dynamics kernels, so an error in any of them is in both paths. The loop below shares none of that
code. It is written from docs/simulation.md ("Plant", "Controllers", "The engine") and the units of
:mod:`scaralab.control.servo`, and reads only the records (robot, :class:`ServoConfig`, :class:`Conditions`):

* plant: M(q) q̈ + C(q, q̇) q̇ + G(q) = K_t·i_cmd + τ_dist − τ_friction(q̇) (ideal current loop), with M by columns
  of :func:`scaralab.model.newton_euler.rnea` at q̇ = 0 (minus its gravity column) and C q̇ + G from rnea at q̈ = 0,
  τ_friction = F_v q̇ + (F_c + F_s exp(−(q̇/v_s)²)) tanh(q̇/v_smooth), integrated by a classical RK4 written here;
* sensing: encoder positions floor(q/quantum)·quantum; the velocity estimate is the first-order low-pass
  (step-invariant, y += (1 − e^{−2π f_c T})(x − y)) of the backward difference of the encoder positions;
* the controllers: the cascade position PID (parallel form, D on the error through the first-order filter
  K_d s/(T_f s + 1), discretised backward Euler) → speed PI → current command, each output clipped (speed command
  ``speed_command_limit`` × the joint's velocity limit, current min(peak current, effort/K_t)) with conditional
  integration (an integrator holds while its output saturates and its error drives it further in; the integral
  term of a sample uses the errors of the samples before it); velocity feedforward; the decoupling feedforward
  τ_ff = M̂(q_d)ā_d + Ĉ(q_d, q̇_d)q̇_d + Ĝ and computed torque τ = M̂(q)(ā_d + K_p e + K_d ė + K_i∫e) + Ĉ(q, q̂̇)q̂̇ + Ĝ,
  both from rnea of the *nominal* robot, ā_d the low-passed reference acceleration;
* the settled start (the true holding current commanded, the integrators carrying what the law does not supply);
* the engine: the tick grid t_k = k·h, the servo on ticks k ≡ 0 (mod r), the computation-delay line (filled with
  the settled command), the recording order (sample n records the state at t_k before the plant step, the command
  that became active), the disturbance held over each tick, ``substeps`` RK4 steps per tick.

Each case runs both ways and must agree to the tolerances below (see there for what was measured). Each of these
mutants of the engine or the kernels failed it (issue 13; numba caches cleared after each edit): the speed PI's
integral sign; the D filter's (T_f + T) → (T_f + 2T); the anti-windup condition at the upper limit; the velocity
estimate filtered with the acceleration filter's coefficient; the acceleration feedforward on the unfiltered
reference; computed torque's ė without q̇_d; a sample of delay with ``delay_samples = 0``; round for floor in the
encoder; the new instead of the active command recorded; an RK4 weight; the Stribeck term's sign; the disturbance
held per servo sample instead of per base tick. Most moved the current commands by 0.1–20 A; the smallest
(one count of encoder difference) by 0.5 A, against a tolerance of 1e-9 A.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

import scaralab
from scaralab.control import AxisCascadeGains, AxisPD, CascadeGains, ComputedTorqueGains, ServoConfig
from scaralab.model.newton_euler import rnea
from scaralab.model.records import Payload, Robot
from scaralab.sim import AxisDisturbance, Conditions, Disturbances, Scenario, simulate

ROBOT = scaralab.paper_robot(friction="smoothed")  # the friction this reference writes (LuGre: test_lugre_friction)

# Agreement, measured on the three cases below (paper robot, 30–50 ms each): the true positions, the encoder
# positions and the velocity estimates agree to the bit; the true velocities to 2e-15 rad/s, the current commands
# to 1e-12 A and the torques to 2e-12 N·m (rounding: rnea against the closed-form kernels, np.linalg.solve against
# the adjugate, reached through the speed PI's 80 A·s/rad). The tolerances leave a margin of about 10³ over that,
# and TOL_Q is 10⁶ times below one encoder count (1.57e-6 rad, 1e-7 m).
TOL_Q = 1e-12  # rad or m
TOL_QD = 1e-12  # rad/s or m/s (true and estimated velocity)
TOL_I = 1e-9  # A (current command); torques [N·m or N] get TOL_TAU
TOL_TAU = 1e-9 * 100  # the largest torque constant is Z's 100 N/A


# --------------------------------------------------------------------------------------------------------------
# the reference trajectory and the cases
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RefSample:
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True)
class CosineMove:
    """q_d(t) = q0 + a·(1 − cos ωt)/2 per axis: a smooth move with a non-zero acceleration from t = 0."""

    q0: tuple[float, float, float, float]
    amplitude: tuple[float, float, float, float]
    omega: float
    duration: float

    def sample(self, t):
        t = np.asarray(t, float)[..., None]
        a = np.asarray(self.amplitude) / 2.0
        wt = self.omega * t
        q = np.asarray(self.q0) + a * (1.0 - np.cos(wt))
        return RefSample(q, a * self.omega * np.sin(wt), a * self.omega**2 * np.cos(wt))


@dataclass(frozen=True)
class Case:
    name: str
    servo: ServoConfig
    conditions: Conditions
    robot: Robot = ROBOT
    nominal: Robot = ROBOT
    duration: float = 0.05
    saturates: bool = True  # a current command reaches its limit and anti-windup holds an integrator
    # the move: starts between encoder counts (z = 0.1 m would sit on a count boundary, where a rounding-level
    # difference in the true state could flip the floor)
    trajectory: CosineMove = field(
        default_factory=lambda: CosineMove(
            q0=(0.3, 1.2, -0.7, 0.10000005), amplitude=(0.05, -0.04, 0.06, 0.002), omega=40.0, duration=0.05
        )
    )

    def scenario(self) -> Scenario:
        return Scenario(
            robot=self.robot,
            nominal=self.nominal,
            trajectory=self.trajectory,
            servo=self.servo,
            conditions=self.conditions,
            duration=self.duration,
            name=self.name,
        )


def _with_link_masses(robot: Robot, factor: float) -> Robot:
    data = robot.model_dump()
    for link in data["links"].values():
        link["mass"] *= factor
    data["name"] = f"{robot.name}-mass-{factor}"
    return Robot(**data)


WAFER = Payload(mass=0.128, offset=0.25, inertia=0.5 * 0.128 * 0.15**2)  # 300 mm wafer centred on the tool point

CASES = [
    # the plain cascade: friction, realistic encoders, an initial offset that drives the speed command and the
    # current into their limits (anti-windup acts), a torque step on the elbow; one current tick per servo sample
    Case(
        name="independent",
        servo=ServoConfig(law="independent", ideal_current_loop=True, current_loop_ratio=1),
        conditions=Conditions(
            friction=True,
            initial_offset=(0.004, -0.003, 0.002, 0.0005),
            disturbance=Disturbances(elbow=AxisDisturbance(step=0.8, step_time=0.02)),
        ),
    ),
    # the decoupling feedforward on a plant carrying a wafer the controller does not know of; two base ticks per
    # servo sample (a disturbance sine sampled on the base ticks), one sample of computation delay, acceleration
    # feedforward on the elbow, no velocity filter
    Case(
        name="decoupled_feedforward",
        servo=ServoConfig(
            law="decoupled_feedforward",
            ideal_current_loop=True,
            current_loop_ratio=2,
            velocity_filter_hz=None,
            acceleration_filter_hz=200.0,
            cascade=CascadeGains(elbow=AxisCascadeGains(acceleration_feedforward=0.01, derivative_filter=1e-3)),
        ),
        conditions=Conditions(
            friction=True,
            delay_samples=1,
            initial_offset=(0.0, 0.001, 0.0, 0.0),
            disturbance=Disturbances(
                shoulder=AxisDisturbance(sine_amplitude=0.5, sine_frequency=400.0, sine_phase=0.3),
            ),
        ),
        robot=ROBOT.with_payload(WAFER),
        nominal=ROBOT,
        duration=0.03,
        saturates=False,
    ),
    # computed torque from a nominal model with 10 % heavier links, an integral on Z, two samples of delay, two RK4
    # substeps per tick, no friction; the wrist and Z offsets saturate their currents (Z's integral then holds)
    Case(
        name="computed_torque",
        servo=ServoConfig(
            law="computed_torque",
            ideal_current_loop=True,
            current_loop_ratio=1,
            computed_torque=ComputedTorqueGains(z=AxisPD(natural_frequency=60.0, integral=2.0e4)),
        ),
        conditions=Conditions(friction=False, delay_samples=2, substeps=2, initial_offset=(0.002, 0.0, -0.05, -0.005)),
        nominal=_with_link_masses(ROBOT, 1.1),
        duration=0.04,
    ),
]


# --------------------------------------------------------------------------------------------------------------
# the reference loop
# --------------------------------------------------------------------------------------------------------------

_UNIT = np.eye(4)


def _rnea_terms(robot: Robot, q, qd):
    """(M(q), C(q, q̇)q̇ + G(q)) from one batched rnea call: rows 0–3 give G + M e_k, row 4 G, row 5 Cq̇ + G."""
    qs = np.broadcast_to(q, (6, 4))
    qds = np.zeros((6, 4))
    qds[5] = qd
    qdds = np.zeros((6, 4))
    qdds[:4] = _UNIT
    tau = rnea(robot, qs, qds, qdds)
    return (tau[:4] - tau[4]).T, tau[5]


class ReferencePlant:
    """The true robot with an ideal current loop: x = (q, q̇), inputs (current command, disturbance) held."""

    def __init__(self, robot: Robot, friction: bool):
        self.robot = robot
        drives = robot.drives.as_tuple()
        self.kt = np.array([d.motor.torque_constant for d in drives])
        f = [d.friction for d in drives]
        zero = np.zeros(4)
        self.fv = np.array([x.viscous for x in f]) if friction else zero
        self.fc = np.array([x.coulomb for x in f]) if friction else zero
        self.fs = np.array([x.stribeck for x in f]) if friction else zero
        self.vs = np.array([x.stribeck_velocity for x in f])
        self.vsm = np.array([x.smoothing_velocity for x in f])

    def rhs(self, x, current, dist):
        q, qd = x[:4], x[4:]
        friction = self.fv * qd + (self.fc + self.fs * np.exp(-((qd / self.vs) ** 2))) * np.tanh(qd / self.vsm)
        m, bias = _rnea_terms(self.robot, q, qd)
        qdd = np.linalg.solve(m, self.kt * current + dist - friction - bias)
        return np.concatenate([qd, qdd])

    def rk4(self, x, current, dist, h):
        k1 = self.rhs(x, current, dist)
        k2 = self.rhs(x + 0.5 * h * k1, current, dist)
        k3 = self.rhs(x + 0.5 * h * k2, current, dist)
        k4 = self.rhs(x + h * k3, current, dist)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _alpha(cutoff_hz, dt):
    """First-order low-pass y += α(x − y), step-invariant: α = 1 − e^{−2π f_c T}; no filter: α = 1."""
    return 1.0 if cutoff_hz is None else 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def _clip_and_integrate(u_unsat, limit, integral, error, dt, anti_windup):
    """The output clipped to ±limit; the integral advanced by error·dt unless (anti-windup on) the output is
    saturated and the error pushes it further in (conditional integration). Vectorised over the axes."""
    pushing = ((u_unsat > limit) & (error >= 0.0)) | ((u_unsat < -limit) & (error <= 0.0))
    hold = pushing & anti_windup
    return np.clip(u_unsat, -limit, limit), np.where(hold, integral, integral + error * dt), hold


class ReferenceController:
    """The servo law of one ServoConfig on a nominal robot, vectorised over the four axes."""

    def __init__(self, config: ServoConfig, nominal: Robot, *, hold_current):
        self.law = config.law
        self.nominal = nominal
        self.dt = 1.0 / config.servo_rate_hz
        self.av = _alpha(config.velocity_filter_hz, self.dt)
        self.aa = _alpha(config.acceleration_filter_hz, self.dt)
        self.aw = bool(config.anti_windup)
        cg = config.cascade.as_tuple()
        pd = config.computed_torque.as_tuple()
        self.kpp = np.array([g.position_p for g in cg])
        self.kpi = np.array([g.position_i for g in cg])
        self.kpd = np.array([g.position_d for g in cg])
        self.tf = np.array([g.derivative_filter for g in cg])
        self.kvp = np.array([g.speed_p for g in cg])
        self.kvi = np.array([g.speed_i for g in cg])
        default_vff = 1.0 if self.law == "decoupled_feedforward" else 0.0
        self.vff = np.array([default_vff if g.velocity_feedforward is None else g.velocity_feedforward for g in cg])
        self.aff = np.array([g.acceleration_feedforward for g in cg])
        self.ct_kp = np.array([p.natural_frequency**2 for p in pd])
        self.ct_kd = np.array([2.0 * p.damping * p.natural_frequency for p in pd])
        self.ct_ki = np.array([p.integral for p in pd])
        motors = [d.motor for d in nominal.drives.as_tuple()]
        limits = nominal.limits.as_tuple()
        self.kt = np.array([m.torque_constant for m in motors])
        self.i_max = np.array([min(m.peak_current, lim.effort / m.torque_constant) for m, lim in zip(motors, limits)])
        self.w_max = np.array([config.speed_command_limit * lim.velocity for lim in limits])
        # loop memories
        self.first = True
        self.q_prev = np.zeros(4)
        self.w_est = np.zeros(4)
        self.acc_f = np.zeros(4)
        self.e_prev = np.zeros(4)
        self.d_f = np.zeros(4)
        self.i_pos = np.zeros(4)  # position-loop integral (computed torque: ∫e)
        self.i_speed = np.zeros(4)
        self.command = np.zeros(4)
        self.tau_ff = np.zeros(4)
        self.saturated = 0  # samples with a current command at its limit (what the case exercises)
        self.held = 0  # samples at which conditional integration held an integrator
        self.hold_current = np.asarray(hold_current, float)

    def settle(self, q0):
        """Steady state holding q0: the true holding current commanded; the integrators carry what the law does
        not supply from its nominal model (the speed integral in the cascades; computed torque's ∫e where K_i > 0)."""
        self.command = self.hold_current.copy()
        g_nom = rnea(self.nominal, q0, np.zeros(4), np.zeros(4))
        if self.law == "computed_torque":
            m_nom, _ = _rnea_terms(self.nominal, q0, np.zeros(4))
            denom = np.diagonal(m_nom) * self.ct_ki
            gap = self.hold_current * self.kt - g_nom
            self.i_pos = np.divide(gap, denom, out=np.zeros(4), where=denom != 0)
        else:
            supplied = g_nom / self.kt if self.law == "decoupled_feedforward" else 0.0
            self.i_speed = np.divide(self.hold_current - supplied, self.kvi, out=np.zeros(4), where=self.kvi != 0)

    def step(self, q_meas, r_q, r_qd, r_qdd):
        dt = self.dt
        e = r_q - q_meas
        if self.first:  # the first sample: no difference yet, the filters start on their inputs
            self.q_prev = q_meas.copy()
            self.w_est = np.zeros(4)
            self.acc_f = r_qdd.copy()
            self.e_prev = e.copy()
            self.first = False
        raw = (q_meas - self.q_prev) / dt
        self.w_est = self.w_est + self.av * (raw - self.w_est)
        self.q_prev = q_meas.copy()
        self.acc_f = self.acc_f + self.aa * (r_qdd - self.acc_f)
        if self.law == "computed_torque":
            ed = r_qd - self.w_est
            v = self.ct_kp * e + self.ct_kd * ed + self.ct_ki * self.i_pos
            tau = rnea(self.nominal, q_meas, self.w_est, self.acc_f + v)
            i_unsat = tau / self.kt
            self.command, self.i_pos, hold = _clip_and_integrate(i_unsat, self.i_max, self.i_pos, e, dt, self.aw)
            self.tau_ff = tau
        else:
            if self.law == "decoupled_feedforward":
                tau_ff = rnea(self.nominal, r_q, r_qd, self.acc_f)
            else:
                tau_ff = np.zeros(4)
            # D term: T_f ḋ + d = K_d ė, backward Euler: T_f (d_n − d_{n−1})/T + d_n = K_d (e_n − e_{n−1})/T
            self.d_f = (self.tf * self.d_f + self.kpd * (e - self.e_prev)) / (self.tf + dt)
            self.e_prev = e
            w_unsat = self.kpp * e + self.kpi * self.i_pos + self.d_f + self.vff * r_qd
            w_cmd, self.i_pos, hold_w = _clip_and_integrate(w_unsat, self.w_max, self.i_pos, e, dt, self.aw)
            ev = w_cmd - self.w_est
            i_unsat = self.kvp * ev + self.kvi * self.i_speed + tau_ff / self.kt + self.aff * self.acc_f
            self.command, self.i_speed, hold_i = _clip_and_integrate(i_unsat, self.i_max, self.i_speed, ev, dt, self.aw)
            hold = hold_w | hold_i
            self.tau_ff = tau_ff
        self.saturated += int(np.any(np.abs(self.command) >= self.i_max))
        self.held += int(np.any(hold))
        return self.command


def _disturbance(dist: Disturbances, t: float) -> np.ndarray:
    """Step (from step_time on) plus sine, per axis, at time t (no noise in these cases)."""
    out = np.zeros(4)
    for j, d in enumerate(dist.as_tuple()):
        assert d.noise_std == 0.0, "the reference loop has no noise generator"
        out[j] = (d.step if t >= d.step_time else 0.0) + d.sine_amplitude * math.sin(
            2.0 * math.pi * d.sine_frequency * t + d.sine_phase
        )
    return out


def reference_run(case: Case):
    """The case through the reference loop: the recorded channels (n_servo, 4) by SimulationResult name, and the
    controller (for what it exercised)."""
    cfg, cond = case.servo, case.conditions
    assert cfg.ideal_current_loop and not cond.ideal_sensors and not cond.ideal_velocity
    robot = case.robot
    ratio, substeps, delay = cfg.current_loop_ratio, cond.substeps, cond.delay_samples
    h = 1.0 / (cfg.servo_rate_hz * ratio)  # one base tick
    n_servo = int(round(case.duration * cfg.servo_rate_hz))
    quantum = np.array([d.encoder.quantum(rotary=j < 3) for j, d in enumerate(robot.drives.as_tuple())])
    plant = ReferencePlant(robot, cond.friction)

    ref0 = case.trajectory.sample(np.array([0.0]))
    q0 = ref0.q[0]
    x = np.concatenate([q0 + np.asarray(cond.initial_offset), ref0.qd[0]])
    hold = rnea(robot, q0, np.zeros(4), np.zeros(4)) / plant.kt  # the true holding current
    ctrl = ReferenceController(cfg, case.nominal, hold_current=hold)
    if cond.settled_start:
        ctrl.settle(q0)
    line = [ctrl.command.copy() for _ in range(delay)]  # computation-delay line, oldest first
    active = ctrl.command.copy()

    names = ("t", "q_ref", "q", "qd", "q_meas", "qd_est", "current_cmd", "torque_cmd", "current", "voltage")
    rec = {k: np.zeros((n_servo, 4)) for k in (*names, "torque_ff", "disturbance")}
    for k in range(n_servo * ratio):
        t_k = k * h
        d_k = _disturbance(cond.disturbance, t_k)
        if k % ratio == 0:
            n = k // ratio
            q_meas = np.floor(x[:4] / quantum) * quantum
            r = case.trajectory.sample(np.array([t_k]))
            new = ctrl.step(q_meas, r.q[0], r.qd[0], r.qdd[0]).copy()
            if delay:
                line.append(new)
                active = line.pop(0)
            else:
                active = new
            rec["t"][n] = t_k
            rec["q_ref"][n] = r.q[0]
            rec["q"][n] = x[:4]
            rec["qd"][n] = x[4:]
            rec["q_meas"][n] = q_meas
            rec["qd_est"][n] = ctrl.w_est
            rec["current_cmd"][n] = active
            rec["torque_cmd"][n] = active * ctrl.kt  # the torque the command stands for (nominal K_t)
            rec["current"][n] = active  # an ideal current loop: the current is its command
            rec["torque_ff"][n] = ctrl.tau_ff
            rec["disturbance"][n] = d_k
        for _ in range(substeps):
            x = plant.rk4(x, active, d_k, h / substeps)
    return rec, ctrl


# --------------------------------------------------------------------------------------------------------------
# the tests
# --------------------------------------------------------------------------------------------------------------


def _max_diff(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_compiled_engine_agrees_with_the_independent_reference_loop(case):
    ref, ctrl = reference_run(case)
    res = simulate(case.scenario())
    n = ref["q"].shape[0]
    assert res.q.shape == (n, 4)
    # the case exercises what it claims: the loops moved, a current command saturated and anti-windup held an
    # integrator (the conditions under which a wrong limit or a wrong anti-windup rule shows)
    assert _max_diff(ref["q"][-1], ref["q"][0]) > 1e-3
    if case.saturates:
        assert ctrl.saturated > 0 and ctrl.held > 0, (ctrl.saturated, ctrl.held)
    # the engine samples the reference at n / f_servo and the disturbance at k·h: the same instants to a rounding
    np.testing.assert_allclose(res.t, ref["t"][:, 0], rtol=0.0, atol=1e-15)
    diffs = {
        "q": (_max_diff(res.q, ref["q"]), TOL_Q),
        "q_ref": (_max_diff(res.q_ref, ref["q_ref"]), TOL_Q),
        "q_meas": (_max_diff(res.q_meas, ref["q_meas"]), TOL_Q),
        "qd": (_max_diff(res.qd, ref["qd"]), TOL_QD),
        "qd_est": (_max_diff(res.qd_est, ref["qd_est"]), TOL_QD),
        "current_cmd": (_max_diff(res.current_cmd, ref["current_cmd"]), TOL_I),
        "current": (_max_diff(res.current, ref["current"]), TOL_I),
        "torque_cmd": (_max_diff(res.torque_cmd, ref["torque_cmd"]), TOL_TAU),
        "torque_ff": (_max_diff(res.torque_ff, ref["torque_ff"]), TOL_TAU),
        "voltage": (_max_diff(res.voltage, 0.0), 0.0),
        "disturbance": (_max_diff(res.disturbance, ref["disturbance"]), 1e-12),
    }
    bad = {k: v for k, v in diffs.items() if not v[0] <= v[1]}
    assert not bad, f"{case.name}: engine and reference loop differ (max |diff|, tolerance): {bad}"
