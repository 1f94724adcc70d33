"""Compiled controller kernels with explicit state (one servo sample or one current-loop sample at a time).

These are the runtime control laws. They are called by the simulator's compiled loop and by
:class:`scaralab.control.servo.ServoController`, through which outside code (another plant, e.g. MuJoCo) drives the
same controller one tick at a time.  All arrays are caller-owned; nothing allocates.
"""

from __future__ import annotations

import numba as nb

from ..model.kernels import inverse_dynamics_scalars
from .layout import (
    C_ACC_ALPHA,
    C_ANTI_WINDUP,
    C_DT_CURRENT,
    C_DT_SERVO,
    C_IDEAL_CURRENT,
    C_KIND,
    C_VEL_ALPHA,
    C_VEL_MEASURED,
    G_AFF,
    G_CTD,
    G_CTI,
    G_CTP,
    G_EMFF,
    G_IMAX,
    G_KCI,
    G_KCP,
    G_KE,
    G_KPD,
    G_KPI,
    G_KPP,
    G_KT,
    G_KVI,
    G_KVP,
    G_OUTER_N,
    G_SS_A,
    G_SS_B,
    G_SS_C,
    G_SS_D,
    G_TF,
    G_VFF,
    G_VMAX,
    G_WMAX,
    OUTER_MAX_ORDER,
    S_ACCF,
    S_DF,
    S_EPREV,
    S_IC,
    S_ICMD,
    S_INIT,
    S_IP,
    S_IV,
    S_OUTER,
    S_QPREV,
    S_TAUFF,
    S_WEST,
    ControllerKind,
)

__all__ = ["servo_step", "current_step", "clamp"]

_jit = nb.njit(cache=True, nogil=True)
# the two loop steps are inlined into the simulator's compiled loop (saves a call with a dozen arrays per tick)
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")

KIND_INDEPENDENT = int(ControllerKind.INDEPENDENT)
KIND_FEEDFORWARD = int(ControllerKind.DECOUPLED_FEEDFORWARD)
KIND_COMPUTED_TORQUE = int(ControllerKind.COMPUTED_TORQUE)


@_jit
def clamp(x, lim):
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@_jit
def _saturated_against(u_unsat, lim, err, aw):
    """With anti-windup ``aw``: the output saturates and integrating ``err`` would drive it further in."""
    return aw and ((u_unsat > lim and err >= 0.0) or (u_unsat < -lim and err <= 0.0))


@_jit
def _pi_antiwindup(u_unsat, lim, integ, err, dt, aw):
    """Saturate ``u_unsat`` to ±lim; integrate ``err`` unless (with ``aw``) that would drive the output further into
    saturation (conditional integration).  Returns (saturated output, new integral)."""
    u = clamp(u_unsat, lim)
    if not _saturated_against(u_unsat, lim, err, aw):
        integ = integ + err * dt
    return u, integ


