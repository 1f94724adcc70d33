"""Random but physically valid robot records for the tests (seeded numpy generator or hypothesis strategy)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from scaralab.model import (
    Drive,
    Drives,
    Encoder,
    JointLimit,
    Limits,
    Link,
    Links,
    Motor,
    Payload,
    Robot,
    ZAxis,
    replace,
)

LIMITS = Limits(
    shoulder=JointLimit(position=(-3.3, 3.3), velocity=6.0, acceleration=30.0, effort=60.0),
    elbow=JointLimit(position=(-3.05, 3.05), velocity=8.0, acceleration=40.0, effort=40.0),
    wrist=JointLimit(position=(-3.3, 3.3), velocity=10.0, acceleration=60.0, effort=10.0),
    z=JointLimit(position=(0.0, 0.35), velocity=0.5, acceleration=5.0, effort=600.0),
)


def make_robot(
    lengths,
    com_fractions,
    inertia_fractions,
    masses,
    *,
    carriage=1.0,
    payload=(0.0, 0.0, 0.0),
    gravity=9.80665,
    name="random",
) -> Robot:
    """A robot from dimensionless choices: com = fraction·length, inertia = fraction·m·length².

    ``payload`` = (mass, offset fraction of R3, inertia fraction of mass·R3²); Z moving mass = carriage + arm.
    """
    links = [
        Link(length=float(r), com=float(c * r), inertia=float(i * m * r * r), mass=float(m))
        for r, c, i, m in zip(lengths, com_fractions, inertia_fractions, masses)
    ]
    pm, po, pi = payload
    r3 = float(lengths[2])
    return Robot(
        name=name,
        links=Links(shoulder=links[0], elbow=links[1], wrist=links[2]),
        z_axis=ZAxis(moving_mass=float(sum(masses) + carriage), stroke=0.35),
        limits=LIMITS,
        payload=Payload(mass=float(pm), offset=float(po * r3), inertia=float(pi * pm * r3 * r3)),
        rated_payload=5.0,
        gravity=float(gravity),
    )


def make_drives(rotor_inertias) -> Drives:
    """Drives whose motors have the given rotor inertias (kg·m² for the three arm motors, forcer mass kg on Z) and
    a peak torque exactly at each :data:`LIMITS` effort; the electrical values are plausible but arbitrary."""
    drives = []
    for rotor, lim in zip(rotor_inertias, LIMITS.as_tuple()):
        kt = 0.02 * lim.effort  # peak current 50 A gives the effort limit
        motor = Motor(
            torque_constant=kt,
            back_emf=kt,
            resistance=1.0,
            inductance=2e-3,
            rotor_inertia=float(rotor),
            peak_current=50.0,
            continuous_current=20.0,
            bus_voltage=320.0,
        )
        drives.append(Drive(motor=motor, encoder=Encoder(counts=4e6)))
    return Drives(shoulder=drives[0], elbow=drives[1], wrist=drives[2], z=drives[3])


def random_rotor_inertias(rng: np.random.Generator) -> np.ndarray:
    """Random rotor inertias of the three arm motors [kg·m²] (up to about a light link's own) and Z forcer mass [kg]."""
    return np.concatenate([rng.uniform(1e-4, 0.3, 3), rng.uniform(0.0, 10.0, 1)])


def random_robot(rng: np.random.Generator, *, payload: bool | None = None, with_drives: bool = False) -> Robot:
    """One random robot; ``payload`` None draws whether it carries one; ``with_drives`` adds drives with random rotor
    inertias (drawn last: the robot's other values are those drawn without drives from the same generator state)."""
    if payload is None:
        payload = bool(rng.integers(2))
    pay = (rng.uniform(0.01, 3.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 0.2)) if payload else (0.0, 0.0, 0.0)
    robot = make_robot(
        lengths=rng.uniform(0.05, 0.6, 3),
        com_fractions=rng.uniform(0.0, 1.0, 3),
        inertia_fractions=rng.uniform(0.0, 0.3, 3),
        masses=rng.uniform(0.2, 20.0, 3),
        carriage=rng.uniform(0.0, 30.0),
        payload=pay,
        gravity=rng.uniform(0.0, 12.0),
    )
    if with_drives:
        robot = replace(robot, drives=make_drives(random_rotor_inertias(rng)))
    return robot


def random_robots(seed: int, n: int, *, with_drives: bool = False) -> list[Robot]:
    rng = np.random.default_rng(seed)
    return [random_robot(rng, with_drives=with_drives) for _ in range(n)]


def random_states(rng: np.random.Generator, n: int, size: int = 4):
    """``n`` random (q, q̇, q̈) with angles over several turns and rates of a few rad/s."""
    q = rng.uniform(-2 * np.pi, 2 * np.pi, (n, size))
    qd = rng.uniform(-5.0, 5.0, (n, size))
    qdd = rng.uniform(-40.0, 40.0, (n, size))
    return q, qd, qdd


_unit = st.floats(0.0, 1.0, allow_nan=False)


@st.composite
def robots(draw, *, payload: bool | None = None, with_drives: bool | None = False) -> Robot:
    """Hypothesis strategy of valid robots (edge cases included: com at either end); ``with_drives`` adds drives
    with drawn rotor inertias (None: draws whether to)."""
    lengths = [draw(st.floats(0.02, 1.0)) for _ in range(3)]
    coms = [draw(_unit) for _ in range(3)]
    # inertia > 0: a link with no inertia about its joint (com = 0 and I = 0) makes M singular
    inertias = [draw(st.floats(1e-3, 0.5)) for _ in range(3)]
    masses = [draw(st.floats(0.05, 30.0)) for _ in range(3)]
    carry = draw(st.booleans()) if payload is None else payload
    pay = (draw(st.floats(0.001, 5.0)), draw(_unit), draw(st.floats(0.0, 0.3))) if carry else (0.0, 0.0, 0.0)
    robot = make_robot(
        lengths,
        coms,
        inertias,
        masses,
        carriage=draw(st.floats(0.0, 50.0)),
        payload=pay,
        gravity=draw(st.floats(0.0, 20.0)),
    )
    drives = draw(st.booleans()) if with_drives is None else with_drives
    if drives:
        rotors = [draw(st.floats(0.0, 0.5)) for _ in range(3)] + [draw(st.floats(0.0, 20.0))]
        robot = replace(robot, drives=make_drives(rotors))
    return robot
