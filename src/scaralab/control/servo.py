"""Servo controller configuration (gains with their units) and the runtime controller with explicit state.

Units of the paper's Table 2 gains are not stated there; the project takes them as follows (SI, per axis; for the
Z axis read m for rad):

=====================  =========  ==========================================================================
gain                   Table 2    unit taken
=====================  =========  ==========================================================================
position PID  P        100        1/s — speed command [rad/s] per rad of position error
position PID  I        10         1/s²
position PID  D        10         ms (0.01 s) — a D of 10 s would multiply the speed-loop gain by 11 and, with
                                  any realistic current loop, destabilise it; 10 ms adds 1 %
speed PI      P        80         A·s/rad — current command [A] per rad/s of speed error
speed PI      I        10         A/rad
current PI    P        10         V/A (Ω) — voltage command per A of current error (the paper's table labels
                                  these rows "speed loop"; they are the current loop)
current PI    I        500        V/(A·s)
=====================  =========  ==========================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field, model_validator

from ..model.dynamics import gravity
from ..model.params import pack
from ..model.records import Record, Robot
from . import kernels as ck
from .layout import (
    C_ACC_ALPHA,
    C_ANTI_WINDUP,
    C_DT_CURRENT,
    C_DT_SERVO,
    C_IDEAL_CURRENT,
    C_KIND,
    C_VEL_ALPHA,
    G_AFF,
    G_CTD,
    G_CTP,
    G_EMFF,
    G_IMAX,
    G_KCI,
    G_KCP,
    G_KE,
    G_KPD,
    G_KPI,
    G_KPP,
    G_KT,
    G_KVI,
    G_KVP,
    G_TF,
    G_VFF,
    G_VMAX,
    G_WMAX,
    N_CFG,
    N_GAINS,
    N_STATE,
    S_IC,
    S_ICMD,
    S_IV,
    S_TAUFF,
    S_WEST,
    ControllerKind,
)

__all__ = [
    "AxisCascadeGains",
    "CascadeGains",
    "AxisPD",
    "ComputedTorqueGains",
    "ServoConfig",
    "ServoController",
    "ControllerState",
    "Measurement",
    "Reference",
    "Command",
    "ControllerKind",
    "low_pass_alpha",
]


class AxisCascadeGains(Record):
    """Gains of one axis' cascade (units in the module docstring); defaults are the paper's Table 2."""

    position_p: float = Field(default=100.0, ge=0.0)
    position_i: float = Field(default=10.0, ge=0.0)
    position_d: float = Field(default=0.010, ge=0.0)
    derivative_filter: float = Field(default=0.5e-3, gt=0.0, description="time constant of the D filter [s]")
    speed_p: float = Field(default=80.0, ge=0.0)
    speed_i: float = Field(default=10.0, ge=0.0)
    current_p: float = Field(default=10.0, ge=0.0)
    current_i: float = Field(default=500.0, ge=0.0)
    velocity_feedforward: float | None = Field(
        default=None,
        ge=0.0,
        le=1.0,
        description="fraction of the reference velocity added to the speed command; None: 1 with the decoupling "
        "feedforward (whose torque would otherwise be fought by a speed loop commanded to rest), 0 for the plain "
        "cascade (the paper's baseline)",
    )
    acceleration_feedforward: float = Field(
        default=0.0,
        ge=0.0,
        description="A·s²/rad: current per rad/s² of the "
        "(low-passed) reference acceleration; J_axis/K_t is the natural value",
    )


class CascadeGains(Record):
    shoulder: AxisCascadeGains = AxisCascadeGains()
    elbow: AxisCascadeGains = AxisCascadeGains()
    wrist: AxisCascadeGains = AxisCascadeGains()
    z: AxisCascadeGains = AxisCascadeGains()

    def as_tuple(self):
        return (self.shoulder, self.elbow, self.wrist, self.z)


class AxisPD(Record):
    """PD outer loop of computed torque on one axis: ë + Kd·ė + Kp·e = 0 with Kp = ωn², Kd = 2ζωn.

    The paper's eq. 47 in its corrected form (u = q̈d + 2λė + λ²e) is ωn = λ, ζ = 1: see :meth:`critical`.
    """

    natural_frequency: float = Field(default=60.0, gt=0.0, description="ωn [rad/s]")
    damping: float = Field(default=1.0, gt=0.0, description="ζ [-]")

    @classmethod
    def critical(cls, lam: float) -> "AxisPD":
        """Critically damped error dynamics ë + 2λė + λ²e = 0 (the corrected eq. 47–48)."""
        return cls(natural_frequency=lam, damping=1.0)

    @property
    def kp(self) -> float:
        return self.natural_frequency**2

    @property
    def kd(self) -> float:
        return 2.0 * self.damping * self.natural_frequency


class ComputedTorqueGains(Record):
    shoulder: AxisPD = AxisPD()
    elbow: AxisPD = AxisPD()
    wrist: AxisPD = AxisPD()
    z: AxisPD = AxisPD()

    def as_tuple(self):
        return (self.shoulder, self.elbow, self.wrist, self.z)


class ServoConfig(Record):
    """Everything the servo needs besides the robot: law, gains, rates and signal filters.

    servo_rate_hz : position/speed (or computed-torque) loop rate (paper: 4 kHz)
    current_loop_ratio : the current loop runs this many times per servo sample (integer ≥ 1)
    ideal_current_loop : current follows its command instantly (no electrical dynamics)
    velocity_filter_hz : cut-off of the first-order filter on the encoder difference (None: plain difference)
    acceleration_filter_hz : cut-off of the low-pass on the acceleration feedforward (None: unfiltered)
    speed_command_limit : speed command limit as a multiple of each joint's velocity limit
    back_emf_feedforward : add K_e·ω̂ to the current loop's voltage
    anti_windup : conditional integration in every loop (off: integrators run on through saturation)
    """

    kind: ControllerKind = ControllerKind.INDEPENDENT
    cascade: CascadeGains = CascadeGains()
    computed_torque: ComputedTorqueGains = ComputedTorqueGains()
    servo_rate_hz: float = Field(default=4000.0, gt=0.0)
    current_loop_ratio: int = Field(default=4, ge=1)
    ideal_current_loop: bool = False
    velocity_filter_hz: float | None = Field(default=1500.0, gt=0.0)
    acceleration_filter_hz: float | None = Field(default=100.0, gt=0.0)
    speed_command_limit: float = Field(default=1.5, gt=0.0)
    back_emf_feedforward: bool = True
    anti_windup: bool = True

    @model_validator(mode="after")
    def _filters_below_nyquist(self):
        for name in ("velocity_filter_hz", "acceleration_filter_hz"):
            fc = getattr(self, name)
            if fc is not None and fc >= self.servo_rate_hz / 2:
                raise ValueError(
                    f"{name} = {fc!r} Hz must be below the servo Nyquist rate {self.servo_rate_hz / 2!r} Hz"
                )
        return self

    @property
    def servo_period(self) -> float:
        return 1.0 / self.servo_rate_hz

    @property
    def base_period(self) -> float:
        """The simulator's base tick: one current-loop period."""
        return 1.0 / (self.servo_rate_hz * self.current_loop_ratio)


