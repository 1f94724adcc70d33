"""Drive sizing: motors, encoders and friction for a robot that has links, a Z axis and limits but no drives.

:func:`size_drives` gives each axis a direct-drive motor (DC-equivalent model, :class:`~scaralab.model.Motor`) from
its effort and velocity limits and the inertias it drives, so that the servo simulation runs with the paper's
Table 2 cascade gains as they are (they are not re-tuned per robot: the motor is sized to the gains).
:func:`drive_checks` gives the figures the rules act on (inertia range, speed- and current-loop bandwidths,
voltage budget) for any robot with drives, the paper robot's assumed drives included. ``docs/robot-file.md``
("Drive sizing") states every rule with its reasoning and compares the sized drives of the paper robot with its
own.

The rules, per axis (rotary: N·m, rad; Z: read N for N·m, m for rad, kg for kg·m²):

1. rotor inertia = ``rotor_fraction`` (3 %) × the link's own inertia about its joint; Z: 0 (the forcer is part of
   ``z_axis.moving_mass``, as on the paper robot);
2. inertia range J_min … J_max the axis sees over the poses within the joint limits: J_max = max M_jj (other joints
   locked), J_min = min 1/(M⁻¹)_jj (other joints free), rotors and payload included;
3. K_t puts the Table 2 speed loop's crossover K_vp·K_t/J (K_vp = 80 A·s/rad) at ``speed_crossover`` (500 rad/s)
   for the geometric mean of J_min and J_max, so over all poses it stays within 500·(J_max/J_min)^(±1/2) rad/s;
   where that K_t does not fit the voltage budget (rule 7), the nearest one that does (lower where the back-EMF is
   too high, higher where the resistive drop at the peak current is); K_e = K_t;
4. peak current = ``margin`` (1.2) × effort / K_t, so K_t·I_peak = 1.2 × the effort limit;
5. continuous current = ``continuous_fraction`` (1/3) × peak; on Z at least ``margin`` × the gravity-holding
   current m·g/K_t;
6. winding: L/R = ``electrical_time_constant`` (2 ms, the zero of Table 2's current PI, K_ci/K_cp = 500 rad/s);
   L such that R·I_peak = ``resistive_share`` (7.5 %) of the bus, kept within the window in which Table 2's
   current P (K_cp = 10 V/A) closes the current loop at K_cp/L between 4 × the fastest speed-loop crossover and
   0.4/T_c (T_c = one current-loop period, 1/16 kHz); the lower bound on L (a sampled loop that stays well damped)
   wins;
7. voltage budget: K_e·(velocity limit) + R·I_peak ≤ (1 − ``voltage_headroom``) × ``bus_voltage`` (320 V, 20 %
   headroom); where no K_t fits, :class:`~scaralab.errors.ParameterError` names the axis and the voltages;
8. encoders: ``counts`` = 4·10⁶ counts/rev (the paper's) on the rotary axes, ``z_counts`` = 10⁷ counts/m (0.1 µm,
   the paper robot's Z) on Z;
9. friction: none (zeros): it comes from bearings, seals and cables, which the sizing knows nothing about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ..errors import ParameterError
from .dynamics import mass_matrix
from .records import JOINT_NAMES, ROTARY_NAMES, Drive, Drives, Encoder, Friction, Motor, Robot, replace

__all__ = [
    "size_drives",
    "drive_checks",
    "AxisDriveCheck",
    "SIZING_RULES",
    "SPEED_GAIN",
    "CURRENT_GAIN",
    "CURRENT_LOOP_RATE_HZ",
]

#: Table 2's speed-loop P [A·s/rad] (the controllers' default, ``scaralab.control.servo.TABLE2["speed_p"]``).
SPEED_GAIN = 80.0
#: Table 2's current-loop P [V/A] (``scaralab.control.servo.TABLE2["current_p"]``).
CURRENT_GAIN = 10.0
#: The default current-loop rate [Hz]: the paper's 4 kHz servo × ``ServoConfig.current_loop_ratio`` = 4.
CURRENT_LOOP_RATE_HZ = 16000.0

#: The current loop must close at least this many times faster than the fastest speed-loop crossover.
_CURRENT_OVER_SPEED = 4.0
#: ... and at most at this fraction of the current-loop rate (ω_c·T_c; the sampled loop's pole at z ≈ 1 − ω_c·T_c).
_CURRENT_LOOP_PRODUCT = 0.4
#: Poses per joint of the grid over which the inertia range is taken (elbow × wrist; the shoulder angle and z do not
#: change M).
_GRID = 49
#: The log grid on which a torque constant that fits the voltage budget is looked for around the speed-loop value.
_DECADES, _PER_DECADE = 4, 100

#: One line per rule (what :func:`size_drives` does, with its default), for reports and the command line.
SIZING_RULES = MappingProxyType(
    {
        "rotor_inertia": "rotor_fraction (3 %) × the link's own inertia about its joint; Z: 0 (forcer in the Z mass)",
        "torque_constant": "Table 2 speed loop K_vp·K_t/J at speed_crossover (500 rad/s) for J = √(J_min·J_max) "
        "over the poses, moved the least needed to fit the voltage budget; back_emf = K_t",
        "peak_current": "margin (1.2) × effort / K_t",
        "continuous_current": "continuous_fraction (1/3) × peak; Z: at least margin × the gravity-holding current",
        "resistance, inductance": "L/R = 2 ms (Table 2 current PI zero); R·I_peak = 7.5 % of the bus, L kept where "
        "K_cp/L is ≥ 4 × the fastest speed loop and ≤ 0.4/T_c",
        "bus_voltage": "320 V DC (rectified 230 V mains); K_e·v_max + R·I_peak ≤ 80 % of it (20 % headroom)",
        "encoder.counts": "4·10⁶ counts/rev (paper) on the rotary axes; 10⁷ counts/m (0.1 µm) on Z",
        "friction": "none (zeros): add measured friction to the written-out drive tables",
    }
)


@dataclass(frozen=True)
class AxisDriveCheck:
    """What the sizing rules look at, for one axis of a robot with drives (rotary: kg·m², N·m; Z: kg, N).

    inertia_min, inertia_max : the smallest (1/(M⁻¹)_jj, other joints free) and largest (M_jj, other joints locked)
        inertia the axis drives over the poses within the joint limits
    speed_crossover : (lowest, highest) crossover K_vp·K_t/J of the speed loop over those poses [rad/s]
    current_bandwidth : K_cp/L, the current loop's closed-loop bandwidth with the PI zero on the winding pole [rad/s]
    current_loop_product : current_bandwidth × the current-loop period (≤ 0.4 on sized drives: a well-damped loop)
    back_emf_voltage : K_e × the velocity limit [V];  resistive_voltage : R × peak current [V]
    bus_voltage : [V];  peak_torque : K_t × peak current;  effort : the effort limit
    """

    axis: str
    inertia_min: float
    inertia_max: float
    speed_crossover: tuple[float, float]
    current_bandwidth: float
    current_loop_product: float
    back_emf_voltage: float
    resistive_voltage: float
    bus_voltage: float
    peak_torque: float
    effort: float

    @property
    def current_over_speed(self) -> float:
        """Current-loop bandwidth over the fastest speed-loop crossover (the sizing aims at ≥ 4)."""
        return self.current_bandwidth / self.speed_crossover[1]

    @property
    def voltage_needed(self) -> float:
        """Back-EMF at the velocity limit plus the resistive drop at peak current [V]."""
        return self.back_emf_voltage + self.resistive_voltage


def _check_options(options: dict[str, float], where: str = "size_drives") -> dict[str, float]:
    """The sizing options as floats, or a ParameterError listing each bad one with its value and rule."""
    rules = {
        "bus_voltage": (lambda v: v > 0, "must be > 0 V"),
        "margin": (lambda v: v >= 1, "must be >= 1 (the peak torque K_t·I_peak must reach the effort limit)"),
        "continuous_fraction": (lambda v: 0 < v <= 1, "must satisfy 0 < continuous_fraction <= 1 (of the peak)"),
        "speed_crossover": (lambda v: v > 0, "must be > 0 rad/s"),
        "voltage_headroom": (lambda v: 0 <= v < 1, "must satisfy 0 <= voltage_headroom < 1 (of the bus voltage)"),
        "resistive_share": (lambda v: 0 < v < 1, "must satisfy 0 < resistive_share < 1 (of the bus voltage)"),
        "electrical_time_constant": (lambda v: v > 0, "must be > 0 s"),
        "rotor_fraction": (lambda v: v >= 0, "must be >= 0"),
        "counts": (lambda v: v > 0, "must be > 0 counts/rev"),
        "z_counts": (lambda v: v > 0, "must be > 0 counts/m"),
        "speed_gain": (lambda v: v > 0, "must be > 0 A·s/rad"),
        "current_gain": (lambda v: v > 0, "must be > 0 V/A"),
        "current_loop_rate_hz": (lambda v: v > 0, "must be > 0 Hz"),
    }
    problems = []
    values = {}
    for name, value in options.items():
        path = f"{where}.{name}"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            problems.append((path, f"= {value!r}: must be a finite number"))
            continue
        ok, rule = rules[name]
        if not ok(value):
            problems.append((path, f"= {value!r}: {rule}"))
            continue
        values[name] = float(value)
    shares = ("voltage_headroom", "resistive_share")
    if all(k in values for k in shares) and values["voltage_headroom"] + values["resistive_share"] >= 1:
        problems.append(
            (
                f"{where}.resistive_share",
                f"= {values['resistive_share']!r}: with voltage_headroom = {values['voltage_headroom']!r} it leaves "
                "no voltage for the back-EMF: their sum must be < 1",
            )
        )
    if problems:
        raise ParameterError(problems)
    return values


def _fitting(kt_loop: float, need, budget: float) -> float | None:
    """``kt_loop`` if ``need(kt_loop)`` [V] fits ``budget``, else the K_t nearest to it (in ratio) that fits, found
    on a log grid of ±4 decades and refined by bisection to the edge of the fitting range; None if none fits."""
    if need(kt_loop) <= budget:
        return kt_loop
    n = _PER_DECADE * _DECADES
    grid = kt_loop * np.logspace(-_DECADES, _DECADES, 2 * n + 1)
    fits = np.flatnonzero(need(grid) <= budget)
    if fits.size == 0:
        return None
    k = int(fits[np.argmin(np.abs(fits - n))])
    good, bad = grid[k], grid[k + 1 if k < n else k - 1]  # the neighbour towards kt_loop does not fit
    for _ in range(60):
        mid = math.sqrt(good * bad)
        good, bad = (mid, bad) if need(mid) <= budget else (good, mid)
    return float(good)


def _inertia_range(robot: Robot, rotors: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(J_min, J_max) per axis over a grid of elbow and wrist angles within their limits (zero included), with
    ``rotors`` added to the links' inertias (as the dynamics add a drive's rotor)."""
    links = {
        name: {**link.to_dict(), "inertia": link.inertia + rotor}
        for name, link, rotor in zip(ROTARY_NAMES, robot.links.as_tuple(), rotors[:3])
    }
    bare = replace(robot, drives=None, links=links)
    axes = []
    for lim in (robot.limits.elbow, robot.limits.wrist):
        lo, hi = lim.position
        grid = np.linspace(lo, hi, _GRID)
        axes.append(np.union1d(grid, [0.0]) if lo < 0.0 < hi else grid)
    e, w = np.meshgrid(*axes, indexing="ij")
    q = np.stack([np.zeros(e.size), e.ravel(), w.ravel(), np.zeros(e.size)], axis=-1)
    m = mass_matrix(bare, q)
    diag = np.diagonal(m, axis1=-2, axis2=-1)
    free = 1.0 / np.diagonal(np.linalg.inv(m), axis1=-2, axis2=-1)
    j_max = diag.max(axis=0)
    j_max[3] += rotors[3]  # the Z forcer (0 by rule 1; mass_matrix of the bare robot has no forcer)
    j_min = free.min(axis=0)
    j_min[3] += rotors[3]
    return j_min, j_max


