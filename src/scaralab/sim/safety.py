"""Drive safety functions in simulation: their configuration, what the compiled loop needs of it, and its events.

A scenario's ``safety`` (the ``[safety]`` and ``[safety.<axis>]`` tables of a scenario file) switches the functions
on per axis; ``docs/safety.md`` describes each one, its parameters and its events, with the CiA 402 states. The
loop's side is :mod:`scaralab.sim.safety_kernels`.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..control.layout import G_IMAX
from ..errors import ParameterError
from ..model.records import JOINT_NAMES, Record, Robot
from . import safety_kernels as sk
from .result import Event

__all__ = [
    "AxisSafety",
    "Safety",
    "QuickStopEnd",
    "FaultReaction",
    "SafetyArrays",
    "safety_arrays",
    "safety_problems",
    "check_safety",
    "safety_events",
    "drive_state_name",
    "DRIVE_STATES",
]


class QuickStopEnd(str, enum.Enum):
    """What a quick stop does once the axis is at rest (CiA 402 object 605Ah, quick-stop option code)."""

    #: power off (with the brake engaged first, if the axis has one): option code 2, "Switch on disabled"
    POWER_OFF = "power_off"
    #: keep holding the stop position in closed loop: option code 6, staying in "Quick stop active"
    HOLD = "hold"


class FaultReaction(str, enum.Enum):
    """What a fault (following error, i²t trip) does (CiA 402 object 605Eh, fault-reaction option code)."""

    #: the quick-stop ramp, then power off: option code 2
    QUICK_STOP = "quick_stop"
    #: power off at once, the axis coasting (or braked): option code 0
    COAST = "coast"


class AxisSafety(Record):
    """The safety functions of one axis (SI: rad, rad/s, rad/s², N·m on the arm joints; m, m/s, m/s², N on Z).

    following_error : window of the following error (active reference − measured position); None: off
    following_error_time : how long the error may stay outside the window before the fault [s]
    position_limits : soft limits (lower, upper) of the measured position; leaving them is a quick stop; None: off
    velocity_limit : |velocity estimate| above it is a quick stop; None: off
    i2t : the thermal model of the motor (continuous and peak current from the robot file): derating, then trip
    thermal_time_constant : the winding's thermal time constant [s]
    i2t_derate, i2t_trip : thermal loads (1 = the steady state at the continuous current) at which the current
        limit folds back to ``derate_current`` and at which the axis trips (derating is off when i2t_derate >=
        i2t_trip)
    derate_current : the folded-back current limit [A]; None: the motor's continuous current
    quick_stop_deceleration : the quick-stop ramp's deceleration; None: the axis's acceleration limit
    quick_stop_end : at rest after a quick stop: "power_off" or "hold"
    fault_reaction : "quick_stop" (ramp, then power off) or "coast" (power off at once)
    brake : the axis has a holding brake, engaged when its power goes off
    brake_torque : the brake's holding (and slipping) torque or force; None: the axis's effort limit
    brake_delay : from the brake command to the brake engaged [s]
    """

    following_error: float | None = Field(default=None, gt=0.0)
    following_error_time: float = Field(default=0.0, ge=0.0)
    position_limits: tuple[float, float] | None = None
    velocity_limit: float | None = Field(default=None, gt=0.0)
    i2t: bool = False
    thermal_time_constant: float = Field(default=10.0, gt=0.0)
    i2t_derate: float = Field(default=0.9, gt=0.0)
    i2t_trip: float = Field(default=1.0, gt=0.0)
    derate_current: float | None = Field(default=None, gt=0.0)
    quick_stop_deceleration: float | None = Field(default=None, gt=0.0)
    quick_stop_end: QuickStopEnd = QuickStopEnd.POWER_OFF
    fault_reaction: FaultReaction = FaultReaction.QUICK_STOP
    brake: bool = False
    brake_torque: float | None = Field(default=None, gt=0.0)
    brake_delay: float = Field(default=0.02, ge=0.0)

    @field_validator("position_limits", mode="before")
    @classmethod
    def _two_limits(cls, value):
        if value is not None and (not isinstance(value, (list, tuple)) or len(value) != 2):
            shown = list(value) if isinstance(value, (list, tuple)) else value
            raise ValueError(f"= {shown!r}: needs two values [lower, upper]")
        return value

    @model_validator(mode="after")
    def _consistent(self):
        # ParameterError (a ValueError) with the key's path: the message reads safety.<axis>.<key> = …, the dotted
        # path every other message uses
        if self.position_limits is not None:
            lo, hi = self.position_limits
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ParameterError([("position_limits", f"= [{lo!r}, {hi!r}]: must be finite with lower < upper")])
        if self.brake_torque is not None and not self.brake:
            raise ParameterError(
                [("brake_torque", f"= {self.brake_torque!r} is given but brake = false: set brake = true")]
            )
        return self


class Safety(Record):
    """The drive safety functions of a run.

    stop_all : a stop of any axis (fault, limit, STO) quick-stops every other axis (a coordinated arm); off: the
        other axes go on
    sto_time : a safe-torque-off request at this time [s] (None: none), on the axes ``sto_axes``
    quick_stop_time : an external quick-stop request to all axes at this time [s] (None: none)
    shoulder, elbow, wrist, z : each axis's functions (None: none on that axis)
    """

    stop_all: bool = True
    sto_time: float | None = Field(default=None, ge=0.0)
    sto_axes: tuple[str, ...] = JOINT_NAMES
    quick_stop_time: float | None = Field(default=None, ge=0.0)
    shoulder: AxisSafety | None = None
    elbow: AxisSafety | None = None
    wrist: AxisSafety | None = None
    z: AxisSafety | None = None

    @field_validator("sto_axes")
    @classmethod
    def _known_axes(cls, v):
        unknown = [a for a in v if a not in JOINT_NAMES]
        if unknown or len(set(v)) != len(v) or not v:
            raise ValueError(f"= {list(v)!r}: must name distinct axes among {', '.join(JOINT_NAMES)} (at least one)")
        return v

    def as_tuple(self) -> tuple[AxisSafety | None, ...]:
        return (self.shoulder, self.elbow, self.wrist, self.z)


def safety_problems(
    safety: Safety, robot: Robot, *, run_end: float | None = None, runaway_factor: float | None = None
) -> list[tuple[str, str]]:
    """What in ``safety`` contradicts ``robot`` or can never act, as ``(path, message)`` pairs (empty: nothing):
    soft position limits outside the joint's hard limits (``limits.<axis>.position``), a fold-back current above
    the motor's peak current, an i²t trip level above (I_peak / I_cont)², the largest thermal load the current
    limit lets the winding reach (it approaches it only as t → ∞), a velocity limit above the motor's no-load
    speed V_bus/K_e (the fastest the drive can turn the axis). The motor checks need the robot's drives and are
    skipped without them (a run refuses such a robot anyway).

    Of a run that ends at ``run_end`` [s]: an STO or quick-stop request, a following-error time-out or a brake
    delay at or after the end (it would never act); with the run's ``runaway_factor``
    (:class:`~scaralab.sim.conditions.Conditions`), a velocity limit at or above the runaway speed, runaway_factor ×
    the joint's velocity limit, at which the run stops as diverged before the limit could act."""
    problems = []
    if run_end is not None:
        for key in ("sto_time", "quick_stop_time"):
            t = getattr(safety, key)
            if t is not None and t >= run_end:
                problems.append(
                    (f"safety.{key}", f"= {t!r}: at or after the run's end at {run_end:.6g} s: the request would "
                     "never act (make it earlier, or the duration longer)")
                )  # fmt: skip
    drives = robot.drives.as_tuple() if robot.drives is not None else (None,) * 4
    for j, (name, cfg, lim, drive) in enumerate(zip(JOINT_NAMES, safety.as_tuple(), robot.limits.as_tuple(), drives)):
        if cfg is None:
            continue
        pos, vel, _ = _unit(j)
        where = f"safety.{name}"
        if cfg.position_limits is not None:
            lo, hi = cfg.position_limits
            hlo, hhi = lim.position
            if lo < hlo or hi > hhi:
                problems.append(
                    (
                        f"{where}.position_limits",
                        f"= [{lo!r}, {hi!r}] {pos}: outside the joint's hard limits [{hlo!r}, {hhi!r}] {pos} "
                        f"(limits.{name}.position): soft limits must lie inside them (docs/safety.md)",
                    )
                )
        if run_end is not None:
            times = [("following_error_time", cfg.following_error_time if cfg.following_error is not None else None),
                     ("brake_delay", cfg.brake_delay if cfg.brake else None)]  # fmt: skip
            for key, t in times:
                if t is not None and t >= run_end:
                    problems.append(
                        (f"{where}.{key}", f"= {t!r}: at least the whole run ({run_end:.6g} s): it would never act")
                    )
        if cfg.velocity_limit is not None and runaway_factor is not None:
            runaway = runaway_factor * lim.velocity
            if cfg.velocity_limit >= runaway:
                problems.append(
                    (f"{where}.velocity_limit", f"= {cfg.velocity_limit!r}: at or above the runaway speed "
                     f"{runaway:.6g} {vel} (conditions.runaway_factor {runaway_factor:g} × limits.{name}.velocity "
                     f"{lim.velocity:g} {vel}), at which the run stops as diverged: the limit could never act")
                )  # fmt: skip
        if drive is None:
            continue
        motor = drive.motor
        if cfg.velocity_limit is not None and motor.back_emf > 0:
            no_load = motor.bus_voltage / motor.back_emf
            if cfg.velocity_limit > no_load:
                kt = "V·s/m" if j == 3 else "V·s/rad"
                problems.append(
                    (f"{where}.velocity_limit", f"= {cfg.velocity_limit!r}: above the drive's no-load speed "
                     f"V_bus/K_e = {no_load:.6g} {vel} (drives.{name}.motor: bus_voltage {motor.bus_voltage:g} V, "
                     f"back_emf {motor.back_emf:g} {kt}), the fastest it can move the axis: the limit could never act")
                )  # fmt: skip
        ip, ic = motor.peak_current, motor.continuous_current
        if cfg.derate_current is not None and cfg.derate_current > ip:
            problems.append(
                (
                    f"{where}.derate_current",
                    f"= {cfg.derate_current!r} A: above the motor's peak current {ip!r} A "
                    f"(drives.{name}.motor.peak_current): a fold-back can only lower the current limit",
                )
            )
        top = (ip / ic) ** 2
        if cfg.i2t and cfg.i2t_trip > top:
            problems.append(
                (
                    f"{where}.i2t_trip",
                    f"= {cfg.i2t_trip!r}: above {top:.6g}, the largest thermal load the current limit allows "
                    f"((I_peak / I_cont)² with peak_current {ip!r} A and continuous_current {ic!r} A of "
                    f"drives.{name}.motor): the axis could never trip",
                )
            )
    return problems