def low_pass_alpha(cutoff_hz: float | None, dt: float) -> float:
    """Coefficient a of y += a·(x − y) for a first-order low-pass (exact step-invariant discretisation)."""
    if cutoff_hz is None:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


def pack_controller(config: ServoConfig, nominal: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cfg, gains, nominal params) arrays for the compiled kernels; the nominal robot must have drives."""
    if nominal.drives is None:
        raise ValueError(f"robot {nominal.name!r} has no drives: the servo needs motor and encoder data")
    cfg = np.zeros(N_CFG)
    cfg[C_KIND] = float(int(config.kind))
    cfg[C_DT_SERVO] = config.servo_period
    cfg[C_DT_CURRENT] = config.base_period
    cfg[C_VEL_ALPHA] = low_pass_alpha(config.velocity_filter_hz, config.servo_period)
    cfg[C_ACC_ALPHA] = low_pass_alpha(config.acceleration_filter_hz, config.servo_period)
    cfg[C_IDEAL_CURRENT] = 1.0 if config.ideal_current_loop else 0.0
    cfg[C_ANTI_WINDUP] = 1.0 if config.anti_windup else 0.0
    gains = np.zeros((4, N_GAINS))
    for j, (cg, pd, drive, lim) in enumerate(
        zip(
            config.cascade.as_tuple(),
            config.computed_torque.as_tuple(),
            nominal.drives.as_tuple(),
            nominal.limits.as_tuple(),
        )
    ):
        g = gains[j]
        g[G_KPP], g[G_KPI], g[G_KPD], g[G_TF] = cg.position_p, cg.position_i, cg.position_d, cg.derivative_filter
        g[G_KVP], g[G_KVI], g[G_KCP], g[G_KCI] = cg.speed_p, cg.speed_i, cg.current_p, cg.current_i
        if cg.velocity_feedforward is not None:
            g[G_VFF] = cg.velocity_feedforward
        else:
            g[G_VFF] = 1.0 if config.kind is ControllerKind.DECOUPLED_FEEDFORWARD else 0.0
        g[G_AFF] = cg.acceleration_feedforward
        g[G_CTP], g[G_CTD] = pd.kp, pd.kd
        m = drive.motor
        g[G_KT], g[G_KE] = m.torque_constant, m.back_emf
        g[G_IMAX] = min(m.peak_current, lim.effort / m.torque_constant)
        g[G_VMAX] = m.bus_voltage
        g[G_WMAX] = config.speed_command_limit * lim.velocity
        g[G_EMFF] = 1.0 if config.back_emf_feedforward else 0.0
    return cfg, gains, pack(nominal)


@dataclass(frozen=True)
class Measurement:
    """What the controller sees at a tick: encoder positions (SI, already quantised) and measured currents [A]."""

    q: np.ndarray
    current: np.ndarray


@dataclass(frozen=True)
class Reference:
    """Reference position, velocity and acceleration at a tick (each (4,))."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


