"""The dynamics linear in its parameters: τ = Y(q, q̇, q̈)·β, with β the robot's base parameters.

The kinetic energy of the arm (``docs/conventions.md``; the closed form in :mod:`scaralab.model.kernels`), in the
absolute rates ω1 = θ̇S, ω12 = θ̇S + θ̇E, ω123 = θ̇S + θ̇E + θ̇W, is a sum of six terms, each one parameter times a
function of the state::

    T = ½A1·ω1² + ½A2·ω12² + ½A3·ω123² + b12·cos θE·ω1·ω12 + b23·cos θW·ω12·ω123 + b13·cos(θE+θW)·ω1·ω123

    A1 = I1 + m1 L1² + (m2 + m3) R1²,   A2 = I2 + m2 L2² + m3 R2²,   A3 = I3 + m3 L3²   (I_i with the rotor inertia)
    b12 = R1·h2,  b23 = R2·h3,  b13 = R1·h3,   h2 = m2 L2 + m3 R2,   h3 = m3 L3        (link 3 with the payload)

and Lagrange's equation of each term gives its column of the regressor. With the link lengths R_i known (they are
the geometry, measured far better than any mass property), b23 and b13 are one parameter h3 seen twice, and the
planar arm has five **base parameters** — A1, A2, A3, h2, h3: the combinations that the torques determine; no
trajectory can separate, say, I1 from m1·L1², or m2 from L2. The Z axis adds its moving mass m_z (inertia) and its
weight F_z (the constant force the drive holds; m_z·g when nothing else acts, kept separate so a counterbalance or a
cable force shows). Friction adds, per axis, a viscous coefficient and a Coulomb level (the Coulomb term smoothed as
scaralab's plant smooths it, tanh(q̇/v_smooth)): 15 parameters in all, :data:`BASE_PARAMETERS`.

``tests/test_regressor.py`` checks Y·β against :func:`scaralab.inverse_dynamics` (plus the plant's friction) to
1e-12 on random robots and states, the columns' independence (the stacked regressor of a rich trajectory has full
column rank), and, with the crosscheck extra, Y against Pinocchio's joint-torque regressor mapped to the base
parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._arrays import broadcast_vectors
from .params import effective_wrist
from .records import JOINT_NAMES, Robot

__all__ = ["BaseParameter", "BASE_PARAMETERS", "N_BASE", "base_parameters", "base_regressor", "RIGID", "FRICTION"]


@dataclass(frozen=True)
class BaseParameter:
    """One base parameter: its name, unit and what it stands for."""

    name: str
    unit: str
    meaning: str


BASE_PARAMETERS: tuple[BaseParameter, ...] = (
    BaseParameter("A1", "kg·m²", "I1 + J1 + m1·L1² + (m2 + m3)·R1²: shoulder link about the shoulder, the rest at R1"),
    BaseParameter("A2", "kg·m²", "I2 + J2 + m2·L2² + m3·R2²: elbow link about the elbow, link 3 at R2"),
    BaseParameter("A3", "kg·m²", "I3 + J3 + m3·L3²: wrist link (with payload) about the wrist"),
    BaseParameter("h2", "kg·m", "m2·L2 + m3·R2: first moment of the elbow link and what it carries, about the elbow"),
    BaseParameter("h3", "kg·m", "m3·L3: first moment of the wrist link (with payload) about the wrist"),
    BaseParameter("m_z", "kg", "mass the Z axis moves (carriage, arm, payload, forcer)"),
    BaseParameter("F_z", "N", "the Z axis's static load: m_z·g unless something else pulls"),
    *(BaseParameter(f"fv_{a}", "N·s/m" if a == "z" else "N·m·s/rad", f"viscous friction of {a}") for a in JOINT_NAMES),
    *(BaseParameter(f"fc_{a}", "N" if a == "z" else "N·m", f"Coulomb friction level of {a}") for a in JOINT_NAMES),
)
N_BASE = len(BASE_PARAMETERS)
#: indices of the rigid-body parameters and of the friction parameters in β
RIGID = tuple(range(7))
FRICTION = tuple(range(7, N_BASE))


def base_parameters(robot: Robot) -> np.ndarray:
    """β of ``robot``, (15,), in the order of :data:`BASE_PARAMETERS` (payload folded into link 3, rotor inertias
    in the I_i; friction from the drives — Coulomb level only, Stribeck terms are not in the linear model; zero
    friction without drives)."""
    s, e = robot.links.shoulder, robot.links.elbow
    m3, l3, i3 = effective_wrist(robot)
    j1, j2, j3, jz = robot.rotor_inertias()
    r1, r2 = s.length, e.length
    mz = robot.total_moving_mass + jz
    beta = np.zeros(N_BASE)
    beta[0] = s.inertia + j1 + s.mass * s.com**2 + (e.mass + m3) * r1**2
    beta[1] = e.inertia + j2 + e.mass * e.com**2 + m3 * r2**2
    beta[2] = i3 + j3 + m3 * l3**2
    beta[3] = e.mass * e.com + m3 * r2
    beta[4] = m3 * l3
    beta[5] = mz
    beta[6] = mz * robot.gravity
    if robot.drives is not None:
        for j, d in enumerate(robot.drives.as_tuple()):
            beta[7 + j] = d.friction.viscous
            beta[11 + j] = d.friction.coulomb
    return beta


def base_regressor(robot: Robot, q, qd, qdd, *, smoothing=None) -> np.ndarray:
    """Y(q, q̇, q̈), (..., 4, 15): the joint torques [N·m, N] are ``Y @ base_parameters(robot)``.

    Only the link lengths R1, R2 of ``robot`` enter Y (and, for the Coulomb columns, the drives' smoothing
    velocities, or ``smoothing`` (4,) [rad/s, m/s] given here; default 1e-3 without drives). ``q``, ``qd``, ``qdd``
    are (..., 4) and broadcast.
    """
    (q, qd, qdd), n = broadcast_vectors([("q", q), ("qd", qd), ("qdd", qdd)])
    if n != 4:
        raise ValueError(f"q, qd, qdd have {n} components: the regressor needs all four axes (θS, θE, θW, z)")
    r1, r2 = robot.links.shoulder.length, robot.links.elbow.length
    if smoothing is None:
        drives = robot.drives
        smoothing = [1e-3] * 4 if drives is None else [d.friction.smoothing_velocity for d in drives.as_tuple()]
    smoothing = np.asarray(smoothing, float)
    if smoothing.shape != (4,) or not np.all(np.isfinite(smoothing) & (smoothing > 0)):
        raise ValueError(f"smoothing = {smoothing!r}: must be 4 finite velocities > 0")
    y = np.zeros(q.shape[:-1] + (4, N_BASE))
    _, te, tw = q[..., 0], q[..., 1], q[..., 2]
    de, dw = qd[..., 1], qd[..., 2]
    w1 = qd[..., 0]
    w12 = w1 + de
    w123 = w12 + dw
    a1 = qdd[..., 0]
    a12 = a1 + qdd[..., 1]
    a123 = a12 + qdd[..., 2]
    ce, se = np.cos(te), np.sin(te)
    cw, sw = np.cos(tw), np.sin(tw)
    cp, sp = np.cos(te + tw), np.sin(te + tw)
    dp = de + dw
    # A1, A2, A3: ½A·ω² terms
    y[..., 0, 0] = a1
    y[..., 0, 1] = y[..., 1, 1] = a12
    y[..., 0, 2] = y[..., 1, 2] = y[..., 2, 2] = a123
    # b12 = R1·h2: T = b12·cE·ω1·ω12
    b12_1 = ce * (a1 + a12) - se * de * (w1 + w12)
    b12_2 = ce * a1 - se * de * w1 + se * w1 * w12
    # b23 = R2·h3: T = b23·cW·ω12·ω123
    b23_12 = cw * (a123 + a12) - sw * dw * (w123 + w12)
    b23_3 = cw * a12 - sw * dw * w12 + sw * w12 * w123
    # b13 = R1·h3: T = b13·cos(θE+θW)·ω1·ω123
    b13_1 = cp * (a123 + a1) - sp * dp * (w123 + w1)
    b13_23 = cp * a1 - sp * dp * w1 + sp * w1 * w123
    y[..., 0, 3] = r1 * b12_1
    y[..., 1, 3] = r1 * b12_2
    y[..., 0, 4] = r2 * b23_12 + r1 * b13_1
    y[..., 1, 4] = r2 * b23_12 + r1 * b13_23
    y[..., 2, 4] = r2 * b23_3 + r1 * b13_23
    # Z: m_z·z̈ + F_z
    y[..., 3, 5] = qdd[..., 3]
    y[..., 3, 6] = 1.0
    for j in range(4):
        y[..., j, 7 + j] = qd[..., j]
        y[..., j, 11 + j] = np.tanh(qd[..., j] / smoothing[j])
    return y
