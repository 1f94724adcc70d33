"""Servo controller configuration (gains with their units) and the runtime controller with explicit state.

The paper's Table 2 gives one set of gains for all three rotary axes — position PID P = 100, I = 10, D = 10; speed
PI P = 80, I = 10; current PI P = 10, I = 500 (the last two rows mislabelled "speed loop") — without units or the
form of the PID. The kernels run the *parallel* form u = K_p·e + K_i·∫e + K_d·ė; :class:`Table2Reading` turns the
printed numbers into parallel gains under each plausible reading, and :func:`table2_gains` builds them. The default
(:attr:`Table2Reading.SERIES`) reads every I as an integral *rate* 1/T_i [1/s] of the ideal form P·(e + I·∫e), so
K_i = P·I, and D = 10 as a derivative gain of 10 ms:

=====================  =========  ===============  ==========================================================
gain                   Table 2    parallel value   unit
=====================  =========  ===============  ==========================================================
position PID  P        100        100              1/s — speed command [rad/s] per rad of position error
position PID  I        10         1000             1/s² (I = 1/T_i = 10 /s, zero at 10 rad/s)
position PID  D        10         0.010            s (10 ms)
speed PI      P        80         80               A·s/rad — current command [A] per rad/s of speed error
speed PI      I        10         800              A/rad (zero at 10 rad/s)
current PI    P        10         10               V/A (Ω) — voltage per A of current error
current PI    I        500        5000             V/(A·s) (zero at 500 rad/s = R/L of a 2 ms winding)
=====================  =========  ===============  ==========================================================

Why this reading (measured by the reproduction's units appendix, ``scaralab reproduce``, on both of the paper's
moves under realistic conditions; ``tests/test_experiments.py`` pins each claim): it is the only reading under
which both the independent and the decoupled cascade are in position within about 0.5 s of the end of a move with
or without velocity feedforward — with the paper's 1.5 s shoulder move, steady state in about 2 s, as its
Section V says — and it puts the current PI's zero (500 rad/s) on the pole of a 2 ms winding, the usual design
K_p/K_i = L/R (the paper robot's windings are assumed so). Read as a plain gain (``PARALLEL``), the position
integrator's zero sits at 0.1 rad/s: with velocity feedforward the loops still settle, but without it (the paper's
structure as drawn) the error after a move decays with τ ≈ 10 s, about 1500 counts left 2 s after the move, and
the current PI's zero at 50 rad/s would need 20 ms windings. D as T_d = 10 ms inside the ideal form
(``SERIES_TD``, K_d = P·T_d = 1 s) leaves a limit cycle of tens of counts that never settles; D = 10 s
(``PARALLEL_D_SECONDS``) one of thousands of counts; I as an integral time in ms (``INTEGRAL_TIME_MS``) drives the
wrist into errors of 0.3 rad. The Z axis uses the same gains (for Z read m for rad, N for N·m).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from pydantic import Field, SerializeAsAny, model_validator

from ..errors import ParameterError
from ..model.dynamics import gravity
from ..model.records import Record, Robot
from .blocks import current_step, low_pass_alpha
from .laws import LAWS, get_law, law_step
from .laws.computed_torque import OUTER_MAX_ORDER
from .layout import C_VEL_MEASURED, G_KT, N_WORK, S_ICMD, S_TAUFF, S_WEST

__all__ = [
    "Table2Reading",
    "table2_gains",
    "AxisCascadeGains",
    "CascadeGains",
    "AxisPD",
    "ComputedTorqueGains",
    "AxisOuterLoop",
    "OuterLoops",
    "ServoConfig",
    "ServoController",
    "ControllerState",
    "Measurement",
    "Reference",
    "Command",
    "low_pass_alpha",
    "pack_controller",
]


class Table2Reading(enum.Enum):
    """Readings of the paper's unit-less Table 2 gains (P, I, D of each loop) as parallel-form gains.

    ``I`` and ``D`` below are the printed numbers; every reading keeps P as printed.
    """

    #: I as an integral rate 1/T_i of the ideal form P·(e + I∫e): K_i = P·I; D = 10 ms as a parallel gain (default)
    SERIES = "series"
    #: the ideal form throughout: K_i = P·I and D as a derivative time T_d in ms, K_d = P·D·1 ms (= 1 s)
    SERIES_TD = "series_td"
    #: I as a plain parallel gain, K_i = I; D in ms, K_d = D·1 ms (the project's first reading)
    PARALLEL = "parallel"
    #: I as a plain parallel gain; D in seconds, K_d = D·1 s
    PARALLEL_D_SECONDS = "parallel_d_seconds"
    #: I as an integral time T_i in ms, K_i = P/(I·1 ms); D = 10 ms as a parallel gain
    INTEGRAL_TIME_MS = "integral_time_ms"


#: The printed Table 2 values (the same on every axis).
TABLE2 = MappingProxyType(
    {
        "position_p": 100.0,
        "position_i": 10.0,
        "position_d": 10.0,
        "speed_p": 80.0,
        "speed_i": 10.0,
        "current_p": 10.0,
        "current_i": 500.0,
    }
)


def table2_gains(reading: "Table2Reading" = Table2Reading.SERIES) -> dict[str, float]:
    """The parallel-form gains (the fields of :class:`AxisCascadeGains`) of Table 2 under ``reading``."""
    if not isinstance(reading, Table2Reading):
        raise ValueError(f"reading = {reading!r}: must be a Table2Reading member")
    t = TABLE2
    ms = 1e-3

    def integral(p: float, i: float) -> float:
        if reading in (Table2Reading.SERIES, Table2Reading.SERIES_TD):
            return p * i
        if reading is Table2Reading.INTEGRAL_TIME_MS:
            return p / (i * ms)
        return i

    if reading is Table2Reading.SERIES_TD:
        kd = t["position_p"] * t["position_d"] * ms
    elif reading is Table2Reading.PARALLEL_D_SECONDS:
        kd = t["position_d"]
    else:
        kd = t["position_d"] * ms
    return {
        "position_p": t["position_p"],
        "position_i": integral(t["position_p"], t["position_i"]),
        "position_d": kd,
        "speed_p": t["speed_p"],
        "speed_i": integral(t["speed_p"], t["speed_i"]),
        "current_p": t["current_p"],
        "current_i": integral(t["current_p"], t["current_i"]),
    }


_DEFAULT = table2_gains(Table2Reading.SERIES)


class AxisCascadeGains(Record):
    """Gains of one axis' cascade in parallel form (units in the module docstring); defaults are the paper's Table 2
    under the default reading (:func:`table2_gains`)."""

    position_p: float = Field(default=_DEFAULT["position_p"], ge=0.0)
    position_i: float = Field(default=_DEFAULT["position_i"], ge=0.0)
    position_d: float = Field(default=_DEFAULT["position_d"], ge=0.0)
    derivative_filter: float = Field(default=0.5e-3, gt=0.0, description="time constant of the D filter [s]")
    speed_p: float = Field(default=_DEFAULT["speed_p"], ge=0.0)
    speed_i: float = Field(default=_DEFAULT["speed_i"], ge=0.0)
    current_p: float = Field(default=_DEFAULT["current_p"], ge=0.0)
    current_i: float = Field(default=_DEFAULT["current_i"], ge=0.0)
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
    speed_schedule_inertia: float | None = Field(
        default=None,
        gt=0.0,
        description="a gain schedule over the pose: the inertia J_s [kg·m², kg for z] at which speed_p and speed_i "
        "hold; the speed PI's output is scaled by M̂_jj(q)/J_s at the measured pose every servo sample (the "
        "speed-loop crossover then stays where it is at J_s, whatever the pose); None: fixed gains",
    )

    @classmethod
    def table2(cls, reading: Table2Reading = Table2Reading.SERIES, **changes) -> "AxisCascadeGains":
        """Table 2 under ``reading``, with any field overridden by ``changes``."""
        return cls(**{**table2_gains(reading), **changes})


class CascadeGains(Record):
    shoulder: AxisCascadeGains = AxisCascadeGains()
    elbow: AxisCascadeGains = AxisCascadeGains()
    wrist: AxisCascadeGains = AxisCascadeGains()
    z: AxisCascadeGains = AxisCascadeGains()

    def as_tuple(self):
        return (self.shoulder, self.elbow, self.wrist, self.z)


class AxisPD(Record):
    """PD (optionally PID) outer loop of computed torque on one axis: v = Kp·e + Kd·ė + Ki·∫e, so that with an exact
    model ë + Kd·ė + Kp·e (+ Ki·∫e) = 0, with Kp = ωn², Kd = 2ζωn.

    The paper's eq. 47 in its corrected form (u = q̈d + 2λė + λ²e) is ωn = λ, ζ = 1: see :meth:`critical`.
    ``integral`` Ki [1/s³] removes the static error that a model error leaves (e.g. Z gravity with a wrong mass);
    the error dynamics s³ + Kd s² + Kp s + Ki is stable for 0 ≤ Ki < Kp·Kd. The integral stops while the current
    command saturates in its direction (anti-windup).
    """

    natural_frequency: float = Field(default=60.0, gt=0.0, description="ωn [rad/s]")
    damping: float = Field(default=1.0, gt=0.0, description="ζ [-]")
    integral: float = Field(default=0.0, ge=0.0, description="Ki [1/s³]")

    @model_validator(mode="after")
    def _integral_stable(self):
        if self.integral >= self.kp * self.kd:  # the dotted path <…>.integral = … (a ParameterError)
            raise ParameterError(
                [("integral", f"= {self.integral!r} must be < Kp·Kd = {self.kp * self.kd!r} (Routh–Hurwitz limit of "
                  "the error dynamics s³ + Kd s² + Kp s + Ki)")]
            )  # fmt: skip
        return self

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


class AxisOuterLoop(Record):
    """Computed torque's outer loop on one axis as a discrete state-space block at the servo rate.

    x⁺ = A x + B u, v = C x + D u with u = (e, ė) — the position error [rad or m] and the velocity error (reference
    velocity minus the controller's velocity estimate) — and v the acceleration command [rad/s² or m/s²] in
    τ = M̂(q)(q̈_d + v) + ĉ + ĝ. Order n ≤ 12 (A n×n, B n×2, C 1×n given as n numbers, D 2 numbers); ``dt`` is the
    sample time the block was discretised for and must equal the servo period. Build one from any python-control
    system with :func:`scaralab.synthesis.outer_loop`; ``label`` says what it is (e.g. "hinf", "pd").
    """

    a: tuple[tuple[float, ...], ...] = ()
    b: tuple[tuple[float, float], ...] = ()
    c: tuple[float, ...] = ()
    d: tuple[float, float] = (0.0, 0.0)
    dt: float = Field(gt=0.0)
    label: str = "statespace"

    @model_validator(mode="after")
    def _shapes(self):
        n = len(self.a)
        if n > OUTER_MAX_ORDER:
            raise ValueError(f"order = {n}: must be <= {OUTER_MAX_ORDER}")
        for i, row in enumerate(self.a):
            if len(row) != n:
                raise ValueError(f"a[{i}] has {len(row)} entries: A must be {n}×{n}")
        if len(self.b) != n:
            raise ValueError(f"b has {len(self.b)} rows: must be {n} (one per state) of 2 (e, ė)")
        if len(self.c) != n:
            raise ValueError(f"c has {len(self.c)} entries: must be {n} (one per state)")
        values = [x for row in self.a for x in row] + [x for row in self.b for x in row] + [*self.c, *self.d]
        if not all(math.isfinite(x) for x in values):
            raise ValueError("holds non-finite entries: every matrix entry must be finite")
        if n:
            rho = float(np.max(np.abs(np.linalg.eigvals(np.array(self.a, float)))))
            if rho > 1.0 + 1e-9:
                raise ValueError(
                    f"A has spectral radius {rho:.6g} > 1: an unstable controller (a marginally stable integrator, "
                    "radius 1, is allowed)"
                )
        return self

    @property
    def order(self) -> int:
        return len(self.a)

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A (n, n), B (n, 2), C (1, n), D (1, 2)) as arrays."""
        n = self.order
        return (
            np.array(self.a, float).reshape(n, n),
            np.array(self.b, float).reshape(n, 2),
            np.array(self.c, float).reshape(1, n),
            np.array(self.d, float).reshape(1, 2),
        )


class OuterLoops(Record):
    """State-space outer loops of computed torque per axis (None: that axis uses its PD/PID gains)."""

    shoulder: AxisOuterLoop | None = None
    elbow: AxisOuterLoop | None = None
    wrist: AxisOuterLoop | None = None
    z: AxisOuterLoop | None = None

    def as_tuple(self):
        return (self.shoulder, self.elbow, self.wrist, self.z)


class ServoConfig(Record):
    """Everything the servo needs besides the robot: the control law, its gains, rates and signal filters.

    law : the control law by its registered name (:data:`scaralab.control.laws.LAWS`: "independent",
        "decoupled_feedforward", "computed_torque", "dob", …)
    cascade : the cascade's gains per axis (also the current-loop gains every law uses)
    computed_torque, outer : computed torque's PID gains and state-space outer loops (:class:`OuterLoops`; an
        axis without one uses its PID gains)
    params : the parameters of a law that has its own record (e.g. the disturbance observer's
        :class:`~scaralab.control.laws.dob.DobGains`); None: that law's defaults
    servo_rate_hz : position/speed (or computed-torque) loop rate (paper: 4 kHz)
    current_loop_ratio : the current loop runs this many times per servo sample (integer ≥ 1)
    ideal_current_loop : current follows its command instantly (no electrical dynamics)
    velocity_filter_hz : cut-off of the first-order filter on the encoder difference (None: plain difference)
    acceleration_filter_hz : cut-off of the low-pass on the acceleration feedforward (None: unfiltered)
    speed_command_limit : speed command limit as a multiple of each joint's velocity limit
    back_emf_feedforward : add K_e·ω̂ to the current loop's voltage
    anti_windup : conditional integration in every loop (off: integrators run on through saturation)
    """

    law: str = "independent"
    cascade: CascadeGains = CascadeGains()
    computed_torque: ComputedTorqueGains = ComputedTorqueGains()
    outer: OuterLoops = OuterLoops()
    params: SerializeAsAny[Record] | None = None
    servo_rate_hz: float = Field(default=4000.0, gt=0.0)
    current_loop_ratio: int = Field(default=4, ge=1)
    ideal_current_loop: bool = False
    velocity_filter_hz: float | None = Field(default=1500.0, gt=0.0)
    acceleration_filter_hz: float | None = Field(default=100.0, gt=0.0)
    speed_command_limit: float = Field(default=1.5, gt=0.0)
    back_emf_feedforward: bool = True
    anti_windup: bool = True

    @model_validator(mode="before")
    @classmethod
    def _law_params_from_a_table(cls, data):
        """``params`` given as a plain table (a file, or a dumped config) becomes the selected law's record."""
        if isinstance(data, dict) and isinstance(data.get("params"), dict):
            law = LAWS.get(data.get("law", "independent"))
            if law is not None and law.params_type is not None:
                data = {**data, "params": law.params_type(**data["params"])}
        return data

    @model_validator(mode="after")
    def _a_registered_law(self):
        if self.law not in LAWS:
            raise ValueError(f"law = {self.law!r}: no such control law; the laws are {', '.join(LAWS)}")
        law = LAWS[self.law]
        if self.params is not None:
            if law.params_type is None:
                raise ValueError(f"params: law {self.law!r} has no parameter record of its own (leave params out)")
            if not isinstance(self.params, law.params_type):
                raise ValueError(
                    f"params is a {type(self.params).__name__}: law {self.law!r} takes a {law.params_type.__name__}"
                )
        return self

    @property
    def control_law(self):
        """The selected :class:`~scaralab.control.laws.ControlLaw`."""
        return get_law(self.law)

    @model_validator(mode="after")
    def _outer_at_the_servo_rate(self):
        for name, loop in zip(("shoulder", "elbow", "wrist", "z"), self.outer.as_tuple()):
            if loop is not None and abs(loop.dt - self.servo_period) > 1e-12 * self.servo_period:
                raise ParameterError(
                    [(f"outer.{name}.dt", f"= {loop.dt!r} must equal the servo period {self.servo_period!r} s "
                      "(the block was discretised for another rate)")]
                )  # fmt: skip
        return self

    @model_validator(mode="after")
    def _filters_below_nyquist(self):
        for name in ("velocity_filter_hz", "acceleration_filter_hz"):
            fc = getattr(self, name)
            if fc is not None and fc >= self.servo_rate_hz / 2:
                raise ParameterError(
                    [(name, f"= {fc!r} must be below the servo Nyquist rate {self.servo_rate_hz / 2!r} Hz "
                      f"(half of servo_rate_hz = {self.servo_rate_hz!r})")]
                )  # fmt: skip
        return self

    @property
    def servo_period(self) -> float:
        return 1.0 / self.servo_rate_hz

    @property
    def base_period(self) -> float:
        """The simulator's base tick: one current-loop period."""
        return 1.0 / (self.servo_rate_hz * self.current_loop_ratio)


def pack_controller(config: ServoConfig, nominal: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cfg, gains, nominal params) arrays of ``config``'s law for the compiled kernels; the nominal robot must
    have drives."""
    return config.control_law.pack(config, nominal)


@dataclass(frozen=True)
class Measurement:
    """What the controller sees at a tick: encoder positions (SI, already quantised), measured currents [A] and,
    from an ideal velocity sensor only, joint velocities ``qd`` (None: the controller estimates the velocity from
    encoder differences, as a drive does)."""

    q: np.ndarray
    current: np.ndarray
    qd: np.ndarray | None = None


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
    """The controller's whole state: per-axis loop memories (4, n_state of the law's layout) and the latest voltage
    command."""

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
        self.law = config.control_law
        self._cfg, self._gains, self._nominal = self.law.pack(config, nominal)
        self._cfg_measured = self._cfg.copy()
        self._cfg_measured[C_VEL_MEASURED] = 1.0
        self._work = np.zeros((N_WORK, 4))
        self._key = self.law.compiled_key

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cfg, gains, nominal params) as the compiled kernels read them (copies)."""
        return self._cfg.copy(), self._gains.copy(), self._nominal.copy()

    def initial_state(self) -> ControllerState:
        """All loop memories zero: the drive just enabled."""
        return ControllerState(np.zeros((4, self.law.layout.n_state)), np.zeros(4))

    def settled_state(self, q, *, current=None, voltage=None) -> ControllerState:
        """The loops in their steady state holding the pose ``q`` (as a drive enabled well before the move).

        ``current`` [A per axis] is the holding current the arm really needs (the plant's G(q)/K_t, which only the
        plant knows; default: the nominal G(q)/K_t). The current command equals it, and the integrators carry
        whatever part of it the law does not supply by itself (:meth:`ControlLaw.settle
        <scaralab.control.laws.ControlLaw.settle>`: the whole of it in the plain cascade's speed loop, the
        difference from the nominal Ĝ/K̂_t in the decoupled cascade's, the difference from Ĝ as computed torque's
        outer-loop integral, none with a disturbance observer, which estimates it). The current-loop integrators
        hold ``voltage`` [V per axis] (the winding's resistive drop; default zero).
        """
        q = np.asarray(q, float)
        kt = self._gains[:, G_KT]
        hold = gravity(self.nominal, q) / kt if current is None else np.asarray(current, float)
        axes = self.law.settled_state(self.config, self.nominal, self._gains, q, hold=hold, voltage=voltage)
        return ControllerState(axes, np.zeros(4))

    def step(self, state: ControllerState, tick: int, measurement: Measurement, reference: Reference):
        new = state.copy()
        q = np.asarray(measurement.q, dtype=float)
        cur = np.asarray(measurement.current, dtype=float)
        if tick % self.config.current_loop_ratio == 0:
            measured = measurement.qd is not None
            law_step(
                self._key,
                self._cfg_measured if measured else self._cfg,
                self._gains,
                self._nominal,
                new.axes,
                q,
                np.asarray(measurement.qd if measured else q, dtype=float),
                np.asarray(reference.q, float).reshape(1, 4),
                np.asarray(reference.qd, float).reshape(1, 4),
                np.asarray(reference.qdd, float).reshape(1, 4),
                0,
                self._work,
            )
        i_cmd = new.axes[:, S_ICMD].copy()
        current_step(self._cfg, self._gains, new.axes, i_cmd, cur, new.voltage)
        cmd = Command(current=i_cmd, torque=i_cmd * self._gains[:, G_KT], voltage=new.voltage.copy())
        return cmd, new

    def feedforward_torque(self, state: ControllerState) -> np.ndarray:
        """The inverse-dynamics feedforward (decoupled cascade) or computed torque of the latest servo sample."""
        return state.axes[:, S_TAUFF].copy()
