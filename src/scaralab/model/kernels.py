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

from .params import P_G, P_I1, P_I2, P_I3, P_L1, P_L2, P_L3, P_M1, P_M2, P_M3, P_MZ, P_R1, P_R2, P_R3

__all__ = [
    "mass_matrix_into",
    "mass_matrix_partials_into",
    "coriolis_into",
    "bias_into",
    "inverse_dynamics_into",
    "inverse_dynamics_scalars",
    "mass_diagonal_scalars",
    "forward_dynamics_into",
    "forward_dynamics_scalars",
    "locked_forward_dynamics_scalars",
    "holding_torques_scalars",
    "kinetic_energy",
    "forward_kinematics_into",
    "jacobian_into",
    "jacobian_dot_into",
]

_jit = nb.njit(cache=True, fastmath=False, nogil=True)
# helpers that take the parameter vector are inlined at the numba IR level (an array argument costs reference
# counting per call); the scalar-only helpers are ordinary compiled functions, inlined by LLVM
_inline = nb.njit(cache=True, fastmath=False, nogil=True, inline="always")


@_inline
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
def _trig_angles(q_e, q_w):
    """cos and sin of θE, θW and θE + θW (four transcendental calls, the sum by the addition theorem)."""
    ce = math.cos(q_e)
    se = math.sin(q_e)
    cw = math.cos(q_w)
    sw = math.sin(q_w)
    return ce, se, cw, sw, ce * cw - se * sw, se * cw + ce * sw


@_inline
def _trig(q):
    return _trig_angles(q[1], q[2])


@_jit
def _mass_entries(a1, a2, a3, b12, b23, b13, ce, cw, cew):
    """The six independent entries (M11, M12, M13, M22, M23, M33) of the planar block."""
    m33 = a3
    m23 = a3 + b23 * cw
    m22 = a2 + a3 + 2.0 * b23 * cw
    m13 = a3 + b23 * cw + b13 * cew
    m12 = a2 + a3 + b12 * ce + 2.0 * b23 * cw + b13 * cew
    m11 = a1 + a2 + a3 + 2.0 * (b12 * ce + b23 * cw + b13 * cew)
    return m11, m12, m13, m22, m23, m33


@_jit
def _h_coefficients(b12, b23, b13, se, sw, sew):
    """he = −½∂M11/∂θE, hw = −½∂M11/∂θW, h3 = −∂M22/∂θW / 2: every Christoffel symbol is built from them."""
    return b12 * se + b13 * sew, b23 * sw + b13 * sew, b23 * sw


@_jit
def _coriolis_vector(b13, sew, he, hw, h3, w1, w2, w3):
    """The planar C(q, q̇)q̇."""
    c0 = -he * (2.0 * w1 + w2) * w2 - hw * (2.0 * (w1 + w2) + w3) * w3
    c1 = he * w1 * w1 - h3 * (2.0 * (w1 + w2) + w3) * w3
    c2 = b13 * sew * w1 * w1 + h3 * (w1 + w2) * (w1 + w2)
    return c0, c1, c2


@_jit
def mass_matrix_into(p, q, out):
    """Write M(q) (4×4; the Z axis decoupled) into ``out``."""
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig(q)
    m11, m12, m13, m22, m23, m33 = _mass_entries(a1, a2, a3, b12, b23, b13, ce, cw, cew)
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


@_inline
def mass_diagonal_scalars(p, q_e, q_w):
    """The diagonal of M(q) from scalars: (θE, θW) → (M11, M22, M33, M44)."""
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig_angles(q_e, q_w)
    m11, m12, m13, m22, m23, m33 = _mass_entries(a1, a2, a3, b12, b23, b13, ce, cw, cew)
    return m11, m22, m33, p[P_MZ]


@_jit
def mass_matrix_partials_into(p, q, d_e, d_w):
    """Write ∂M/∂θE into ``d_e`` and ∂M/∂θW into ``d_w`` (3×3 planar blocks; M depends on no other coordinate)."""
    _, _, _, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig(q)
    he, hw, h3 = _h_coefficients(b12, b23, b13, se, sw, sew)
    for i in range(3):
        for j in range(3):
            d_e[i, j] = 0.0
            d_w[i, j] = 0.0
    d_e[0, 0] = -2.0 * he
    d_e[0, 1] = -he
    d_e[0, 2] = -b13 * sew
    d_e[1, 0] = d_e[0, 1]
    d_e[2, 0] = d_e[0, 2]
    d_w[0, 0] = -2.0 * hw
    d_w[0, 1] = -(h3 + hw)
    d_w[0, 2] = -hw
    d_w[1, 1] = -2.0 * h3
    d_w[1, 2] = -h3
    d_w[1, 0] = d_w[0, 1]
    d_w[2, 0] = d_w[0, 2]
    d_w[2, 1] = d_w[1, 2]


