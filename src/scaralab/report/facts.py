"""What the reproduction's report says about its own inputs, read from them: the encoders, the velocity estimate,
the current loop, the delay, the friction and the drive data of the robot and the runs that were simulated, so that
the report of a robot file is true for that robot (issue 21, items 2 and 4; tests/test_report_facts.py).

:func:`facts` gives the phrases the prose uses; :func:`drive_rows` the drive-data table, each value with its source:
the paper robot's documented assumptions (:data:`scaralab.model.presets.PAPER_ROBOT_ASSUMPTIONS`) where the robot is
the built-in one, else the robot file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..experiments.paper import Reproduction
from ..model.presets import PAPER_ROBOT_ASSUMPTIONS, paper_robot
from ..model.records import JOINT_NAMES, FrictionModel, Robot

__all__ = ["Facts", "facts", "drive_rows", "is_paper_robot", "power_of_ten"]

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def power_of_ten(x: float) -> str:
    """4000000 → '4·10⁶', 1e7 → '10⁷', 2500 → '2500' (below 10⁴ as it is)."""
    if not (math.isfinite(x) and x > 0):
        return f"{x:g}"
    if x < 1e4:
        return f"{x:g}"
    e = int(math.floor(math.log10(x)))
    m = x / 10**e
    exp = str(e).translate(_SUPERSCRIPT)
    return f"10{exp}" if abs(m - 1.0) < 1e-12 else f"{m:.4g}·10{exp}"


def _count(n: int) -> str:
    return {0: "no", 1: "one", 2: "two", 3: "three"}.get(n, str(n))


def _khz(hz: float) -> str:
    return f"{hz / 1e3:g} kHz" if hz >= 1e3 else f"{hz:g} Hz"


def is_paper_robot(robot: Robot) -> bool:
    """Whether ``robot`` is the built-in paper robot (the same record, friction model included)."""
    return robot.to_dict() == paper_robot().to_dict()


@dataclass(frozen=True)
class Facts:
    """The report's phrases about its inputs (module docstring); each read from the robot or a realistic run."""

    encoders: str  # "4·10⁶-count encoders (1.571 µrad a count)"
    count_quantum: str  # "1.571 µrad"
    velocity: str  # "velocity estimated from encoder differences through a 1.5 kHz low-pass"
    current_loop: str  # "simulated windings with 16 kHz current PI loops"
    current_loop_short: str  # "simulated current loops" / "an ideal current loop"
    servo_rate: str  # "4 kHz"
    delay: str  # "one servo sample of computation delay"
    delay_short: str  # "one servo sample of delay"
    friction: str  # "joint friction (viscous, Coulomb, Stribeck: the LuGre model, which sticks at rest)"
    paper_robot: bool


def facts(rep: Reproduction) -> Facts:
    """The phrases for ``rep``: its robot's encoders and friction, and the servo and conditions of its realistic
    independent run (the runs the headline compares)."""
    robot = rep.robot
    sc = rep.run(rep.moves[0].name, "independent").scenario
    servo, cond = sc.servo, sc.conditions
    drives = robot.drives.as_tuple()
    counts = [d.encoder.counts for d in drives[:3]]
    quanta = [d.encoder.quantum(rotary=True) * 1e6 for d in drives[:3]]
    if len(set(counts)) == 1:
        encoders = f"{power_of_ten(counts[0])}-count encoders ({quanta[0]:.4g} µrad a count)"
        quantum = f"{quanta[0]:.4g} µrad"
    else:
        encoders = (f"encoders of {' / '.join(power_of_ten(c) for c in counts)} counts (shoulder / elbow / wrist; "
                    f"{' / '.join(f'{v:.4g}' for v in quanta)} µrad a count)")  # fmt: skip
        quantum = f"{' / '.join(f'{v:.4g}' for v in quanta)} µrad (shoulder / elbow / wrist)"
    if cond.ideal_sensors:
        encoders = "exact (unquantised) position sensing"
    if cond.ideal_velocity:
        velocity = "exact velocity"
    elif servo.velocity_filter_hz is None:
        velocity = "velocity from plain encoder differences"
    else:
        velocity = f"velocity estimated from encoder differences through a {_khz(servo.velocity_filter_hz)} low-pass"
    if servo.ideal_current_loop:
        current, current_short = "an ideal current loop (τ = K_t·i_cmd)", "an ideal current loop"
    else:
        rate = servo.servo_rate_hz * servo.current_loop_ratio
        current, current_short = f"simulated windings with {_khz(rate)} current PI loops", "simulated current loops"
    n = int(cond.delay_samples)
    sample = "sample" if n == 1 else "samples"
    delay = f"{_count(n)} servo {sample} of computation delay" if n else "no computation delay"
    delay_short = f"{_count(n)} servo {sample} of delay" if n else "no delay"
    if not cond.friction:
        friction = "no joint friction"
    else:
        models = {d.friction.model for d in drives if d.friction.coulomb > 0 or d.friction.stribeck > 0}
        if not models:
            friction = "viscous joint friction (no Coulomb or Stribeck terms in the robot)"
        elif models == {FrictionModel.LUGRE}:
            friction = "joint friction (viscous, Coulomb, Stribeck: the LuGre model, which sticks at rest)"
        elif models == {FrictionModel.SMOOTHED}:
            friction = ("joint friction (viscous, Coulomb, Stribeck: the smoothed tanh map, which acts at rest as a "
                        "damper)")  # fmt: skip
        else:
            per = ", ".join(f"{name} {d.friction.model.value}" for name, d in zip(JOINT_NAMES, drives))
            friction = f"joint friction (viscous, Coulomb, Stribeck; {per})"
    return Facts(encoders, quantum, velocity, current, current_short, _khz(servo.servo_rate_hz), delay, delay_short,
                 friction, is_paper_robot(robot))  # fmt: skip