def check_safety(
    safety: Safety, robot: Robot, *, run_end: float | None = None, runaway_factor: float | None = None
) -> None:
    """Raise :class:`~scaralab.errors.ParameterError` naming every problem of :func:`safety_problems`."""
    problems = safety_problems(safety, robot, run_end=run_end, runaway_factor=runaway_factor)
    if problems:
        raise ParameterError(problems)


#: the recorded drive-state codes (DS_* + 8·fault) and their CiA 402 state names
DRIVE_STATES: dict[int, str] = {
    sk.DS_ENABLED: "Operation enabled",
    sk.DS_STOPPING: "Quick stop active",
    sk.DS_HOLDING: "Quick stop active",
    sk.DS_BRAKING: "Quick stop active",
    sk.DS_OFF: "Switch on disabled",
    8 + sk.DS_STOPPING: "Fault reaction active",
    8 + sk.DS_BRAKING: "Fault reaction active",
    8 + sk.DS_OFF: "Fault",
}


def drive_state_name(code: float) -> str:
    """The CiA 402 state name of a recorded drive-state code (``SimulationResult.drive_state``)."""
    return DRIVE_STATES[int(code)]


class SafetyArrays:
    """The loop's safety arrays of one run: configuration ``scfg`` (4, N_SC), state ``sst`` (5, N_SS), events
    ``sev`` (N_EVENTS, 4)."""

    def __init__(self, scfg: np.ndarray, sst: np.ndarray, sev: np.ndarray):
        self.scfg, self.sst, self.sev = scfg, sst, sev

    def copy(self) -> "SafetyArrays":
        return SafetyArrays(self.scfg.copy(), self.sst.copy(), self.sev.copy())