@_jit
def coriolis_into(p, q, qd, out):
    """Write C(q, q̇) (4×4, Christoffel form) into ``out``: C[k, j] = Σ_i Γ_kij q̇_i.

    Γ_kij = ½(∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k); M depends on θE and θW only.
    """
    _, _, _, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig(q)
    he, hw, h3 = _h_coefficients(b12, b23, b13, se, sw, sew)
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
def bias_into(p, q, qd, out):
    """Write the bias force C(q, q̇)q̇ + G(q) into ``out`` (length 4)."""
    _, _, _, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig(q)
    he, hw, h3 = _h_coefficients(b12, b23, b13, se, sw, sew)
    c0, c1, c2 = _coriolis_vector(b13, sew, he, hw, h3, qd[0], qd[1], qd[2])
    out[0] = c0
    out[1] = c1
    out[2] = c2
    out[3] = p[P_MZ] * p[P_G]


@_inline
def inverse_dynamics_scalars(p, q_e, q_w, w1, w2, w3, a0, a1, a2, a3):
    """τ = M(q)q̈ + C(q, q̇)q̇ + G(q) from scalars: (θE, θW, θ̇S, θ̇E, θ̇W, q̈0..q̈3) → (τ0, τ1, τ2, τ3)."""
    k1, k2, k3, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig_angles(q_e, q_w)
    m11, m12, m13, m22, m23, m33 = _mass_entries(k1, k2, k3, b12, b23, b13, ce, cw, cew)
    he, hw, h3 = _h_coefficients(b12, b23, b13, se, sw, sew)
    c0, c1, c2 = _coriolis_vector(b13, sew, he, hw, h3, w1, w2, w3)
    return (
        m11 * a0 + m12 * a1 + m13 * a2 + c0,
        m12 * a0 + m22 * a1 + m23 * a2 + c1,
        m13 * a0 + m23 * a1 + m33 * a2 + c2,
        p[P_MZ] * (a3 + p[P_G]),
    )


@_jit
def inverse_dynamics_into(p, q, qd, qdd, out):
    """Write τ = M(q)q̈ + C(q, q̇)q̇ + G(q) into ``out`` (length 4; see :func:`inverse_dynamics_scalars`)."""
    out[0], out[1], out[2], out[3] = inverse_dynamics_scalars(
        p, q[1], q[2], qd[0], qd[1], qd[2], qdd[0], qdd[1], qdd[2], qdd[3]
    )


@_jit
def _solve_symmetric3(m11, m12, m13, m22, m23, m33, r0, r1, r2):
    """x with M x = r for the symmetric 3×3 M (upper triangle given), by its adjugate."""
    k00 = m22 * m33 - m23 * m23
    k01 = m13 * m23 - m12 * m33
    k02 = m12 * m23 - m13 * m22
    k11 = m11 * m33 - m13 * m13
    k12 = m12 * m13 - m11 * m23
    k22 = m11 * m22 - m12 * m12
    inv_det = 1.0 / (m11 * k00 + m12 * k01 + m13 * k02)
    return (
        (k00 * r0 + k01 * r1 + k02 * r2) * inv_det,
        (k01 * r0 + k11 * r1 + k12 * r2) * inv_det,
        (k02 * r0 + k12 * r1 + k22 * r2) * inv_det,
    )