#: the drive-data table's rows: (label, unit, reader of a Drive, assumption key of PAPER_ROBOT_ASSUMPTIONS)
_DRIVE_FIELDS = (
    ("torque constant K_t", "N·m/A (N/A)", lambda d: d.motor.torque_constant, "drives.*.motor.torque_constant"),
    ("back-EMF constant K_e", "V·s/rad (V·s/m)", lambda d: d.motor.back_emf, "drives.*.motor.back_emf"),
    ("winding resistance R", "Ω", lambda d: d.motor.resistance, "drives.*.motor.resistance"),
    ("winding inductance L", "mH", lambda d: d.motor.inductance * 1e3, "drives.*.motor.inductance"),
    ("rotor inertia", "kg·m² (kg)", lambda d: d.motor.rotor_inertia, "drives.*.motor.rotor_inertia"),
    ("peak current", "A", lambda d: d.motor.peak_current, "drives.*.motor.peak_current"),
    ("continuous current", "A", lambda d: d.motor.continuous_current, "drives.*.motor.continuous_current"),
    ("bus voltage", "V", lambda d: d.motor.bus_voltage, "drives.*.motor.bus_voltage"),
    ("encoder", "counts/rev (counts/m)", lambda d: d.encoder.counts, "drives.*.encoder.counts"),
    ("viscous friction", "N·m·s/rad (N·s/m)", lambda d: d.friction.viscous, "drives.*.friction"),
    ("Coulomb friction", "N·m (N)", lambda d: d.friction.coulomb, "drives.*.friction"),
    ("Stribeck (extra breakaway)", "N·m (N)", lambda d: d.friction.stribeck, "drives.*.friction"),
    ("Stribeck velocity", "rad/s (m/s)", lambda d: d.friction.stribeck_velocity, "drives.*.friction"),
    ("friction model", "", lambda d: d.friction.model.value, "drives.*.friction.model"),
    ("bristle stiffness σ0", "N·m/rad (N/m)", lambda d: d.friction.bristle_stiffness, "drives.*.friction.model"),
    ("bristle damping σ1", "N·m·s/rad (N·s/m)", lambda d: d.friction.bristle_damping, "drives.*.friction.model"),
)


def _value(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, str):
        return v
    return power_of_ten(v) if v >= 1e4 else f"{v:.4g}"


def drive_rows(robot: Robot) -> tuple[tuple[str, ...], ...]:
    """(quantity [unit], shoulder, elbow, wrist, z, source) per drive quantity of ``robot``: units on Z in
    brackets; the source the paper robot's documented assumption (the paper gives no drive data) or, for any other
    robot, its robot file ("as above" where the paper robot's assumption is the previous row's). A LuGre quantity
    is listed only where some axis has LuGre friction."""
    drives = robot.drives.as_tuple()
    paper = is_paper_robot(robot)
    lugre = any(d.friction.model is FrictionModel.LUGRE for d in drives)
    rows, previous = [], None
    for label, unit, read, key in _DRIVE_FIELDS:
        if key == "drives.*.friction.model" and label.startswith("bristle") and not lugre:
            continue
        source = PAPER_ROBOT_ASSUMPTIONS[key] if paper else f"the robot file ({robot.name})"
        shown = "as above" if paper and source == previous else source  # one assumption's text once, not five times
        rows.append((f"{label} [{unit}]" if unit else label, *(_value(read(d)) for d in drives), shown))
        previous = source
    return tuple(rows)
