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
4. divergence check: a non-finite state, or a joint speed beyond ``runaway`` times its velocity limit, stops the
   run and reports the time, the axis and the value.

:func:`run_loop` is compiled by numba (cached on disk); ``run_loop.py_func`` is the same source run by the Python
interpreter — the reference path.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..control.kernels import current_step, servo_step
from ..control.layout import (G_KT, PL_FC, PL_FS, PL_FV, PL_KE, PL_KT, PL_L, PL_QUANT, PL_R, PL_VS, PL_VSM, S_ICMD,
                              S_TAUFF, S_WEST)
from ..model.kernels import forward_dynamics_into

__all__ = ["run_loop", "plant_rhs", "STATUS_OK", "STATUS_NONFINITE", "STATUS_RUNAWAY", "N_X"]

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
def plant_rhs(p, plant, ideal_current, x, i_cmd, v, dist, dx, wm, wb, tau, qdd):
    """dx/dt of the plant: rigid-body dynamics driven by motor torque + disturbance − friction, and the windings."""
    for j in range(4):
        w = x[4 + j]
        fr = plant[j, PL_FV] * w
        # Coulomb + Stribeck term; skipped (it is exactly zero) when both coefficients are zero, which saves an exp
        # and a tanh per axis and RK stage in friction-free runs
        if plant[j, PL_FC] != 0.0 or plant[j, PL_FS] != 0.0:
            fr += ((plant[j, PL_FC] + plant[j, PL_FS] * math.exp(-(w / plant[j, PL_VS]) ** 2))
                   * math.tanh(w / plant[j, PL_VSM]))
        if ideal_current:
            cur = i_cmd[j]
            dx[8 + j] = 0.0
        else:
            cur = x[8 + j]
            dx[8 + j] = (v[j] - plant[j, PL_R] * cur - plant[j, PL_KE] * w) / plant[j, PL_L]
        tau[j] = plant[j, PL_KT] * cur + dist[j] - fr
    forward_dynamics_into(p, x[0:4], x[4:8], tau, qdd, wm, wb)
    for j in range(4):
        dx[j] = x[4 + j]
        dx[4 + j] = qdd[j]


@_jit_inline
def _rk4(p, plant, ideal, x, i_cmd, v, dist, h, k1, k2, k3, k4, xt, wm, wb, tau, qdd):
    plant_rhs(p, plant, ideal, x, i_cmd, v, dist, k1, wm, wb, tau, qdd)
    for i in range(N_X):
        xt[i] = x[i] + 0.5 * h * k1[i]
    plant_rhs(p, plant, ideal, xt, i_cmd, v, dist, k2, wm, wb, tau, qdd)
    for i in range(N_X):
        xt[i] = x[i] + 0.5 * h * k2[i]
    plant_rhs(p, plant, ideal, xt, i_cmd, v, dist, k3, wm, wb, tau, qdd)
    for i in range(N_X):
        xt[i] = x[i] + h * k3[i]
    plant_rhs(p, plant, ideal, xt, i_cmd, v, dist, k4, wm, wb, tau, qdd)
    for i in range(N_X):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@_jit
def run_loop(p_true, plant, cfg, gains, nominal, ctrl_state, x, ref_q, ref_qd, ref_qdd, dist, ratio, substeps,
             delay, h, runaway, rec, fail):
    """Simulate ``ref_q.shape[0]`` servo samples. Returns the number of servo samples recorded.

    ``x`` (plant state) and ``ctrl_state`` are advanced in place; ``rec`` (n_servo, N_CH, 4) receives the
    signals; on divergence ``fail`` = [status, tick, axis, value] and the run stops.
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
    wm = np.zeros((4, 4))
    wb = np.zeros(4)
    tau = np.zeros(4)
    qdd = np.zeros(4)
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
                _rk4(p_true, plant, ideal, x, i_act, v, dist[k], hs, k1, k2, k3, k4, xt, wm, wb, tau, qdd)
            for i in range(N_X):
                if not math.isfinite(x[i]):
                    fail[0] = STATUS_NONFINITE
                    fail[1] = k + 1
                    fail[2] = i % 4
                    fail[3] = x[i]
                    return n + 1
            for j in range(4):
                if abs(x[4 + j]) > runaway[j]:
                    fail[0] = STATUS_RUNAWAY
                    fail[1] = k + 1
                    fail[2] = j
                    fail[3] = x[4 + j]
                    return n + 1
    return n_servo