@_inline
def forward_dynamics_scalars(p, q_e, q_w, w1, w2, w3, t0, t1, t2, t3):
    """q̈ = M⁻¹(τ − C q̇ − G) from scalars: (θE, θW, θ̇S, θ̇E, θ̇W, τ0..τ3) → (q̈0, q̈1, q̈2, q̈3).

    Inlined into compiled callers (the simulator's plant), so no array is passed. The planar 3×3 system is solved
    by its adjugate (M is symmetric positive definite and, for a physical arm, well conditioned: eigenvalue spread
    ≈ 150 for the paper robot).
    """
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig_angles(q_e, q_w)
    m11, m12, m13, m22, m23, m33 = _mass_entries(a1, a2, a3, b12, b23, b13, ce, cw, cew)
    he, hw, h3 = _h_coefficients(b12, b23, b13, se, sw, sew)
    c0, c1, c2 = _coriolis_vector(b13, sew, he, hw, h3, w1, w2, w3)
    d0, d1, d2 = _solve_symmetric3(m11, m12, m13, m22, m23, m33, t0 - c0, t1 - c1, t2 - c2)
    return d0, d1, d2, t3 / p[P_MZ] - p[P_G]


@_inline
def locked_forward_dynamics_scalars(p, q_e, q_w, w1, w2, w3, t0, t1, t2, t3, l0, l1, l2, l3):
    """q̈ with the joints whose lock flag ``l_j`` is non-zero held at rest (q̈_j = 0, as by an engaged holding brake).

    The free joints obey the rows of M q̈ + C q̇ + G = τ that belong to them, with q̈_locked = 0: the system whose
    locked rows and columns are replaced by unit rows and columns (still symmetric) and whose locked right-hand
    sides are 0. The locked joints' own rows give the constraint torque the brake supplies
    (:func:`holding_torques_scalars`). A locked joint's velocity must be zero (the caller sets it when it locks).
    With no flag set this is :func:`forward_dynamics_scalars` to the bit.
    """
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig_angles(q_e, q_w)
    m11, m12, m13, m22, m23, m33 = _mass_entries(a1, a2, a3, b12, b23, b13, ce, cw, cew)
    he, hw, h3 = _h_coefficients(b12, b23, b13, se, sw, sew)
    c0, c1, c2 = _coriolis_vector(b13, sew, he, hw, h3, w1, w2, w3)
    r0 = t0 - c0
    r1 = t1 - c1
    r2 = t2 - c2
    if l0 != 0.0:
        m11, m12, m13, r0 = 1.0, 0.0, 0.0, 0.0
    if l1 != 0.0:
        m12, m22, m23, r1 = 0.0, 1.0, 0.0, 0.0
    if l2 != 0.0:
        m13, m23, m33, r2 = 0.0, 0.0, 1.0, 0.0
    d0, d1, d2 = _solve_symmetric3(m11, m12, m13, m22, m23, m33, r0, r1, r2)
    return d0, d1, d2, 0.0 if l3 != 0.0 else t3 / p[P_MZ] - p[P_G]


@_inline
def holding_torques_scalars(p, q_e, q_w, w1, w2, w3, t0, t1, t2, t3, l0, l1, l2, l3):
    """The torque (force on Z) each locked joint's brake must supply to hold it: (M q̈ + C q̇ + G − τ)_j with q̈ from
    :func:`locked_forward_dynamics_scalars`; 0 for the free joints. A brake holds while this stays within its
    holding torque."""
    a0, a1, a2, a3 = locked_forward_dynamics_scalars(p, q_e, q_w, w1, w2, w3, t0, t1, t2, t3, l0, l1, l2, l3)
    f0, f1, f2, f3 = inverse_dynamics_scalars(p, q_e, q_w, w1, w2, w3, a0, a1, a2, a3)
    return (
        f0 - t0 if l0 != 0.0 else 0.0,
        f1 - t1 if l1 != 0.0 else 0.0,
        f2 - t2 if l2 != 0.0 else 0.0,
        f3 - t3 if l3 != 0.0 else 0.0,
    )


@_jit
def forward_dynamics_into(p, q, qd, tau, out):
    """Write q̈ = M⁻¹(τ − C q̇ − G) into ``out`` (see :func:`forward_dynamics_scalars`)."""
    out[0], out[1], out[2], out[3] = forward_dynamics_scalars(
        p, q[1], q[2], qd[0], qd[1], qd[2], tau[0], tau[1], tau[2], tau[3]
    )


@_jit
def kinetic_energy(p, q, qd):
    """½ q̇ᵀ M(q) q̇."""
    a1, a2, a3, b12, b23, b13 = _constants(p)
    ce, se, cw, sw, cew, sew = _trig(q)
    m11, m12, m13, m22, m23, m33 = _mass_entries(a1, a2, a3, b12, b23, b13, ce, cw, cew)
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