def safety_arrays(safety: Safety, robot: Robot, gains: np.ndarray, *, base_period: float, ratio: int) -> SafetyArrays:
    """Pack ``safety`` for the loop: per-axis parameters with their defaults from ``robot`` (continuous current,
    acceleration and effort limits), the current limits of ``gains``, times in ticks and servo samples."""
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: the safety functions need its motors")
    scfg = np.zeros((4, sk.N_SC))
    sst = np.zeros((5, sk.N_SS))
    h = base_period
    dt = h * ratio
    for j, (cfg, lim, drive) in enumerate(zip(safety.as_tuple(), robot.limits.as_tuple(), robot.drives.as_tuple())):
        motor = drive.motor
        row = scfg[j]
        row[sk.SC_KT] = motor.torque_constant
        row[sk.SC_DECEL] = lim.acceleration
        row[sk.SC_STO] = 1.0 if JOINT_NAMES[j] in safety.sto_axes else 0.0
        row[sk.SC_I_CONT] = motor.continuous_current
        sst[j, sk.SS_IMAX] = gains[j, G_IMAX]
        if cfg is None:
            continue
        if cfg.following_error is not None:
            row[sk.SC_FE_WINDOW] = cfg.following_error
            row[sk.SC_FE_SAMPLES] = round(cfg.following_error_time / dt)
        if cfg.position_limits is not None:
            row[sk.SC_SOFT] = 1.0
            row[sk.SC_QLO], row[sk.SC_QHI] = cfg.position_limits
        if cfg.velocity_limit is not None:
            row[sk.SC_VMAX] = cfg.velocity_limit
        if cfg.i2t:
            row[sk.SC_I2T] = 1.0
            row[sk.SC_DECAY] = math.exp(-h / cfg.thermal_time_constant)
            row[sk.SC_DERATE] = cfg.i2t_derate
            row[sk.SC_TRIP] = cfg.i2t_trip
            row[sk.SC_I_DERATE] = motor.continuous_current if cfg.derate_current is None else cfg.derate_current
        if cfg.quick_stop_deceleration is not None:
            row[sk.SC_DECEL] = cfg.quick_stop_deceleration
        row[sk.SC_HOLD_END] = 1.0 if cfg.quick_stop_end is QuickStopEnd.HOLD else 0.0
        row[sk.SC_COAST] = 1.0 if cfg.fault_reaction is FaultReaction.COAST else 0.0
        if cfg.brake:
            row[sk.SC_BRAKE] = 1.0
            row[sk.SC_BRAKE_TORQUE] = lim.effort if cfg.brake_torque is None else cfg.brake_torque
            row[sk.SC_BRAKE_TICKS] = round(cfg.brake_delay / h)
    sst[sk.GLOBAL, sk.G_TICK] = 1.0 if safety.sto_time is not None else 0.0
    sst[sk.GLOBAL, sk.G_END] = 1.0 if np.any(scfg[:, sk.SC_I2T] != 0.0) else 0.0
    scfg[:, sk.SC_STOP_ALL] = 1.0 if safety.stop_all else 0.0
    # a request acts from the first tick (sample) at or after its time
    scfg[:, sk.SC_STO_TICK] = -1.0 if safety.sto_time is None else math.ceil(safety.sto_time / h - 1e-9)
    scfg[:, sk.SC_QS_SAMPLE] = -1.0 if safety.quick_stop_time is None else math.ceil(safety.quick_stop_time / dt - 1e-9)
    return SafetyArrays(scfg, sst, np.zeros((sk.N_EVENTS, 4)))


