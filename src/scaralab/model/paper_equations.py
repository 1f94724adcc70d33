"""The paper's printed equations, transcribed AS PRINTED — for the errata comparison only; never used by the model.

He, Mai et al., "Dynamic modeling, simulation, and experimental verification of a wafer handling SCARA robot with
decoupling servo control", IEEE Access 7 (2019), Sections II and III-A.  Every function here evaluates one printed
equation numerically, with its misprints kept, so that ``docs/errata.md`` can state how far each one is from the
derived model (:mod:`scaralab.model.kernels`).  Nothing in the library imports this module; do not use it to
compute dynamics.

Symbols: the paper's R_i, L_i, I_i, m_i are taken from :func:`scaralab.model.params.pack` (the payload folded into
link 3), S_X / C_X are sin / cos of the listed joint angles (S_EW = sin(θE + θW), S_SE = sin(θS + θE), ...).

Readings taken where the print is ambiguous (each is also noted at the function that uses it):

* eq. 5: the first term multiplies "θ_S" without a dot; read as θ̇_S (a velocity equation).
* eq. 7: the printed matrix has two columns; the second entries "−R3 S_SEW − R2 S_SE − R3 S_SEW" and
  "R3 C_SEW + R2 C_SE R3 C_SEW" are read as a lost column separator, i.e. columns 2 and 3 are
  (−R3 S_SEW − R2 S_SE, R3 C_SEW + R2 C_SE) and (−R3 S_SEW, R3 C_SEW).  The literal two-column matrix cannot
  multiply the three-vector of eq. 6.
* eq. 14: "θ_W²" (no dot) read as θ̇_W².
* eq. 16: kept as printed, including the extra term "(I3 + m3 L3² − m3 L3 R2 C_W) θ̇_E" (single dot, a repeat of the
  θ̈_E coefficient) and "−2 m3 L3 R2 S_W θ̇_E θ̇_E" (read literally as θ̇_E²; θ̇_S θ̇_E was evidently meant).
  ``newton_euler_eq14_16(..., fix_typos=True)`` drops the extra term and reads θ̇_S θ̇_E.
* eq. 20: the stray "C" after the closing parenthesis of the m3 group is dropped (a typesetting remnant: no symbol
  C without subscript exists in the paper).
* eq. 22: "+ −m3(...)" is read literally, as minus the m3 group (``m21_sign=-1``, the default);
  ``m21_sign=+1`` gives the other reading.
* eq. 32: "θ_W" (no dot) read as θ̇_W.
* eq. 46: "V(θ, θ̇) θ" is kept as printed (V multiplies the angles); ``velocity_product=True`` uses θ̇.

:func:`errata_table` evaluates every comparison the errata document quotes; ``scaralab errata`` prints it as
Markdown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import P_I1, P_I2, P_I3, P_L1, P_L2, P_L3, P_M1, P_M2, P_M3, P_R1, P_R2, P_R3, pack
from .records import Robot

__all__ = [
    "TYPICAL_Q",
    "TYPICAL_QD",
    "TYPICAL_QDD",
    "BACKWARD_LINK2_SHIFT",
    "CONVENTIONS",
    "derived_in_convention",
    "jacobian_eq4_5",
    "jacobian_eq7",
    "newton_euler_eq14_16",
    "mass_matrix_eq19_27",
    "v_matrix_eq28_36",
    "lagrange_wrist_eq43",
    "control_law_eq46",
    "outer_loop_eq47",
    "error_poles_eq47",
    "error_poles_eq48",
    "Erratum",
    "errata_table",
    "format_table",
    "indefinite_fraction",
]

#: The pose, velocities and accelerations the errata document quotes (rad, rad/s, rad/s²).
TYPICAL_Q = np.array([0.3, 1.2, -0.7])
TYPICAL_QD = np.array([0.8, -0.5, 1.5])
TYPICAL_QDD = np.array([1.0, 2.0, -3.0])

#: The convention that explains the printed Newton–Euler equations (14)–(16) and M11, M12: the paper's elbow and
#: wrist angles equal the project's plus this shift, θE_paper = θE + π, θW_paper = θW − π.  That is, link 2's axis
#: points from the wrist joint back to the elbow joint (equivalently: R2 and L2 negated at the same angles).
BACKWARD_LINK2_SHIFT = np.array([0.0, np.pi, -np.pi])


class _P:
    """The paper's symbols as floats (R1..R3, L1..L3, I1..I3, m1..m3)."""

    def __init__(self, robot: Robot):
        p = pack(robot)
        self.R1, self.R2, self.R3 = p[P_R1], p[P_R2], p[P_R3]
        self.L1, self.L2, self.L3 = p[P_L1], p[P_L2], p[P_L3]
        self.I1, self.I2, self.I3 = p[P_I1], p[P_I2], p[P_I3]
        self.m1, self.m2, self.m3 = p[P_M1], p[P_M2], p[P_M3]


