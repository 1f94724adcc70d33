"""Shared compiled blocks of the control laws: saturation, PI with anti-windup, filtered derivative, first-order
low-pass, discrete state space, the sensing every law starts with, and the drive's current loop.

Each is written once here and used by every law (:mod:`scaralab.control.laws`). They are scalar functions on
caller-owned arrays (nothing allocates), compiled by numba and cached on disk; a law's step runs them in the
simulator's compiled loop, and their ``py_func`` forms run in the interpreted reference path.
"""

from __future__ import annotations

import math

import numba as nb

from .layout import (
    C_ACC_ALPHA,
    C_ANTI_WINDUP,
    C_DT_CURRENT,
    C_DT_SERVO,
    C_IDEAL_CURRENT,
    C_VEL_ALPHA,
    C_VEL_MEASURED,
    G_EMFF,
    G_KCI,
    G_KCP,
    G_KE,
    G_VMAX,
    S_ACCF,
    S_IC,
    S_INIT,
    S_QPREV,
    S_WEST,
)

__all__ = [
    "clamp",
    "saturated_against",
    "pi_antiwindup",
    "filtered_derivative",
    "low_pass",
    "low_pass_alpha",
    "statespace_output",
    "statespace_advance",
    "sense",
    "current_step",
]

_jit = nb.njit(cache=True, nogil=True)
# the per-sample blocks are inlined at the numba IR level into their callers (a law's step, the simulator's loop):
# an array argument across a compiled call costs reference counting, which once was a fifth of the loop's time
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")


@_jit
def clamp(x, lim):
    """x saturated to ±lim."""
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@_jit
def saturated_against(u_unsat, lim, err, aw):
    """With anti-windup ``aw``: the output saturates and integrating ``err`` would drive it further in."""
    return aw and ((u_unsat > lim and err >= 0.0) or (u_unsat < -lim and err <= 0.0))


@_jit
def pi_antiwindup(u_unsat, lim, integ, err, dt, aw):
    """Saturate ``u_unsat`` to ±lim; integrate ``err`` unless (with ``aw``) that would drive the output further into
    saturation (conditional integration). Returns (saturated output, new integral)."""
    u = clamp(u_unsat, lim)
    if not saturated_against(u_unsat, lim, err, aw):
        integ = integ + err * dt
    return u, integ


@_jit
def filtered_derivative(df, e, e_prev, kd, tf, dt):
    """The D term Kd·s/(T_f s + 1) of ``e`` by backward Euler: the new filtered derivative."""
    return (tf * df + kd * (e - e_prev)) / (tf + dt)


@_jit
def low_pass(y, x, alpha):
    """One step of the first-order low-pass y ← y + α (x − y)."""
    return y + alpha * (x - y)


def low_pass_alpha(cutoff_hz: float | None, dt: float) -> float:
    """Coefficient α of :func:`low_pass` for a cut-off [Hz] at sample time ``dt`` (exact step-invariant
    discretisation, α = 1 − exp(−2π f_c dt)); None: no filter (α = 1)."""
    if cutoff_hz is None:
        return 1.0
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)


@_jit
def statespace_output(gains, state, j, order, g_c, g_d, s_x, u0, u1):
    """y = C x + D (u0, u1) of axis j's discrete state-space block: C at gains[j, g_c:], D at gains[j, g_d:],
    x at state[j, s_x:]."""
    y = gains[j, g_d] * u0 + gains[j, g_d + 1] * u1
    for i in range(order):
        y += gains[j, g_c + i] * state[j, s_x + i]
    return y


@_jit
def statespace_advance(gains, state, work, j, order, g_a, g_b, s_x, max_order, u0, u1):
    """x ← A x + B (u0, u1) of axis j's block (A row-major at gains[j, g_a:] with row stride ``max_order``, B at
    gains[j, g_b:] as (e, ė) pairs); the new state is built in rows 3… of ``work``."""
    for i in range(order):
        acc = gains[j, g_b + 2 * i] * u0 + gains[j, g_b + 2 * i + 1] * u1
        row = g_a + i * max_order
        for k in range(order):
            acc += gains[j, row + k] * state[j, s_x + k]
        work[3 + i // 4, i % 4] = acc
    for i in range(order):
        state[j, s_x + i] = work[3 + i // 4, i % 4]


@_jit_inline
def sense(cfg, state, q_meas, qd_meas, ref_q, ref_qdd, n, s_eprev):
    """The sensing every law starts a servo sample with, for all four axes: the velocity estimate (first-order
    low-pass of the encoder backward difference, or the measured velocity with cfg[C_VEL_MEASURED] = 1) and the
    low-passed reference acceleration. On the first sample the memories start from the measurement (no jump);
    ``s_eprev`` is the law's previous-position-error slot, started at the first error (negative: none)."""
    dt = cfg[C_DT_SERVO]
    av = cfg[C_VEL_ALPHA]
    aa = cfg[C_ACC_ALPHA]
    measured = cfg[C_VEL_MEASURED] != 0.0
    for j in range(4):
        if state[j, S_INIT] == 0.0:
            state[j, S_QPREV] = q_meas[j]
            state[j, S_WEST] = qd_meas[j] if measured else 0.0
            state[j, S_ACCF] = ref_qdd[n, j]
            if s_eprev >= 0:
                state[j, s_eprev] = ref_q[n, j] - q_meas[j]
            state[j, S_INIT] = 1.0
        if measured:
            state[j, S_WEST] = qd_meas[j]
        else:
            raw = (q_meas[j] - state[j, S_QPREV]) / dt
            state[j, S_WEST] += av * (raw - state[j, S_WEST])
        state[j, S_QPREV] = q_meas[j]
        state[j, S_ACCF] += aa * (ref_qdd[n, j] - state[j, S_ACCF])


@_jit_inline
def current_step(cfg, gains, state, i_cmd, i_meas, v_out):
    """One current-loop sample for all axes (the drive's, whatever the servo law): PI on the current error plus the
    back-EMF feedforward K_e·ω̂ → voltage command ``v_out`` [V], saturated to the bus with anti-windup.

    With an ideal current loop (cfg[C_IDEAL_CURRENT] = 1) the voltage is not used and set to zero.
    """
    if cfg[C_IDEAL_CURRENT] != 0.0:
        for j in range(4):
            v_out[j] = 0.0
        return
    dt = cfg[C_DT_CURRENT]
    for j in range(4):
        err = i_cmd[j] - i_meas[j]
        u_unsat = (
            gains[j, G_KCP] * err
            + gains[j, G_KCI] * state[j, S_IC]
            + gains[j, G_EMFF] * gains[j, G_KE] * state[j, S_WEST]
        )
        v_out[j], state[j, S_IC] = pi_antiwindup(
            u_unsat, gains[j, G_VMAX], state[j, S_IC], err, dt, cfg[C_ANTI_WINDUP] != 0.0
        )