@dataclass(frozen=True)
class Command:
    """Controller output: current command [A], the torque it stands for (K_t·i) [N·m / N], voltage [V]."""

    current: np.ndarray
    torque: np.ndarray
    voltage: np.ndarray


@dataclass(frozen=True)
class ControllerState:
    """The controller's whole state: per-axis loop memories (4, N_STATE) and the latest voltage command."""

    axes: np.ndarray
    voltage: np.ndarray

    def copy(self) -> "ControllerState":
        return ControllerState(self.axes.copy(), self.voltage.copy())

    @property
    def velocity_estimate(self) -> np.ndarray:
        return self.axes[:, S_WEST].copy()


class ServoController:
    """A runtime servo controller holding its *nominal* robot, driven one base tick at a time.

    ``step(state, tick, measurement, reference)`` returns ``(command, new_state)`` without touching ``state``.
    The servo loop runs on ticks that are multiples of ``config.current_loop_ratio``; the current loop on every
    tick. The same compiled kernels run inside :func:`scaralab.simulate`.
    """

    def __init__(self, config: ServoConfig, nominal: Robot):
        self.config = config
        self.nominal = nominal
        self._cfg, self._gains, self._nominal = pack_controller(config, nominal)
        self._work = np.zeros((3, 4))

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cfg, gains, nominal params) as the compiled kernels read them (copies)."""
        return self._cfg.copy(), self._gains.copy(), self._nominal.copy()

    def initial_state(self) -> ControllerState:
        """All loop memories zero: the drive just enabled."""
        return ControllerState(np.zeros((4, N_STATE)), np.zeros(4))

    def settled_state(self, q, *, voltage=None) -> ControllerState:
        """The loops in their steady state holding the pose ``q`` (as a drive enabled well before the move).

        The current command is the nominal holding current G(q)/K_t; the plain cascade's speed-loop integrator
        carries it (the feedforward laws supply it themselves); the current-loop integrators hold ``voltage``
        [V per axis] (the winding's resistive drop, which only the plant knows; default zero).
        """
        state = self.initial_state()
        hold = gravity(self.nominal, np.asarray(q, float)) / self._gains[:, G_KT]
        state.axes[:, S_ICMD] = hold
        if self.config.kind is ControllerKind.INDEPENDENT:
            ki = self._gains[:, G_KVI]
            state.axes[:, S_IV] = np.where(ki > 0, hold / np.where(ki > 0, ki, 1.0), 0.0)
        if voltage is not None:
            kc = self._gains[:, G_KCI]
            state.axes[:, S_IC] = np.where(kc > 0, np.asarray(voltage, float) / np.where(kc > 0, kc, 1.0), 0.0)
        return state

    def step(self, state: ControllerState, tick: int, measurement: Measurement, reference: Reference):
        new = state.copy()
        q = np.asarray(measurement.q, dtype=float)
        cur = np.asarray(measurement.current, dtype=float)
        if tick % self.config.current_loop_ratio == 0:
            ck.servo_step(
                self._cfg,
                self._gains,
                self._nominal,
                new.axes,
                q,
                np.asarray(reference.q, float).reshape(1, 4),
                np.asarray(reference.qd, float).reshape(1, 4),
                np.asarray(reference.qdd, float).reshape(1, 4),
                0,
                self._work,
            )
        i_cmd = new.axes[:, S_ICMD].copy()
        ck.current_step(self._cfg, self._gains, new.axes, i_cmd, cur, new.voltage)
        cmd = Command(current=i_cmd, torque=i_cmd * self._gains[:, G_KT], voltage=new.voltage.copy())
        return cmd, new

    def feedforward_torque(self, state: ControllerState) -> np.ndarray:
        """The inverse-dynamics feedforward (decoupled cascade) or computed torque of the latest servo sample."""
        return state.axes[:, S_TAUFF].copy()