def _angles(q):
    q = np.asarray(q, dtype=float)
    return q[..., 0], q[..., 1], q[..., 2]


def _trig(q):
    _, te, tw = _angles(q)
    return np.cos(te), np.cos(tw), np.cos(te + tw), np.sin(te), np.sin(tw), np.sin(te + tw)


# --------------------------------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------------------------------


def jacobian_eq4_5(robot: Robot, q) -> np.ndarray:
    """The position Jacobian ∂(x_T, y_T)/∂(θS, θE, θW) read off eqs. (4) and (5) as printed, (..., 2, 3).

    Eq. (4) prints cos where the derivative of x_T needs sin in its θ̇_E and θ̇_W coefficients; kept.  Eq. (5)'s
    "θ_S" read as θ̇_S.
    """
    P = _P(robot)
    ts, te, tw = _angles(q)
    s, se, sew = np.sin(ts), np.sin(ts + te), np.sin(ts + te + tw)
    c, ce, cew = np.cos(ts), np.cos(ts + te), np.cos(ts + te + tw)
    j = np.zeros(np.shape(ts) + (2, 3))
    j[..., 0, 0] = -P.R3 * sew - P.R2 * se - P.R1 * s
    j[..., 0, 1] = -P.R3 * cew - P.R2 * ce  # printed with cos (should be sin)
    j[..., 0, 2] = -P.R3 * cew  # printed with cos (should be sin)
    j[..., 1, 0] = P.R3 * cew + P.R2 * ce + P.R1 * c
    j[..., 1, 1] = P.R3 * cew + P.R2 * ce
    j[..., 1, 2] = P.R3 * cew
    return j


def jacobian_eq7(robot: Robot, q) -> np.ndarray:
    """Eq. (7) read with the lost column separator restored, (..., 2, 3) (the print shows two columns and no φ row)."""
    P = _P(robot)
    ts, te, tw = _angles(q)
    s_s, s_se, s_sew = np.sin(ts), np.sin(ts + te), np.sin(ts + te + tw)
    c_s, c_se, c_sew = np.cos(ts), np.cos(ts + te), np.cos(ts + te + tw)
    j = np.zeros(np.shape(ts) + (2, 3))
    j[..., 0, 0] = -P.R3 * s_sew - P.R2 * s_se - P.R1 * s_s
    j[..., 0, 1] = -P.R3 * s_sew - P.R2 * s_se
    j[..., 0, 2] = -P.R3 * s_sew
    j[..., 1, 0] = P.R3 * c_sew + P.R2 * c_se + P.R1 * c_s
    j[..., 1, 1] = P.R3 * c_sew + P.R2 * c_se
    j[..., 1, 2] = P.R3 * c_sew
    return j


# --------------------------------------------------------------------------------------------------------------
# Dynamics
# --------------------------------------------------------------------------------------------------------------