def size_drives(
    robot: Robot,
    *,
    bus_voltage: float = 320.0,
    margin: float = 1.2,
    continuous_fraction: float = 1.0 / 3.0,
    speed_crossover: float = 500.0,
    voltage_headroom: float = 0.2,
    resistive_share: float = 0.075,
    electrical_time_constant: float = 2e-3,
    rotor_fraction: float = 0.03,
    counts: float = 4e6,
    z_counts: float = 1e7,
    speed_gain: float = SPEED_GAIN,
    current_gain: float = CURRENT_GAIN,
    current_loop_rate_hz: float = CURRENT_LOOP_RATE_HZ,
) -> Robot:
    """``robot`` with drives sized from its effort and velocity limits and its inertias (any drives it has are
    replaced); the rules are in the module docstring and ``docs/robot-file.md`` ("Drive sizing").

    bus_voltage : DC bus [V];  margin : peak torque over the effort limit (≥ 1);  continuous_fraction : continuous
    over peak current;  speed_crossover : the speed loop's crossover at the geometric-mean inertia [rad/s];
    voltage_headroom : share of the bus kept free (current-loop control action, L·di/dt, bus sag);
    resistive_share : share of the bus the resistive drop at peak current may take;  electrical_time_constant : L/R
    [s];  rotor_fraction : rotor inertia over the link's own inertia about its joint;  counts : encoder counts/rev
    (rotary axes);  z_counts : counts/m (Z);  speed_gain [A·s/rad], current_gain [V/A], current_loop_rate_hz : the
    speed- and current-loop P gains and the current-loop rate the drives are sized for (Table 2 and the paper's
    4 kHz × 4).

    Raises :class:`~scaralab.errors.ParameterError` for an option out of range (named ``size_drives.<option>``) and
    for an axis whose limits no drive on this bus can meet (named ``limits.<axis>``).
    """
    if not isinstance(robot, Robot):
        raise TypeError(f"robot = {robot!r}: must be a scaralab Robot")
    o = _check_options(
        {
            "bus_voltage": bus_voltage,
            "margin": margin,
            "continuous_fraction": continuous_fraction,
            "speed_crossover": speed_crossover,
            "voltage_headroom": voltage_headroom,
            "resistive_share": resistive_share,
            "electrical_time_constant": electrical_time_constant,
            "rotor_fraction": rotor_fraction,
            "counts": counts,
            "z_counts": z_counts,
            "speed_gain": speed_gain,
            "current_gain": current_gain,
            "current_loop_rate_hz": current_loop_rate_hz,
        }
    )
    rotors = (*(o["rotor_fraction"] * link.inertia_about_joint for link in robot.links.as_tuple()), 0.0)
    j_min, j_max = _inertia_range(robot, rotors)
    volts = o["bus_voltage"]
    budget = (1.0 - o["voltage_headroom"]) * volts
    tau_e = o["electrical_time_constant"]
    l_min = o["current_gain"] / (_CURRENT_LOOP_PRODUCT * o["current_loop_rate_hz"])
    problems = []
    drives = {}
    for j, (name, lim) in enumerate(zip(JOINT_NAMES, robot.limits.as_tuple())):
        unit, per = ("N", "m/s") if name == "z" else ("N·m", "rad/s")

        def winding(kt, effort=lim.effort, jm=j_min[j]):
            """(peak current, L, R) of rules 4 and 6 for torque constant(s) ``kt``."""
            i_peak = o["margin"] * effort / kt
            l_max = o["current_gain"] / (_CURRENT_OVER_SPEED * o["speed_gain"] * kt / jm)
            ind = np.maximum(l_min, np.minimum(tau_e * o["resistive_share"] * volts / i_peak, l_max))
            return i_peak, ind, ind / tau_e

        def need(kt, velocity=lim.velocity):
            """Back-EMF at the velocity limit plus the resistive drop at the peak current [V] (rule 7)."""
            i_peak, _, res = winding(kt)
            return kt * velocity + res * i_peak

        kt_loop = o["speed_crossover"] * math.sqrt(j_min[j] * j_max[j]) / o["speed_gain"]
        kt = _fitting(kt_loop, need, budget)
        if kt is None:
            grid = kt_loop * np.logspace(-_DECADES, _DECADES, 2 * _PER_DECADE * _DECADES + 1)
            least = grid[np.argmin(need(grid))]
            i_peak, _, res = winding(least)
            problems.append(
                (
                    f"limits.{name}",
                    f"effort = {lim.effort!r} {unit} at velocity = {lim.velocity!r} {per} needs at least "
                    f"{float(need(least)):.4g} V (back-EMF {least * lim.velocity:.4g} V + resistive drop "
                    f"{float(res * i_peak):.4g} V at the peak current {float(i_peak):.4g} A, with K_t = {least:.4g}), "
                    f"more than the {budget:.4g} V that bus_voltage = {volts!r} V leaves with voltage_headroom = "
                    f"{o['voltage_headroom']!r}: raise bus_voltage, or lower limits.{name}.effort or .velocity",
                )
            )
            continue
        i_peak, ind, res = (float(x) for x in winding(kt))
        i_cont = o["continuous_fraction"] * i_peak
        if name == "z" and robot.gravity > 0.0:
            weight = robot.total_moving_mass * robot.gravity
            if weight >= lim.effort:
                problems.append(
                    (
                        "limits.z.effort",
                        f"= {lim.effort!r} N cannot lift the Z axis' moving mass against gravity "
                        f"(m·g = {weight:.6g} N): it must exceed it",
                    )
                )
                continue
            i_cont = min(i_peak, max(i_cont, o["margin"] * weight / kt))
        drives[name] = Drive(
            motor=Motor(
                torque_constant=kt,
                back_emf=kt,
                resistance=res,
                inductance=ind,
                rotor_inertia=rotors[j],
                peak_current=i_peak,
                continuous_current=i_cont,
                bus_voltage=volts,
            ),
            encoder=Encoder(counts=o["z_counts"] if name == "z" else o["counts"]),
            friction=Friction(),
        )
    if problems:
        raise ParameterError(problems)
    return replace(robot, drives=Drives(**drives).model_dump())