@_jit_inline
def servo_step(cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
    """One servo sample (position + speed loops, or computed torque) for all four axes.

    The reference of this sample is row ``n`` of ``ref_q``, ``ref_qd``, ``ref_qdd`` (each (N, 4); indexing them
    directly creates no array per sample). Updates ``state`` in place, including the current command
    ``state[:, S_ICMD]`` [A]. ``qd_meas`` is a measured joint velocity, read only with cfg[C_VEL_MEASURED] = 1
    (an ideal velocity sensor); otherwise the velocity is estimated from the encoder positions.
    ``nominal`` is the controller's own (nominal) packed robot; ``work`` is (N_WORK, 4) scratch.

    Computed torque's outer loop is, per axis, either the PD/PID gains or a discrete state-space block of order
    n = gains[j, G_OUTER_N] driven by u = (e, ė): v = C x + D u, x⁺ = A x + B u. With anti-windup on, the block's
    state (like the PID's integral) does not advance while the current command saturates in the direction the
    error pushes.
    """
    # work rows: 0 = outer-loop acceleration, 1 = velocity for the nominal model, 2 = model torque. They are indexed
    # as work[row, j], not through row views: a view is a new array with reference counting, and three of them per
    # sample once cost a fifth of the computed-torque loop (benchmarks/bench_sim.py, ct_ideal)
    kind = int(cfg[C_KIND])
    aw = cfg[C_ANTI_WINDUP] != 0.0
    dt = cfg[C_DT_SERVO]
    av = cfg[C_VEL_ALPHA]
    aa = cfg[C_ACC_ALPHA]
    measured = cfg[C_VEL_MEASURED] != 0.0
    # sensing: velocity estimate from encoder positions (or the measured velocity), low-passed reference acceleration
    for j in range(4):
        if state[j, S_INIT] == 0.0:
            state[j, S_QPREV] = q_meas[j]
            state[j, S_WEST] = qd_meas[j] if measured else 0.0
            state[j, S_ACCF] = ref_qdd[n, j]
            state[j, S_EPREV] = ref_q[n, j] - q_meas[j]
            state[j, S_INIT] = 1.0
        if measured:
            state[j, S_WEST] = qd_meas[j]
        else:
            raw = (q_meas[j] - state[j, S_QPREV]) / dt
            state[j, S_WEST] += av * (raw - state[j, S_WEST])
        state[j, S_QPREV] = q_meas[j]
        state[j, S_ACCF] += aa * (ref_qdd[n, j] - state[j, S_ACCF])

    if kind == KIND_COMPUTED_TORQUE:
        for j in range(4):
            e = ref_q[n, j] - q_meas[j]
            ed = ref_qd[n, j] - state[j, S_WEST]
            order = int(gains[j, G_OUTER_N])
            if order == 0:
                v = gains[j, G_CTP] * e + gains[j, G_CTD] * ed + gains[j, G_CTI] * state[j, S_IP]
            else:
                v = _outer_output(gains, state, j, order, e, ed)
            work[0, j] = state[j, S_ACCF] + v
            work[1, j] = state[j, S_WEST]  # estimated velocity used by the nominal model
        work[2, 0], work[2, 1], work[2, 2], work[2, 3] = inverse_dynamics_scalars(
            nominal,
            q_meas[1],
            q_meas[2],
            work[1, 0],
            work[1, 1],
            work[1, 2],
            work[0, 0],
            work[0, 1],
            work[0, 2],
            work[0, 3],
        )
        for j in range(4):
            e = ref_q[n, j] - q_meas[j]
            i_unsat = work[2, j] / gains[j, G_KT]
            state[j, S_TAUFF] = work[2, j]
            # the integral (used from the next sample on) stops while the current saturates in its direction
            state[j, S_ICMD], state[j, S_IP] = _pi_antiwindup(i_unsat, gains[j, G_IMAX], state[j, S_IP], e, dt, aw)
            order = int(gains[j, G_OUTER_N])
            if order > 0 and not _saturated_against(i_unsat, gains[j, G_IMAX], e, aw):
                # the state-space block advances exactly when the integral does (conditional integration)
                _outer_advance(gains, state, work, j, order, e, ref_qd[n, j] - state[j, S_WEST])
        return

    if kind == KIND_FEEDFORWARD:
        for j in range(4):
            work[0, j] = state[j, S_ACCF]
        work[2, 0], work[2, 1], work[2, 2], work[2, 3] = inverse_dynamics_scalars(
            nominal,
            ref_q[n, 1],
            ref_q[n, 2],
            ref_qd[n, 0],
            ref_qd[n, 1],
            ref_qd[n, 2],
            work[0, 0],
            work[0, 1],
            work[0, 2],
            work[0, 3],
        )
    else:
        for j in range(4):
            work[2, j] = 0.0

    for j in range(4):
        e = ref_q[n, j] - q_meas[j]
        tf = gains[j, G_TF]
        state[j, S_DF] = (tf * state[j, S_DF] + gains[j, G_KPD] * (e - state[j, S_EPREV])) / (tf + dt)
        state[j, S_EPREV] = e
        w_unsat = (
            gains[j, G_KPP] * e + gains[j, G_KPI] * state[j, S_IP] + state[j, S_DF] + gains[j, G_VFF] * ref_qd[n, j]
        )
        w_cmd, state[j, S_IP] = _pi_antiwindup(w_unsat, gains[j, G_WMAX], state[j, S_IP], e, dt, aw)
        ev = w_cmd - state[j, S_WEST]
        i_ff = work[2, j] / gains[j, G_KT] + gains[j, G_AFF] * state[j, S_ACCF]
        i_unsat = gains[j, G_KVP] * ev + gains[j, G_KVI] * state[j, S_IV] + i_ff
        i_cmd, state[j, S_IV] = _pi_antiwindup(i_unsat, gains[j, G_IMAX], state[j, S_IV], ev, dt, aw)
        state[j, S_TAUFF] = work[2, j]
        state[j, S_ICMD] = i_cmd


@_jit
def _outer_output(gains, state, j, order, e, ed):
    """v = C x + D (e, ė) of axis j's state-space outer loop."""
    v = gains[j, G_SS_D] * e + gains[j, G_SS_D + 1] * ed
    for i in range(order):
        v += gains[j, G_SS_C + i] * state[j, S_OUTER + i]
    return v


@_jit
def _outer_advance(gains, state, work, j, order, e, ed):
    """x ← A x + B (e, ė) for axis j's state-space outer loop (the new state is built in rows 3… of ``work``)."""
    for i in range(order):
        acc = gains[j, G_SS_B + 2 * i] * e + gains[j, G_SS_B + 2 * i + 1] * ed
        row = G_SS_A + i * OUTER_MAX_ORDER
        for k in range(order):
            acc += gains[j, row + k] * state[j, S_OUTER + k]
        work[3 + i // 4, i % 4] = acc
    for i in range(order):
        state[j, S_OUTER + i] = work[3 + i // 4, i % 4]


@_jit_inline
def current_step(cfg, gains, state, i_cmd, i_meas, v_out):
    """One current-loop sample for all axes: PI on the current error → voltage command ``v_out`` [V].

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
        v_out[j], state[j, S_IC] = _pi_antiwindup(
            u_unsat, gains[j, G_VMAX], state[j, S_IC], err, dt, cfg[C_ANTI_WINDUP] != 0.0
        )