def newton_euler_eq14_16(robot: Robot, q, qd, qdd, *, fix_typos: bool = False) -> np.ndarray:
    """Joint torques (n_S, n_E, n_W) of eqs. (14), (15), (16) as printed, (..., 3).

    ``fix_typos=True`` removes the two misprints of eq. (16) (the extra "(…) θ̇_E" term and θ̇_E θ̇_E for
    θ̇_S θ̇_E); the printed signs are kept either way.
    """
    P = _P(robot)
    I1, I2, I3, m1, m2, m3 = P.I1, P.I2, P.I3, P.m1, P.m2, P.m3
    R1, R2, L1, L2, L3 = P.R1, P.R2, P.L1, P.L2, P.L3
    cE, cW, cEW, sE, sW, sEW = _trig(q)
    qd = np.asarray(qd, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    dS, dE, dW = qd[..., 0], qd[..., 1], qd[..., 2]
    aS, aE, aW = qdd[..., 0], qdd[..., 1], qdd[..., 2]

    n_s = (
        (
            I1
            + I2
            + I3
            + m1 * L1**2
            + m2 * L2**2
            + m2 * R1**2
            + m3 * L3**2
            + m3 * R1**2
            + m3 * R2**2
            + 2 * m3 * L3 * R1 * cEW
            - 2 * m2 * L2 * R1 * cE
            - 2 * m3 * L3 * R2 * cW
            - 2 * m3 * R2 * R1 * cE
        )
        * aS
        + (
            I2
            + I3
            + m2 * L2**2
            + m3 * L3**2
            + m3 * R2**2
            + m3 * L3 * R1 * cEW
            - m2 * L2 * R1 * cE
            - 2 * m3 * L3 * R2 * cW
            - m3 * R2 * R1 * cE
        )
        * aE
        + (I3 + m3 * L3**2 + m3 * L3 * R1 * cEW - m3 * L3 * R2 * cW) * aW
        + (-m3 * L3 * R1 * sEW + m2 * L2 * R1 * sE + m3 * R2 * R1 * sE) * dE**2
        + (-m3 * L3 * R1 * sEW + m3 * L3 * R2 * sW) * dW**2  # printed "θ_W²": read θ̇_W²
        + (-2 * m3 * L3 * R1 * sEW + 2 * m2 * L2 * R1 * sE + 2 * m3 * R2 * R1 * sE) * dS * dE
        + (-2 * m3 * L3 * R1 * sEW + 2 * m3 * L3 * R2 * sW) * dS * dW
        + (-2 * m3 * L3 * R1 * sEW + 2 * m3 * L3 * R2 * sW) * dE * dW
    )

    n_e = (
        (
            I2
            + I3
            + m3 * L3**2
            + m3 * R2**2
            + m2 * L2**2
            - 2 * m3 * L3 * R2 * cW
            + m3 * L3 * R1 * cEW
            - m3 * R2 * R1 * cE
            - m2 * L2 * R1 * cE
        )
        * aS
        + (I2 + I3 + m3 * L3**2 + m3 * R2**2 + m2 * L2**2 - 2 * m3 * L3 * R2 * cW) * aE
        + (I3 + m3 * L3**2 - m3 * L3 * R2 * cW) * aW
        + (m3 * L3 * R1 * sEW - m3 * R2 * R1 * sE - m2 * L2 * R1 * sE) * dS**2
        + m3 * L3 * R2 * sW * dW**2
        + 2 * m3 * L3 * R2 * sW * dS * dW
        + 2 * m3 * L3 * R2 * sW * dE * dW
    )

    n_w = (
        (I3 + m3 * L3**2 - m3 * L3 * R2 * cW + m3 * L3 * R1 * cEW) * aS
        + (I3 + m3 * L3**2 - m3 * L3 * R2 * cW) * aE
        + (I3 + m3 * L3**2) * aW
        + (-m3 * L3 * R2 * sW + m3 * L3 * R1 * sEW) * dS**2
        + (-m3 * L3 * R2 * sW) * dE**2
    )
    if fix_typos:
        n_w = n_w + (-2 * m3 * L3 * R2 * sW) * dS * dE
    else:
        n_w = (
            n_w
            + (I3 + m3 * L3**2 - m3 * L3 * R2 * cW) * dE  # the repeated term with a single dot
            + (-2 * m3 * L3 * R2 * sW) * dE * dE
        )  # printed θ̇_E θ̇_E
    return np.stack(np.broadcast_arrays(n_s, n_e, n_w), axis=-1)


def mass_matrix_eq19_27(robot: Robot, q, *, m21_sign: float = -1.0) -> np.ndarray:
    """The printed mass matrix of eqs. (19)–(27), (..., 3, 3) (not symmetric).

    Eq. (20)'s stray trailing "C" is dropped; eq. (22)'s "+ −m3(…)" is read with ``m21_sign`` (−1: literal).
    """
    P = _P(robot)
    I1, I2, I3, m1, m2, m3 = P.I1, P.I2, P.I3, P.m1, P.m2, P.m3
    R1, R2, L1, L2, L3 = P.R1, P.R2, P.L1, P.L2, P.L3
    cE, cW, cEW, *_ = _trig(q)
    m = np.zeros(np.shape(cE) + (3, 3))
    m[..., 0, 0] = (
        (I1 + I2 + I3)
        + m1 * L1**2
        + m2 * (L2**2 + R1**2 - 2 * L2 * R1 * cE)
        + m3 * (L3**2 + R2**2 + R1**2 - 2 * L3 * R2 * cW + 2 * L3 * R1 * cEW - 2 * R2 * R1 * cE)
    )
    m[..., 0, 1] = (
        (I2 + I3) + m2 * (L2**2 - L2 * R1 * cE) + m3 * (L3**2 + R2**2 - 2 * L3 * R2 * cW + L3 * R1 * cEW - R2 * R1 * cE)
    )
    m[..., 0, 2] = I3 + m3 * (L3**2 + L3 * R2 * cW + L3 * R1 * cEW)
    m[..., 1, 0] = (
        (I2 + I3)
        + m2 * (L2**2 + L2 * R1 * cE)
        + m21_sign * m3 * (L3**2 + R2**2 + 2 * L3 * R2 * cW + L3 * R1 * cEW + R2 * R1 * cE)
    )
    m[..., 1, 1] = (I2 + I3) + m2 * L2**2 + m3 * (L3**2 + R2**2 + 2 * L3 * R2 * cW)
    m[..., 1, 2] = I3 + m3 * (L3**2 + L3 * R2 * cW)
    m[..., 2, 0] = I3 + m3 * L3**2 + m3 * L3 * R2 * cW + m3 * L3 * R1 * cEW
    m[..., 2, 1] = I3 + m3 * L3**2 + m3 * L3 * R2 * cW
    m[..., 2, 2] = I3 + m3 * L3**2
    return m


def v_matrix_eq28_36(robot: Robot, q, qd) -> np.ndarray:
    """The printed centrifugal/Coriolis matrix V of eqs. (28)–(36), (..., 3, 3).  Eq. (32)'s "θ_W" read as θ̇_W."""
    P = _P(robot)
    m2, m3, R1, R2, L2, L3 = P.m2, P.m3, P.R1, P.R2, P.L2, P.L3
    _, _, _, sE, sW, sEW = _trig(q)
    qd = np.asarray(qd, dtype=float)
    dS, dE, dW = qd[..., 0], qd[..., 1], qd[..., 2]
    v = np.zeros(np.broadcast_shapes(np.shape(sE), np.shape(dS)) + (3, 3))
    v[..., 0, 0] = (2 * L3 * R1 * m3 * sEW + 2 * L2 * R1 * m2 * sE + 2 * R1 * R2 * m3 * sE) * dE - (
        2 * L3 * R1 * m3 * sEW + 2 * L3 * R2 * m3 * sW
    ) * dW
    v[..., 0, 1] = (-L3 * R1 * m3 * sEW - L2 * R1 * m2 * sE - R1 * R2 * m3 * sE) * dE
    v[..., 0, 2] = (-2 * L3 * R1 * m3 * sEW - 2 * L3 * R2 * m3 * sW) * dE + (
        -L3 * R1 * m3 * sEW - L3 * R2 * m3 * sW
    ) * dW
    v[..., 1, 0] = (L3 * R1 * m3 * sEW + L2 * R1 * m2 * sE + R1 * R2 * m3 * sE) * dS
    v[..., 1, 1] = -2 * L3 * R2 * m3 * sW * dW
    v[..., 1, 2] = -2 * L3 * R2 * m3 * sW * dS - L3 * R2 * m3 * sW * dW
    v[..., 2, 0] = (L3 * R1 * m3 * sEW + L3 * R2 * m3 * sW) * dS
    v[..., 2, 1] = 2 * L3 * R2 * m3 * sW * dS + L3 * R2 * m3 * sW * dE
    v[..., 2, 2] = 0.0
    return v


def lagrange_wrist_eq43(robot: Robot, q, qd, qdd) -> np.ndarray:
    """The Lagrange wrist torque τ_W of eq. (43) as printed, (...)."""
    P = _P(robot)
    I3, m3, R1, R2, L3 = P.I3, P.m3, P.R1, P.R2, P.L3
    cE, cW, cEW, sE, sW, sEW = _trig(q)
    qd = np.asarray(qd, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    dS, dE = qd[..., 0], qd[..., 1]
    aS, aE, aW = qdd[..., 0], qdd[..., 1], qdd[..., 2]
    return (
        (I3 + m3 * L3**2 + m3 * L3 * R2 * cW + m3 * L3 * R1 * cEW) * aS
        + (I3 + m3 * L3**2 + m3 * L3 * R2 * cW) * aE
        + (I3 + m3 * L3**2) * aW
        + (m3 * L3 * R1 * sEW + m3 * L3 * R2 * sW) * dS**2
        + m3 * L3 * R2 * sW * dE**2
        + 2 * m3 * L3 * R2 * sW * dS * dE
    )


# --------------------------------------------------------------------------------------------------------------
# Control law
# --------------------------------------------------------------------------------------------------------------


def control_law_eq46(robot: Robot, q, qd, tau, *, velocity_product: bool = False) -> np.ndarray:
    """u = θ̈ = M⁻¹(τ − V θ − G) of eq. (46) with the printed M and V and G = 0 (eq. 45), (..., 3).

    As printed V multiplies the joint angles θ; ``velocity_product=True`` uses θ̇ instead.
    """
    q = np.asarray(q, dtype=float)[..., :3]
    qd = np.asarray(qd, dtype=float)[..., :3]
    m = mass_matrix_eq19_27(robot, q)
    v = v_matrix_eq28_36(robot, q, qd)
    vec = qd if velocity_product else q
    rhs = np.asarray(tau, dtype=float)[..., :3] - np.einsum("...ij,...j->...i", v, vec)
    return np.linalg.solve(m, rhs[..., None])[..., 0]


def outer_loop_eq47(qdd_des, e, e_dot, lam):
    """u = θ̈_d + 2λ e + λ² ė of eq. (47) as printed (the gains on e and ė swapped)."""
    return np.asarray(qdd_des) + 2.0 * lam * np.asarray(e) + lam**2 * np.asarray(e_dot)


def error_poles_eq47(lam: float) -> np.ndarray:
    """Closed-loop error poles with eq. (47) and exact decoupling: ë + λ² ė + 2λ e = 0 (sorted by real part)."""
    return np.sort_complex(np.roots([1.0, lam**2, 2.0 * lam]))


def error_poles_eq48(lam: float) -> np.ndarray:
    """Poles the paper claims, eq. (48): ë + 2λ ė + λ² e = 0, a double pole at −λ."""
    return np.sort_complex(np.roots([1.0, 2.0 * lam, lam**2]))


# --------------------------------------------------------------------------------------------------------------
# The comparison the errata document quotes
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Erratum:
    """One comparison: a printed quantity against the derived one at the stated state."""

    eq: str
    quantity: str
    printed: float
    derived: float
    unit: str
    explained_by: str  # the convention under which the printed value is right on every sampled state, or "none"

    @property
    def error(self) -> float:
        return self.printed - self.derived

    @property
    def relative(self) -> float:
        return abs(self.error) / abs(self.derived) if abs(self.derived) > 1e-9 else float("inf")


def _mv(a, x):
    return np.einsum("...ij,...j->...i", a, x)


#: The conventions tried against every printed entry.  Each maps the paper's angles q_p (and rates) to the project's
#: q = A q_p + c (A = diag(a)); the derived model is then carried into the paper's coordinates:
#: M_p = A M A, C_p = A C A, τ_p = A τ, J_p = J A (x, y rows).
CONVENTIONS = {
    "standard": (np.array([1.0, 1.0, 1.0]), np.zeros(3)),
    # θE_p = θE + π, θW_p = θW − π: link 2's axis points from the wrist back to the elbow (R2, L2 negated)
    "backward link 2": (np.array([1.0, 1.0, 1.0]), -BACKWARD_LINK2_SHIFT),
    # θE_p = π − θE, θW_p = π − θW: interior (included) angles, measured the other way round
    "interior angles π − θ": (np.array([1.0, -1.0, -1.0]), np.array([0.0, np.pi, np.pi])),
}


def derived_in_convention(robot: Robot, q_p, qd_p, qdd_p, convention: str) -> dict:
    """The derived model (M, C, C q̇, τ, J) written in the paper's coordinates under ``convention``."""
    from .dynamics import bias_forces, coriolis_matrix, inverse_dynamics, mass_matrix
    from .kinematics import jacobian

    a, c = CONVENTIONS[convention]
    q, qd, qdd = a * q_p + c, a * qd_p, a * qdd_p
    aa = a[:, None] * a[None, :]
    return dict(
        M=aa * mass_matrix(robot, q),
        C=aa * coriolis_matrix(robot, q, qd),
        b=a * bias_forces(robot, q, qd),
        tau=a * inverse_dynamics(robot, q, qd, qdd),
        J=jacobian(robot, q) * a[None, :],
    )


def _quantities(robot: Robot, q, qd, qdd, lam: float):
    """name → (eq, printed, {convention: derived}, unit), vectorised over leading axes."""
    from .dynamics import mass_matrix

    ds = {name: derived_in_convention(robot, q, qd, qdd, name) for name in CONVENTIONS}
    d = ds["standard"]
    zero = np.zeros(q.shape[:-1])
    only = {name: zero for name in CONVENTIONS}
    out = {}

    def put(key, eq, printed, pick, unit):
        out[key] = (eq, printed, {name: pick(v) for name, v in ds.items()}, unit)

    j45, j7 = jacobian_eq4_5(robot, q), jacobian_eq7(robot, q)
    put("J12", "4", j45[..., 0, 1], lambda v: v["J"][..., 0, 1], "m")
    put("J13", "4", j45[..., 0, 2], lambda v: v["J"][..., 0, 2], "m")
    put("xdot", "4", _mv(j45, qd)[..., 0], lambda v: _mv(v["J"], qd)[..., 0], "m/s")
    put("J7", "7", np.abs(j7 - d["J"][..., :2, :]).max(axis=(-2, -1)), lambda v: zero, "m")
    mp = mass_matrix_eq19_27(robot, q)
    mp_plus = mass_matrix_eq19_27(robot, q, m21_sign=+1.0)
    for i, k in np.ndindex(3, 3):  # eqs. 19–27, row by row
        no = str(19 + 3 * i + k)
        put(f"M{i + 1}{k + 1}", no, mp[..., i, k], lambda v, i=i, k=k: v["M"][..., i, k], "kg·m²")
    put("M21+", "22", mp_plus[..., 1, 0], lambda v: v["M"][..., 1, 0], "kg·m²")
    out["M12-M21"] = ("19–27", mp[..., 0, 1] - mp[..., 1, 0], only, "kg·m²")
    put(
        "minEigSym",
        "19–27",
        np.linalg.eigvalsh(0.5 * (mp + np.swapaxes(mp, -1, -2)))[..., 0],
        lambda v: np.linalg.eigvalsh(v["M"])[..., 0],
        "kg·m²",
    )
    vp = v_matrix_eq28_36(robot, q, qd)
    for i, k in np.ndindex(3, 3):  # eqs. 28–36, row by row
        no = str(28 + 3 * i + k)
        put(f"V{i + 1}{k + 1}", no, vp[..., i, k], lambda v, i=i, k=k: v["C"][..., i, k], "kg·m²/s")
    vq = _mv(vp, qd)
    for i in range(3):
        put(f"Vqd{i + 1}", "28–36", vq[..., i], lambda v, i=i: v["b"][..., i], "N·m")
    # Ṁ − 2V skew-symmetric?  Ṁ by a central difference of the derived M along q̇ (V is meant for the derived M).
    h = 1e-6
    mdot = (mass_matrix(robot, q + h * qd) - mass_matrix(robot, q - h * qd)) / (2 * h)
    out["skewV"] = (
        "28–36",
        np.abs(0.5 * (mdot - 2 * vp + np.swapaxes(mdot - 2 * vp, -1, -2))).max(axis=(-2, -1)),
        only,
        "kg·m²/s",
    )
    ne = newton_euler_eq14_16(robot, q, qd, qdd)
    nef = newton_euler_eq14_16(robot, q, qd, qdd, fix_typos=True)
    for i, (no, name) in enumerate((("14", "n_S"), ("15", "n_E"), ("16", "n_W"))):
        put(name, no, ne[..., i], lambda v, i=i: v["tau"][..., i], "N·m")
    put("n_W fixed", "16", nef[..., 2], lambda v: v["tau"][..., 2], "N·m")
    tw = lagrange_wrist_eq43(robot, q, qd, qdd)
    put("tau_W", "43", tw, lambda v: v["tau"][..., 2], "N·m")
    out["eq44"] = ("44", ne[..., 2] - tw, only, "N·m")
    tau = d["tau"]
    u_theta = np.linalg.solve(d["M"], (tau - _mv(d["C"], q))[..., None])[..., 0]
    u46 = control_law_eq46(robot, q, qd, tau, velocity_product=True)
    for i in range(3):
        out[f"u46theta{i + 1}"] = ("46", u_theta[..., i], {n: qdd[..., i] for n in CONVENTIONS}, "rad/s²")
    for i in range(3):
        out[f"u46printed{i + 1}"] = ("46", u46[..., i], {n: qdd[..., i] for n in CONVENTIONS}, "rad/s²")
    p47, p48 = error_poles_eq47(lam), error_poles_eq48(lam)
    out["pole slow"] = ("47", zero + p47[-1].real, {n: zero + p48[-1].real for n in CONVENTIONS}, "1/s")
    out["pole fast"] = ("47", zero + p47[0].real, {n: zero + p48[0].real for n in CONVENTIONS}, "1/s")
    return out


_LABELS = {
    "J12": "J[1,2] (cos for sin)",
    "J13": "J[1,3] (cos for sin)",
    "xdot": "ẋ_T = J[1,:]·θ̇",
    "J7": "max |J₇ − J| with the column separator restored",
    "M21+": "M21 read as '+ m3(…)'",
    "M12-M21": "M12 − M21 (asymmetry)",
    "minEigSym": "smallest eigenvalue of sym(M)",
    "Vqd1": "(V θ̇)₁ vs (C θ̇)₁",
    "Vqd2": "(V θ̇)₂ vs (C θ̇)₂",
    "Vqd3": "(V θ̇)₃ vs (C θ̇)₃",
    "skewV": "max |sym(Ṁ − 2V)| (0 if skew)",
    "n_W fixed": "n_W with its two typos fixed",
    "tau_W": "τ_W",
    "eq44": "n_W (16) − τ_W (43)",
    "u46theta1": "u₁, V·θ (derived M, C)",
    "u46theta2": "u₂, V·θ (derived M, C)",
    "u46theta3": "u₃, V·θ (derived M, C)",
    "u46printed1": "u₁, V·θ̇ (printed M, V)",
    "u46printed2": "u₂, V·θ̇ (printed M, V)",
    "u46printed3": "u₃, V·θ̇ (printed M, V)",
    "pole slow": "slow error pole, λ = 20/s",
    "pole fast": "fast error pole, λ = 20/s",
}


def _sample_states(n: int = 256, seed: int = 20190409):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-np.pi, np.pi, (n, 3)), rng.uniform(-3.0, 3.0, (n, 3)), rng.uniform(-10.0, 10.0, (n, 3)))