def _unit(j: int) -> tuple[str, str, str]:
    """(position, velocity, torque) units of axis j."""
    return ("m", "m/s", "N") if j == 3 else ("rad", "rad/s", "N·m")


def _detail(kind: int, j: int, value: float, scfg: np.ndarray) -> tuple[str, str]:
    """(event name, message) of a loop event."""
    pos, vel, trq = _unit(j)
    row = scfg[j]
    if kind == sk.EV_FOLLOWING_ERROR:
        return "following_error", (
            f"following error {value:.6g} {pos} outside the window ±{row[sk.SC_FE_WINDOW]:g} {pos} for more than "
            f"{int(row[sk.SC_FE_SAMPLES])} servo samples: fault"
        )
    if kind == sk.EV_POSITION_LIMIT:
        return "position_limit", (
            f"measured position {value:.6g} {pos} outside the soft limits [{row[sk.SC_QLO]:g}, {row[sk.SC_QHI]:g}] "
            f"{pos}: quick stop"
        )
    if kind == sk.EV_VELOCITY_LIMIT:
        return "velocity_limit", f"velocity {value:.6g} {vel} beyond the limit ±{row[sk.SC_VMAX]:g} {vel}: quick stop"
    if kind == sk.EV_I2T_DERATE:
        return "i2t_derate", (
            f"thermal load {value:.4g} reached the derating level {row[sk.SC_DERATE]:g}: current limit folded back "
            f"to {row[sk.SC_I_DERATE]:g} A"
        )
    if kind == sk.EV_I2T_RESTORED:
        return "i2t_restored", f"thermal load {value:.4g} fell below the derating level: full current limit restored"
    if kind == sk.EV_I2T_TRIP:
        return "i2t_trip", f"thermal load {value:.4g} reached the trip level {row[sk.SC_TRIP]:g}: fault"
    if kind == sk.EV_QUICK_STOP:
        return "quick_stop", (
            f"quick-stop ramp from {value:.6g} {vel} at {row[sk.SC_DECEL]:g} {vel}/s (Quick stop active)"
        )
    if kind == sk.EV_FAULT_REACTION:
        return "fault_reaction", (
            f"fault-reaction ramp from {value:.6g} {vel} at {row[sk.SC_DECEL]:g} {vel}/s (Fault reaction active)"
        )
    if kind == sk.EV_QUICK_STOP_REQUEST:
        return "quick_stop_request", (
            f"external quick-stop request: ramp from {value:.6g} {vel} at {row[sk.SC_DECEL]:g} {vel}/s"
        )
    if kind == sk.EV_STOP_ALL:
        return "stop_all", f"{JOINT_NAMES[int(value)]} stopped, so this axis stops too (stop_all)"
    if kind == sk.EV_STOPPED:
        return "stopped", f"quick-stop ramp at rest at {value:.6g} {pos}"
    if kind == sk.EV_BRAKE_ENGAGED:
        return (
            "brake_engaged",
            f"holding brake engaged at {value:.6g} {vel} (holding torque {row[sk.SC_BRAKE_TORQUE]:g} {trq})",
        )
    if kind == sk.EV_BRAKE_HOLDING:
        return "brake_holding", f"brake holds the axis at rest at {value:.6g} {pos}"
    if kind == sk.EV_BRAKE_SLIP:
        return "brake_slip", (
            f"holding the axis needs {value:.6g} {trq}, more than the brake's {row[sk.SC_BRAKE_TORQUE]:g} {trq}: "
            "it slips"
        )
    if kind == sk.EV_POWER_OFF:
        return "power_off", f"power stage off at {value:.6g} {vel}: no torque from here on"
    if kind == sk.EV_STO:
        return "sto", f"safe torque off at {value:.6g} {vel}: torque removed, the axis coasts"
    raise ValueError(f"unknown safety event kind {kind}")


def safety_events(arrays: SafetyArrays, base_period: float) -> list[Event]:
    """The loop's events as :class:`Event` records (time = tick × base period), in the order they happened."""
    n = int(arrays.sst[sk.GLOBAL, sk.G_NEV])
    out = []
    for row in arrays.sev[: min(n, arrays.sev.shape[0])]:
        kind, tick, j, value = int(row[0]), int(row[1]), int(row[2]), float(row[3])
        name, msg = _detail(kind, j, value, arrays.scfg)
        out.append(Event(name, tick * base_period, JOINT_NAMES[j], value, msg))
    if n > arrays.sev.shape[0]:
        last = out[-1]
        out.append(
            Event(
                "events_dropped",
                last.time,
                last.axis,
                float(n - arrays.sev.shape[0]),
                f"{n - arrays.sev.shape[0]} further safety events were not kept (the first {arrays.sev.shape[0]} are)",
            )
        )
    return out