def drive_checks(
    robot: Robot,
    *,
    speed_gain: float = SPEED_GAIN,
    current_gain: float = CURRENT_GAIN,
    current_loop_rate_hz: float = CURRENT_LOOP_RATE_HZ,
) -> tuple[AxisDriveCheck, ...]:
    """The figures of :class:`AxisDriveCheck` for the four axes of ``robot`` (which must have drives), with the
    speed- and current-loop P gains and the current-loop rate given (defaults: Table 2, 16 kHz)."""
    if robot.drives is None:
        raise ValueError(f"robot {robot.name!r} has no drives: size them first (scaralab.size_drives(robot))")
    gains = {"speed_gain": speed_gain, "current_gain": current_gain, "current_loop_rate_hz": current_loop_rate_hz}
    _check_options(gains, "drive_checks")
    rotors = robot.rotor_inertias()
    j_min, j_max = _inertia_range(robot, rotors)
    out = []
    for j, (name, lim, drive) in enumerate(zip(JOINT_NAMES, robot.limits.as_tuple(), robot.drives.as_tuple())):
        m = drive.motor
        band = current_gain / m.inductance
        out.append(
            AxisDriveCheck(
                axis=name,
                inertia_min=float(j_min[j]),
                inertia_max=float(j_max[j]),
                speed_crossover=(
                    float(speed_gain * m.torque_constant / j_max[j]),
                    float(speed_gain * m.torque_constant / j_min[j]),
                ),
                current_bandwidth=band,
                current_loop_product=band / current_loop_rate_hz,
                back_emf_voltage=m.back_emf * lim.velocity,
                resistive_voltage=m.resistance * m.peak_current,
                bus_voltage=m.bus_voltage,
                peak_torque=m.peak_torque,
                effort=lim.effort,
            )
        )
    return tuple(out)