def errata_table(robot: Robot | None = None, q=TYPICAL_Q, qd=TYPICAL_QD, qdd=TYPICAL_QDD, *, lam: float = 20.0):
    """Every printed-versus-derived comparison quoted in ``docs/errata.md``, as a list of :class:`Erratum`.

    Values are at (q, q̇, q̈) against the derived model in the project's convention; ``explained_by`` lists the
    entries of :data:`CONVENTIONS` under which the printed expression equals the derived one on 256 seeded random
    states (or "none").
    """
    from .presets import paper_robot

    robot = paper_robot(drives=False) if robot is None else robot
    q, qd, qdd = (np.asarray(a, dtype=float)[..., :3] for a in (q, qd, qdd))
    at = _quantities(robot, q, qd, qdd, lam)
    on = _quantities(robot, *_sample_states(), lam)
    rows = []
    never = ("M12-M21", "eq44", "skewV", "minEigSym", "pole slow", "pole fast")
    for key, (eq, printed, derived, unit) in at.items():
        _, p_s, d_s, _ = on[key]
        right = []
        if key == "J7":
            right = ["standard"] if np.all(p_s <= 1e-12) else []
        elif key not in never and not key.startswith("u46"):
            right = [name for name, v in d_s.items() if np.all(np.abs(p_s - v) <= 1e-9 * np.maximum(1.0, np.abs(v)))]
        expl = ", ".join(right) if right else "none"
        label = _LABELS.get(key, key)
        if key.startswith("V") and len(key) == 3:
            label = f"{key} vs Christoffel C{key[1:]}"
        rows.append(Erratum(eq, label, float(printed), float(derived["standard"]), unit, expl))
    return rows


def indefinite_fraction(robot: Robot | None = None, n: int = 100_000, seed: int = 20190409) -> tuple[float, float]:
    """(fraction of n seeded random poses where sym(M) of eqs. 19–27 is not positive definite, lowest eigenvalue)."""
    from .presets import paper_robot

    robot = paper_robot(drives=False) if robot is None else robot
    q = _sample_states(n, seed)[0]
    m = mass_matrix_eq19_27(robot, q)
    ev = np.linalg.eigvalsh(0.5 * (m + np.swapaxes(m, -1, -2)))[:, 0]
    return float(np.mean(ev <= 0.0)), float(ev.min())


def format_table(rows) -> str:
    """Markdown table of :func:`errata_table` rows."""
    out = ["| eq. | quantity | printed | derived | error | rel. | right under |", "|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        rel = "—" if not np.isfinite(r.relative) else f"{100 * r.relative:.1f} %"
        out.append(
            f"| {r.eq} | {r.quantity} | {r.printed:.6g} | {r.derived:.6g} | {r.error:+.4g} {r.unit} | "
            f"{rel} | {r.explained_by} |"
        )
    return "\n".join(out)
