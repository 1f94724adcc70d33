"""Compiled scalar kernels: the one source of truth for the closed-form kinematics and dynamics.

Every function here is a numba ``njit`` kernel working on one state and writing into caller-provided arrays, so it
can be called from other compiled code (the simulator's loop) without allocation.  The thin NumPy wrappers in
:mod:`scaralab.model.kinematics` and :mod:`scaralab.model.dynamics` vectorise them over leading batch axes.

Model (derived from first principles, see ``docs/conventions.md`` and the cross-checks in
:mod:`scaralab.model.newton_euler` and :mod:`scaralab.model.lagrange`)::

    M(q) q̈ + C(q, q̇) q̇ + G(q) = τ,        q = (θS, θE, θW, z)

With the constants (p as packed by :func:`scaralab.model.params.pack`)::

    A1 = I1 + m1 L1² + (m2 + m3) R1²      b12 = (m2 L2 + m3 R2) R1
    A2 = I2 + m2 L2² + m3 R2²             b23 = m3 L3 R2
    A3 = I3 + m3 L3²                      b13 = m3 L3 R1

the planar block is::

    M11 = A1 + A2 + A3 + 2 b12 cE + 2 b23 cW + 2 b13 cEW
    M12 = A2 + A3 + b12 cE + 2 b23 cW + b13 cEW
    M13 = A3 + b23 cW + b13 cEW
    M22 = A2 + A3 + 2 b23 cW
    M23 = A3 + b23 cW
    M33 = A3

symmetric, M44 = mz, and C from the Christoffel symbols of M, so that Ṁ − 2C is skew-symmetric.
G = (0, 0, 0, mz g): gravity acts on the Z axis only.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .params import (P_G, P_I1, P_I2, P_I3, P_L1, P_L2, P_L3, P_M1, P_M2, P_M3, P_MZ, P_R1, P_R2, P_R3)

__all__ = [
    "mass_matrix_into",
    "mass_matrix_partials_into",
    "coriolis_into",
    "gravity_into",
    "bias_into",
    "inverse_dynamics_into",
    "forward_dynamics_into",
    "solve_spd3_into",
    "kinetic_energy",
    "forward_kinematics_into",
    "jacobian_into",
    "jacobian_dot_into",
]

_jit = nb.njit(cache=True, fastmath=False, nogil=True)


@_jit
def _constants(p):
    r1 = p[P_R1]
    r2 = p[P_R2]
    l1 = p[P_L1]
    l2 = p[P_L2]
    l3 = p[P_L3]
    m1 = p[P_M1]
    m2 = p[P_M2]
    m3 = p[P_M3]
    a1 = p[P_I1] + m1 * l1 * l1 + (m2 + m3) * r1 * r1
    a2 = p[P_I2] + m2 * l2 * l2 + m3 * r2 * r2
    a3 = p[P_I3] + m3 * l3 * l3
    b12 = (m2 * l2 + m3 * r2) * r1
    b23 = m3 * l3 * r2
    b13 = m3 * l3 * r1
    return a1, a2, a3, b12, b23, b13


@_jit
def mass_matrix_into(p, q, out):
    """Write M(q) (4×4; the Z axis decoupled) into ``out``."""
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce = math.cos(q[1])
    cw = math.cos(q[2])
    cew = math.cos(q[1] + q[2])
    m33 = a3
    m23 = a3 + b23 * cw
    m22 = a2 + a3 + 2.0 * b23 * cw
    m13 = a3 + b23 * cw + b13 * cew
    m12 = a2 + a3 + b12 * ce + 2.0 * b23 * cw + b13 * cew
    m11 = a1 + a2 + a3 + 2.0 * (b12 * ce + b23 * cw + b13 * cew)
    out[0, 0] = m11
    out[0, 1] = m12
    out[0, 2] = m13
    out[1, 0] = m12
    out[1, 1] = m22
    out[1, 2] = m23
    out[2, 0] = m13
    out[2, 1] = m23
    out[2, 2] = m33
    for i in range(3):
        out[i, 3] = 0.0
        out[3, i] = 0.0
    out[3, 3] = p[P_MZ]


@_jit
def mass_matrix_partials_into(p, q, d_e, d_w):
    """Write ∂M/∂θE into ``d_e`` and ∂M/∂θW into ``d_w`` (3×3 planar blocks; M depends on no other coordinate)."""
    _, _, _, b12, b23, b13 = _constants(p)
    se = math.sin(q[1])
    sw = math.sin(q[2])
    sew = math.sin(q[1] + q[2])
    for i in range(3):
        for j in range(3):
            d_e[i, j] = 0.0
            d_w[i, j] = 0.0
    d_e[0, 0] = -2.0 * (b12 * se + b13 * sew)
    d_e[0, 1] = -(b12 * se + b13 * sew)
    d_e[0, 2] = -b13 * sew
    d_e[1, 0] = d_e[0, 1]
    d_e[2, 0] = d_e[0, 2]
    d_w[0, 0] = -2.0 * (b23 * sw + b13 * sew)
    d_w[0, 1] = -(2.0 * b23 * sw + b13 * sew)
    d_w[0, 2] = -(b23 * sw + b13 * sew)
    d_w[1, 1] = -2.0 * b23 * sw
    d_w[1, 2] = -b23 * sw
    d_w[1, 0] = d_w[0, 1]
    d_w[2, 0] = d_w[0, 2]
    d_w[2, 1] = d_w[1, 2]


@_jit
def coriolis_into(p, q, qd, out):
    """Write C(q, q̇) (4×4, Christoffel form) into ``out``: C[k, j] = Σ_i Γ_kij q̇_i.

    Γ_kij = ½(∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k); M depends on θE and θW only.
    """
    _, _, _, b12, b23, b13 = _constants(p)
    se = math.sin(q[1])
    sw = math.sin(q[2])
    sew = math.sin(q[1] + q[2])
    # h-coefficients (all Christoffel symbols are built from these three products)
    he = b12 * se + b13 * sew  # -½ ∂M11/∂θE
    hw = b23 * sw + b13 * sew  # -½ ∂M11/∂θW
    h3 = b23 * sw
    w1 = qd[0]
    w2 = qd[1]
    w3 = qd[2]
    # Closed form of Σ_i Γ_kij q̇_i, expanded from the partials in mass_matrix_partials_into.
    out[0, 0] = -he * w2 - hw * w3
    out[0, 1] = -he * (w1 + w2) - hw * w3
    out[0, 2] = -hw * (w1 + w2 + w3)
    out[1, 0] = he * w1 - h3 * w3
    out[1, 1] = -h3 * w3
    out[1, 2] = -h3 * (w1 + w2 + w3)
    out[2, 0] = hw * w1 + h3 * w2
    out[2, 1] = h3 * (w1 + w2)
    out[2, 2] = 0.0
    for i in range(4):
        out[i, 3] = 0.0
        out[3, i] = 0.0


@_jit
def gravity_into(p, q, out):
    """Write G(q) into ``out``: zero in the horizontal plane, m_z·g on the Z axis (z positive up)."""
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    out[3] = p[P_MZ] * p[P_G]


@_jit
def bias_into(p, q, qd, out):
    """Write the bias force C(q, q̇)q̇ + G(q) into ``out`` (length 4)."""
    _, _, _, b12, b23, b13 = _constants(p)
    se = math.sin(q[1])
    sw = math.sin(q[2])
    sew = math.sin(q[1] + q[2])
    he = b12 * se + b13 * sew
    hw = b23 * sw + b13 * sew
    h3 = b23 * sw
    w1 = qd[0]
    w2 = qd[1]
    w3 = qd[2]
    out[0] = -he * (2.0 * w1 + w2) * w2 - hw * (2.0 * (w1 + w2) + w3) * w3
    out[1] = he * w1 * w1 - h3 * (2.0 * (w1 + w2) + w3) * w3
    out[2] = b13 * sew * w1 * w1 + h3 * (w1 + w2) * (w1 + w2)
    out[3] = p[P_MZ] * p[P_G]


@_jit
def inverse_dynamics_into(p, q, qd, qdd, out):
    """Write τ = M(q)q̈ + C(q, q̇)q̇ + G(q) into ``out`` (length 4)."""
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce = math.cos(q[1])
    cw = math.cos(q[2])
    cew = math.cos(q[1] + q[2])
    m33 = a3
    m23 = a3 + b23 * cw
    m22 = a2 + a3 + 2.0 * b23 * cw
    m13 = a3 + b23 * cw + b13 * cew
    m12 = a2 + a3 + b12 * ce + 2.0 * b23 * cw + b13 * cew
    m11 = a1 + a2 + a3 + 2.0 * (b12 * ce + b23 * cw + b13 * cew)
    bias_into(p, q, qd, out)
    out[0] += m11 * qdd[0] + m12 * qdd[1] + m13 * qdd[2]
    out[1] += m12 * qdd[0] + m22 * qdd[1] + m23 * qdd[2]
    out[2] += m13 * qdd[0] + m23 * qdd[1] + m33 * qdd[2]
    out[3] += p[P_MZ] * qdd[3]


@_jit
def solve_spd3_into(m, b, out):
    """Solve m x = b for a symmetric positive definite 3×3 ``m`` by Cholesky (no allocation)."""
    l11 = math.sqrt(m[0, 0])
    l21 = m[1, 0] / l11
    l31 = m[2, 0] / l11
    l22 = math.sqrt(m[1, 1] - l21 * l21)
    l32 = (m[2, 1] - l31 * l21) / l22
    l33 = math.sqrt(m[2, 2] - l31 * l31 - l32 * l32)
    y1 = b[0] / l11
    y2 = (b[1] - l21 * y1) / l22
    y3 = (b[2] - l31 * y1 - l32 * y2) / l33
    out[2] = y3 / l33
    out[1] = (y2 - l32 * out[2]) / l22
    out[0] = (y1 - l21 * out[1] - l31 * out[2]) / l11


@_jit
def forward_dynamics_into(p, q, qd, tau, out, work_m, work_b):
    """Write q̈ = M⁻¹(τ − C q̇ − G) into ``out``; ``work_m`` (4×4) and ``work_b`` (4) are scratch arrays."""
    mass_matrix_into(p, q, work_m)
    bias_into(p, q, qd, work_b)
    for i in range(4):
        work_b[i] = tau[i] - work_b[i]
    solve_spd3_into(work_m, work_b, out)
    out[3] = work_b[3] / p[P_MZ]


@_jit
def kinetic_energy(p, q, qd):
    """½ q̇ᵀ M(q) q̇."""
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce = math.cos(q[1])
    cw = math.cos(q[2])
    cew = math.cos(q[1] + q[2])
    m33 = a3
    m23 = a3 + b23 * cw
    m22 = a2 + a3 + 2.0 * b23 * cw
    m13 = a3 + b23 * cw + b13 * cew
    m12 = a2 + a3 + b12 * ce + 2.0 * b23 * cw + b13 * cew
    m11 = a1 + a2 + a3 + 2.0 * (b12 * ce + b23 * cw + b13 * cew)
    w1 = qd[0]
    w2 = qd[1]
    w3 = qd[2]
    t = m11 * w1 * w1 + m22 * w2 * w2 + m33 * w3 * w3
    t += 2.0 * (m12 * w1 * w2 + m13 * w1 * w3 + m23 * w2 * w3)
    t += p[P_MZ] * qd[3] * qd[3]
    return 0.5 * t


@_jit
def forward_kinematics_into(p, q, out):
    """Write the tool pose (x, y, φ) into ``out[:3]``."""
    r1 = p[P_R1]
    r2 = p[P_R2]
    r3 = p[P_R3]
    a1 = q[0]
    a12 = a1 + q[1]
    a123 = a12 + q[2]
    out[0] = r1 * math.cos(a1) + r2 * math.cos(a12) + r3 * math.cos(a123)
    out[1] = r1 * math.sin(a1) + r2 * math.sin(a12) + r3 * math.sin(a123)
    out[2] = a123


@_jit
def jacobian_into(p, q, out):
    """Write the 3×3 Jacobian ∂(x, y, φ)/∂(θS, θE, θW) of the tool pose into ``out``."""
    r1 = p[P_R1]
    r2 = p[P_R2]
    r3 = p[P_R3]
    a1 = q[0]
    a12 = a1 + q[1]
    a123 = a12 + q[2]
    s1 = r1 * math.sin(a1)
    s12 = r2 * math.sin(a12)
    s123 = r3 * math.sin(a123)
    c1 = r1 * math.cos(a1)
    c12 = r2 * math.cos(a12)
    c123 = r3 * math.cos(a123)
    out[0, 0] = -(s1 + s12 + s123)
    out[0, 1] = -(s12 + s123)
    out[0, 2] = -s123
    out[1, 0] = c1 + c12 + c123
    out[1, 1] = c12 + c123
    out[1, 2] = c123
    out[2, 0] = 1.0
    out[2, 1] = 1.0
    out[2, 2] = 1.0


@_jit
def jacobian_dot_into(p, q, qd, out):
    """Write dJ/dt (3×3) along the motion (q, q̇) into ``out``."""
    r1 = p[P_R1]
    r2 = p[P_R2]
    r3 = p[P_R3]
    a1 = q[0]
    a12 = a1 + q[1]
    a123 = a12 + q[2]
    w1 = qd[0]
    w12 = w1 + qd[1]
    w123 = w12 + qd[2]
    sa = r1 * math.sin(a1) * w1
    sb = r2 * math.sin(a12) * w12
    sc = r3 * math.sin(a123) * w123
    ca = r1 * math.cos(a1) * w1
    cb = r2 * math.cos(a12) * w12
    cc = r3 * math.cos(a123) * w123
    out[0, 0] = -(ca + cb + cc)
    out[0, 1] = -(cb + cc)
    out[0, 2] = -cc
    out[1, 0] = -(sa + sb + sc)
    out[1, 1] = -(sb + sc)
    out[1, 2] = -sc
    out[2, 0] = 0.0
    out[2, 1] = 0.0
    out[2, 2] = 0.0
