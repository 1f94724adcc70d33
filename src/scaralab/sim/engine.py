"""The multi-rate simulation loop: discrete controllers on an integer tick grid, continuous plant between ticks.

Time is never accumulated: tick k happens at t_k = k·h exactly (h = one current-loop period); the servo loop runs on
ticks k ≡ 0 (mod r), r = ``current_loop_ratio``; the plant is integrated from t_k to t_{k+1} by ``substeps`` fixed
RK4 steps with the controller outputs and the disturbance held (zero-order hold).

Order of events inside tick k:

1. servo tick only (k mod r = 0), sample n = k / r:
   a. the encoders sample the true position q(t_k) (quantised: floor(q/quantum)·quantum);
   b. the servo loop (position + speed PID/PI, or computed torque) reads the reference at t_k and computes a new
      current command, which enters the computation-delay line; the command that leaves the line (computed
      ``delay`` samples earlier; with ``delay`` = 0, the new one) becomes the active command;
   c. signals of sample n are recorded (reference, true and measured state, commands);
2. the current loop samples the winding current i(t_k) and computes the voltage command (skipped with an ideal
   current loop, where the motor torque is K_t times the active current command);
3. the plant (mechanics + motor electrics + friction + disturbance) is integrated to t_{k+1};
4. at the end of each servo period (after its last tick): divergence check — a non-finite state, or a joint
   speed beyond ``runaway`` times its velocity limit, stops the run and reports the time, the axis and the value.

:func:`run_loop` is compiled by numba (cached on disk) in two variants, one per current-loop model
(:func:`compiled_loop`); ``run_loop.py_func`` is the same source run by the Python interpreter — the reference path.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.kernels import current_step, servo_step
from ..control.layout import (G_KT, PL_FC, PL_FS, PL_FV, PL_KE, PL_KT, PL_L, PL_QUANT, PL_R, PL_VS, PL_VSM, S_ICMD,
                              S_TAUFF, S_WEST)
from ..model.kernels import forward_dynamics_scalars

__all__ = ["run_loop", "compiled_loop", "plant_rhs_for", "STATUS_OK", "STATUS_NONFINITE", "STATUS_RUNAWAY", "N_X"]

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_RUNAWAY = 2

#: plant state: q (4), q̇ (4), winding currents (4)
N_X = 12

# recorded channels at servo rate: rec[n, CH_*, axis]
CH_Q = 0
CH_QD = 1
CH_QM = 2
CH_WEST = 3
CH_ICMD = 4
CH_TAU = 5
CH_I = 6
CH_V = 7
CH_TAUFF = 8
CH_DIST = 9
N_CH = 10

_jit = nb.njit(cache=True, nogil=True)
# the plant kernels are inlined into the loop at the numba IR level: as separate compiled functions, each call passed
# a dozen arrays (with reference counting) and cost more than the dynamics it evaluates
_jit_inline = nb.njit(cache=True, nogil=True, inline="always")


@_jit_inline
def _torque_ideal_current(plant, j, x, i_cmd, dist):
    """Axis j: motor torque K_t·i_cmd (the current follows its command) + disturbance − viscous friction."""
    return plant[j, PL_KT] * i_cmd[j] + dist[j] - plant[j, PL_FV] * x[4 + j]


@_jit_inline
def _torque_simulated_current(plant, j, x, v, dist, dx):
    """Axis j: winding L di/dt = v − R i − K_e q̇ (written to dx); returns K_t·i + disturbance − viscous friction."""
    w = x[4 + j]
    cur = x[8 + j]
    dx[8 + j] = (v[j] - plant[j, PL_R] * cur - plant[j, PL_KE] * w) / plant[j, PL_L]
    return plant[j, PL_KT] * cur + dist[j] - plant[j, PL_FV] * w


@_jit_inline
def _coulomb_stribeck(plant, j, w):
    """(F_c + F_s·exp(−(q̇/v_s)²))·tanh(q̇/v_smooth) of axis j.

    tanh is exactly ±1 in double precision beyond |u| = 19.1 and exp(−z) exactly 0 beyond z = 745.2: those
    branches skip the transcendental calls without changing a bit of the result.
    """
    u = w / plant[j, PL_VSM]
    if u > 19.5:
        t = 1.0
    elif u < -19.5:
        t = -1.0
    else:
        t = math.tanh(u)
    z = (w / plant[j, PL_VS]) ** 2
    e = 0.0 if z > 745.2 else math.exp(-z)
    return (plant[j, PL_FC] + plant[j, PL_FS] * e) * t


@_jit_inline
def _mechanics(p, x, t0, t1, t2, t3, dx):
    """Rigid-body part: d(q)/dt = q̇, d(q̇)/dt = forward dynamics of the true robot under joint torques t0..t3."""
    a0, a1, a2, a3 = forward_dynamics_scalars(p, x[1], x[2], x[4], x[5], x[6], t0, t1, t2, t3)
    dx[0] = x[4]
    dx[1] = x[5]
    dx[2] = x[6]
    dx[3] = x[7]
    dx[4] = a0
    dx[5] = a1
    dx[6] = a2
    dx[7] = a3


# dx/dt of the plant (12 states: q, q̇, winding currents), one function per current-loop and friction model, so that
# no model flag is tested inside the innermost evaluation (a branch there costs about 40 % of the loop's time).
# With an ideal current loop the winding states are not integrated (their derivatives are never written).
# Measured on the 2-core development machine: the two ideal-current variants run faster as separate compiled
# functions, the two simulated-current ones (friction with transcendental terms) faster inlined into the loop.
@_jit
def plant_rhs_ideal(p, plant, x, i_cmd, v, dist, dx):
    _mechanics(p, x, _torque_ideal_current(plant, 0, x, i_cmd, dist), _torque_ideal_current(plant, 1, x, i_cmd, dist),
               _torque_ideal_current(plant, 2, x, i_cmd, dist), _torque_ideal_current(plant, 3, x, i_cmd, dist), dx)


@_jit
def plant_rhs_ideal_friction(p, plant, x, i_cmd, v, dist, dx):
    t0 = _torque_ideal_current(plant, 0, x, i_cmd, dist) - _coulomb_stribeck(plant, 0, x[4])
    t1 = _torque_ideal_current(plant, 1, x, i_cmd, dist) - _coulomb_stribeck(plant, 1, x[5])
    t2 = _torque_ideal_current(plant, 2, x, i_cmd, dist) - _coulomb_stribeck(plant, 2, x[6])
    t3 = _torque_ideal_current(plant, 3, x, i_cmd, dist) - _coulomb_stribeck(plant, 3, x[7])
    _mechanics(p, x, t0, t1, t2, t3, dx)


@_jit_inline
def plant_rhs_simulated(p, plant, x, i_cmd, v, dist, dx):
    t0 = _torque_simulated_current(plant, 0, x, v, dist, dx)
    t1 = _torque_simulated_current(plant, 1, x, v, dist, dx)
    t2 = _torque_simulated_current(plant, 2, x, v, dist, dx)
    t3 = _torque_simulated_current(plant, 3, x, v, dist, dx)
    _mechanics(p, x, t0, t1, t2, t3, dx)


@_jit_inline
def plant_rhs_simulated_friction(p, plant, x, i_cmd, v, dist, dx):
    t0 = _torque_simulated_current(plant, 0, x, v, dist, dx) - _coulomb_stribeck(plant, 0, x[4])
    t1 = _torque_simulated_current(plant, 1, x, v, dist, dx) - _coulomb_stribeck(plant, 1, x[5])
    t2 = _torque_simulated_current(plant, 2, x, v, dist, dx) - _coulomb_stribeck(plant, 2, x[6])
    t3 = _torque_simulated_current(plant, 3, x, v, dist, dx) - _coulomb_stribeck(plant, 3, x[7])
    _mechanics(p, x, t0, t1, t2, t3, dx)


def plant_rhs_for(ideal_current: bool, friction: bool):
    """The plant derivative for a current-loop model and a friction model (Coulomb/Stribeck terms or none)."""
    if ideal_current:
        return plant_rhs_ideal_friction if friction else plant_rhs_ideal
    return plant_rhs_simulated_friction if friction else plant_rhs_simulated


@_jit_inline
def _rk4(rhs, n_x, p, plant, x, i_cmd, v, dist, h, k1, k2, k3, k4, xt):
    """One classical RK4 step of the first ``n_x`` plant states with inputs held."""
    rhs(p, plant, x, i_cmd, v, dist, k1)
    for i in range(n_x):
        xt[i] = x[i] + 0.5 * h * k1[i]
    rhs(p, plant, xt, i_cmd, v, dist, k2)
    for i in range(n_x):
        xt[i] = x[i] + 0.5 * h * k2[i]
    rhs(p, plant, xt, i_cmd, v, dist, k3)
    for i in range(n_x):
        xt[i] = x[i] + h * k3[i]
    rhs(p, plant, xt, i_cmd, v, dist, k4)
    for i in range(n_x):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@_jit_inline
def run_loop(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
             delay, h, runaway, rec, fail, rhs, n_x):
    """Simulate ``ref_q.shape[0]`` servo samples. Returns the number of servo samples recorded.

    ``x`` (plant state) and ``ctrl_state`` are advanced in place; ``rec`` (n_servo, N_CH, 4) receives the
    signals; on divergence ``fail`` = [status, tick, axis, value] and the run stops. ``rhs`` is the plant
    derivative (:func:`plant_rhs_for`) and ``n_x`` the number of states it integrates (8 with an ideal current
    loop, 12 with simulated windings).
    """
    n_servo = ref_q.shape[0]
    ideal = cfg[5] != 0.0
    qm = np.zeros(4)
    i_meas = np.zeros(4)
    i_act = np.zeros(4)
    v = np.zeros(4)
    work = np.zeros((3, 4))
    line = np.zeros((max(delay, 1), 4))  # computation-delay line: slot n % delay holds the command of n − delay
    for j in range(4):
        for d in range(line.shape[0]):
            line[d, j] = ctrl_state[j, S_ICMD]
        i_act[j] = ctrl_state[j, S_ICMD]
    k1 = np.zeros(N_X)
    k2 = np.zeros(N_X)
    k3 = np.zeros(N_X)
    k4 = np.zeros(N_X)
    xt = np.zeros(N_X)
    hs = h / substeps
    for n in range(n_servo):
        for sub in range(ratio):
            k = n * ratio + sub
            if sub == 0:
                for j in range(4):
                    qj = plant[j, PL_QUANT]
                    qm[j] = math.floor(x[j] / qj) * qj if qj > 0.0 else x[j]
                servo_step(cfg, gains, nominal, ctrl_state, qm, ref_q[n], ref_qd[n], ref_qdd[n], work)
                slot = n % line.shape[0]
                for j in range(4):
                    if delay > 0:
                        i_act[j] = line[slot, j]
                        line[slot, j] = ctrl_state[j, S_ICMD]
                    else:
                        i_act[j] = ctrl_state[j, S_ICMD]
                for j in range(4):
                    rec[n, 0, j] = x[j]
                    rec[n, 1, j] = x[4 + j]
                    rec[n, 2, j] = qm[j]
                    rec[n, 3, j] = ctrl_state[j, S_WEST]
                    rec[n, 4, j] = i_act[j]
                    rec[n, 5, j] = i_act[j] * gains[j, G_KT]
                    rec[n, 7, j] = v[j]
                    rec[n, 8, j] = ctrl_state[j, S_TAUFF]
                    rec[n, 9, j] = dist[k, j]
            for j in range(4):
                i_meas[j] = i_act[j] if ideal else x[8 + j]
            current_step(cfg, gains, ctrl_state, i_act, i_meas, v)
            if sub == 0:
                for j in range(4):
                    rec[n, 6, j] = i_meas[j]
                    rec[n, 7, j] = v[j]
            for s in range(substeps):
                _rk4(rhs, n_x, p_true, plant, x, i_act, v, dist[k], hs, k1, k2, k3, k4, xt)
        for i in range(N_X):
            if not math.isfinite(x[i]):
                fail[0] = STATUS_NONFINITE
                fail[1] = (n + 1) * ratio
                fail[2] = i % 4
                fail[3] = x[i]
                return n + 1
        for j in range(4):
            if abs(x[4 + j]) > runaway[j]:
                fail[0] = STATUS_RUNAWAY
                fail[1] = (n + 1) * ratio
                fail[2] = j
                fail[3] = x[4 + j]
                return n + 1
    return n_servo


# The loop compiled once per plant model: each wrapper hands run_loop its plant derivative as a compile-time
# constant, so the compiler can inline it into the RK4 stages.
@_jit
def _loop_ideal(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
                delay, h, runaway, rec, fail):
    return run_loop(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
                    delay, h, runaway, rec, fail, plant_rhs_ideal, 8)


@_jit
def _loop_ideal_friction(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio,
                         substeps, delay, h, runaway, rec, fail):
    return run_loop(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
                    delay, h, runaway, rec, fail, plant_rhs_ideal_friction, 8)


@_jit
def _loop_simulated(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio,
                    substeps, delay, h, runaway, rec, fail):
    return run_loop(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
                    delay, h, runaway, rec, fail, plant_rhs_simulated, N_X)


@_jit
def _loop_simulated_friction(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio,
                             substeps, delay, h, runaway, rec, fail):
    return run_loop(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
                    delay, h, runaway, rec, fail, plant_rhs_simulated_friction, N_X)


def compiled_loop(ideal_current: bool, friction: bool):
    """The compiled loop for a current-loop model and a friction model (Coulomb/Stribeck terms present or not);
    same arguments as :func:`run_loop` without ``rhs``."""
    if ideal_current:
        return _loop_ideal_friction if friction else _loop_ideal
    return _loop_simulated_friction if friction else _loop_simulated
