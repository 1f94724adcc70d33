"""Symbolic Lagrange derivation of the SCARA dynamics (sympy).

The kinetic energy is written body by body from centroid velocities and absolute angular rates (the payload as a
body of its own on the blade), the potential energy from the height of the lifted mass; then

    M = ∂²T/∂q̇²,   C_kj = Σ_i Γ_kij q̇_i,   G = ∂V/∂q,

and Lagrange's equation d/dt(∂L/∂q̇) − ∂L/∂q = τ is formed directly as a fourth, independent check.  Nothing here
uses the closed form of :mod:`scaralab.model.kernels`; the numeric functions it lambdifies check that closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .records import Robot

__all__ = ["LagrangeModel", "derive", "symbols_for"]


@dataclass(frozen=True)
class LagrangeModel:
    """Result of :func:`derive`: symbolic M, C, G, τ and the symbols they use."""

    q: tuple[sp.Symbol, ...]
    qd: tuple[sp.Symbol, ...]
    qdd: tuple[sp.Symbol, ...]
    params: tuple[sp.Symbol, ...]
    kinetic: sp.Expr
    potential: sp.Expr
    M: sp.Matrix
    C: sp.Matrix
    G: sp.Matrix
    tau: sp.Matrix  # from Lagrange's equation directly

    def numeric(self):
        """NumPy functions ``f(param_values, q, qd[, qdd])`` returning flat lists of the entries of M, C, G, τ."""
        args = (self.params, self.q, self.qd, self.qdd)
        f_m = sp.lambdify(args[:2], list(self.M), "numpy")
        f_c = sp.lambdify(args[:3], list(self.C), "numpy")
        f_g = sp.lambdify(args[:2], list(self.G), "numpy")
        f_t = sp.lambdify(args, list(self.tau), "numpy")
        return f_m, f_c, f_g, f_t


def symbols_for():
    """The parameter symbols in the order :func:`param_values` returns their values."""
    names = "R1 R2 R3 L1 L2 L3 I1 I2 I3 m1 m2 m3 m_p d_p I_p m_c g"
    return sp.symbols(names, real=True)


def param_values(robot: Robot) -> tuple[float, ...]:
    """Values for :func:`symbols_for` from a robot record.

    Rotor inertias join their links' inertias (a direct-drive rotor turns with its link, centred on the joint axis,
    so it adds to the centroidal inertia only); carriage mass = Z moving mass − arm masses + Z forcer mass.
    """
    s, e, w = robot.links.as_tuple()
    arm = s.mass + e.mass + w.mass
    p = robot.payload
    j1, j2, j3, jz = robot.rotor_inertias()
    return (
        s.length,
        e.length,
        w.length,
        s.com,
        e.com,
        w.com,
        s.inertia + j1,
        e.inertia + j2,
        w.inertia + j3,
        s.mass,
        e.mass,
        w.mass,
        p.mass,
        p.offset,
        p.inertia,
        robot.z_axis.moving_mass - arm + jz,
        robot.gravity,
    )


def derive(*, simplify: bool = False) -> LagrangeModel:
    """Derive the equations of motion symbolically (a few seconds; ``simplify`` writes M in cos(q_E), cos(q_W) and
    cos(q_E + q_W), as ``scaralab derive`` prints it)."""
    R1, R2, R3, L1, L2, L3, I1, I2, I3, m1, m2, m3, mp, dp, Ip, mc, g = params = symbols_for()
    t = sp.Symbol("t", real=True)
    names = ("theta_S", "theta_E", "theta_W", "z")
    funcs = [sp.Function(nm, real=True)(t) for nm in names]
    a1 = funcs[0]
    a12 = funcs[0] + funcs[1]
    a123 = a12 + funcs[2]

    def pt(*terms):
        return sp.Matrix([sum(r * sp.cos(a) for r, a in terms), sum(r * sp.sin(a) for r, a in terms)])

    bodies = [  # (mass, centroidal inertia, centroid xy, absolute angle)
        (m1, I1, pt((L1, a1)), a1),
        (m2, I2, pt((R1, a1), (L2, a12)), a12),
        (m3, I3, pt((R1, a1), (R2, a12), (L3, a123)), a123),
        (mp, Ip, pt((R1, a1), (R2, a12), (dp, a123)), a123),
    ]
    zf = funcs[3]
    total_mass = m1 + m2 + m3 + mp + mc
    kin = sp.Rational(1, 2) * total_mass * sp.diff(zf, t) ** 2
    for mass, inertia, c, ang in bodies:
        v = c.diff(t)
        kin += sp.Rational(1, 2) * mass * (v[0] ** 2 + v[1] ** 2) + sp.Rational(1, 2) * inertia * sp.diff(ang, t) ** 2
    pot = total_mass * g * zf

    q = sp.symbols("q_S q_E q_W z", real=True)
    qd = sp.symbols("qd_S qd_E qd_W zd", real=True)
    qdd = sp.symbols("qdd_S qdd_E qdd_W zdd", real=True)
    d1 = {sp.diff(f, t): s for f, s in zip(funcs, qd)}
    d2 = {sp.diff(f, t, 2): s for f, s in zip(funcs, qdd)}
    d0 = dict(zip(funcs, q))

    def to_sym(expr):
        return expr.subs(d2).subs(d1).subs(d0)

    lag = kin - pot
    tau = []
    for f in funcs:
        dl_dqd = sp.diff(lag, sp.diff(f, t))
        eq = sp.diff(dl_dqd, t) - sp.diff(lag, f)
        tau.append(sp.expand(to_sym(eq)))
    kin_s = sp.expand(to_sym(kin))
    pot_s = to_sym(pot)
    n = 4
    M = sp.Matrix(n, n, lambda i, j: sp.expand(sp.diff(kin_s, qd[i], qd[j])))
    if simplify:
        from sympy.simplify.fu import TR5, TR10i

        # sin·sin + cos·cos → cos of the sum (TR10i), then sin² → 1 − cos² (TR5): on this model exactly what
        # sp.trigsimp gives (the same 16 expressions, compared when this was written), in 0.5 s instead of 15 s
        trig = [sp.cos(q[1]), sp.cos(q[2]), sp.cos(q[1] + q[2])]
        M = M.applyfunc(lambda e: sp.collect(sp.expand(TR5(TR10i(e))), trig))
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sp.expand(
                sum(
                    sp.Rational(1, 2)
                    * (sp.diff(M[k, j], q[i]) + sp.diff(M[k, i], q[j]) - sp.diff(M[i, j], q[k]))
                    * qd[i]
                    for i in range(n)
                )
            )
    G = sp.Matrix([sp.diff(pot_s, qi) for qi in q])
    return LagrangeModel(q, qd, qdd, params, kin_s, pot_s, M, C, G, sp.Matrix(tau))


def evaluate(model: LagrangeModel, robot: Robot, q, qd, qdd):
    """(M, C, G, τ) of ``model`` for one robot at states (..., 4); arrays broadcast over batch axes."""
    f_m, f_c, f_g, f_t = model.numeric()
    pv = param_values(robot)
    q, qd, qdd = (np.asarray(a, float) for a in (q, qd, qdd))
    batch = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1], qdd.shape[:-1])
    q, qd, qdd = (np.broadcast_to(a, batch + (4,)) for a in (q, qd, qdd))
    qa, qda, qdda = [tuple(a[..., i] for i in range(4)) for a in (q, qd, qdd)]

    def arr(fn, *a):
        flat = [np.broadcast_to(np.asarray(x, float), batch) for x in fn(pv, *a)]
        return np.stack(flat, -1)

    M = arr(f_m, qa).reshape(batch + (4, 4))
    C = arr(f_c, qa, qda).reshape(batch + (4, 4))
    G = arr(f_g, qa)
    T = arr(f_t, qa, qda, qdda)
    return M, C, G, T
