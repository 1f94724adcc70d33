"""Packing of a :class:`~scaralab.model.records.Robot` into the flat float64 vector the compiled kernels read.

The payload is folded into the wrist link (parallel-axis theorem), so every kernel sees three effective rigid links
and the Z moving mass.  Layout (indices are module constants, so kernels and wrappers cannot disagree)::

    [R1, R2, R3, L1, L2, L3, I1, I2, I3, m1, m2, m3, mz, g]

R: link lengths, L: centroid distances from the proximal joint, I: centroidal inertias plus the rotor inertia of the
link's own motor (a direct-drive rotor turns with its link), m: masses (effective link 3), mz: total mass the Z axis
moves (carriage, arm, payload and Z forcer), g: gravity.
"""

from __future__ import annotations

import numpy as np

from .records import Robot

__all__ = [
    "N_PARAMS",
    "pack",
    "packed",
    "effective_wrist",
    "P_R1",
    "P_R2",
    "P_R3",
    "P_L1",
    "P_L2",
    "P_L3",
    "P_I1",
    "P_I2",
    "P_I3",
    "P_M1",
    "P_M2",
    "P_M3",
    "P_MZ",
    "P_G",
]

P_R1, P_R2, P_R3 = 0, 1, 2
P_L1, P_L2, P_L3 = 3, 4, 5
P_I1, P_I2, P_I3 = 6, 7, 8
P_M1, P_M2, P_M3 = 9, 10, 11
P_MZ = 12
P_G = 13
N_PARAMS = 14


def effective_wrist(robot: Robot) -> tuple[float, float, float]:
    """(mass, com, centroidal inertia) of the wrist link with the payload rigidly attached."""
    w = robot.links.wrist
    p = robot.payload
    m = w.mass + p.mass
    com = (w.mass * w.com + p.mass * p.offset) / m
    inertia = w.inertia + w.mass * (w.com - com) ** 2 + p.inertia + p.mass * (p.offset - com) ** 2
    return m, com, inertia


def pack(robot: Robot) -> np.ndarray:
    """The kernel parameter vector of ``robot`` (payload folded into link 3, rotor inertias added)."""
    s, e = robot.links.shoulder, robot.links.elbow
    m3, l3, i3 = effective_wrist(robot)
    p = np.empty(N_PARAMS)
    p[P_R1], p[P_R2], p[P_R3] = s.length, e.length, robot.links.wrist.length
    p[P_L1], p[P_L2], p[P_L3] = s.com, e.com, l3
    j1, j2, j3, jz = robot.rotor_inertias()
    p[P_I1], p[P_I2], p[P_I3] = s.inertia + j1, e.inertia + j2, i3 + j3
    p[P_M1], p[P_M2], p[P_M3] = s.mass, e.mass, m3
    p[P_MZ] = robot.total_moving_mass + jz
    p[P_G] = robot.gravity
    return p


def packed(robot: Robot) -> np.ndarray:
    """:func:`pack` of ``robot``, computed once per record and cached on it (read-only: do not write into it)."""
    return robot._packed.value
