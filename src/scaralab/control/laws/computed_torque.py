"""Computed torque / feedback linearisation (the paper's eqs. 49–51) with a PID or any linear outer loop.

    τ = M̂(q_m) (ā_d + v) + ĉ(q_m, ω̂) + ĝ,   i* = sat(τ / K̂_t, i_max)

with ā_d the low-passed reference acceleration, ω̂ the velocity estimate and, per axis, either the PID
v = K_p e + K_d ė + K_i ∫e (e = q_d − q_m, ė = q̇_d − ω̂) or a discrete state-space block x⁺ = A x + B (e, ė),
v = C x + D (e, ė) of order ≤ :data:`OUTER_MAX_ORDER` (an H∞ design, say: :func:`scaralab.synthesis.outer_loop`).
With anti-windup the integral and the block's state stop while the current saturates in the direction the error
pushes. The loop is broken for analysis at the acceleration command u = ā_d + v, the input of M̂
(:meth:`ComputedTorqueLaw.command_matrix`).
"""

from __future__ import annotations

from pathlib import Path

import numba as nb
import numpy as np

from ...model.dynamics import gravity, mass_matrix
from ...model.kernels import inverse_dynamics_scalars
from ..blocks import pi_antiwindup, saturated_against, sense, statespace_advance, statespace_output
from ..layout import C_ANTI_WINDUP, C_DT_SERVO, COMMON, G_IMAX, G_KT, S_ACCF, S_ICMD, S_TAUFF, S_WEST
from .base import ControlLaw, axes_statespace, safe_div

__all__ = ["ComputedTorqueLaw", "LAYOUT", "OUTER_MAX_ORDER", "computed_torque_step", "COMPUTED_TORQUE"]

#: The highest order of a state-space outer loop.
OUTER_MAX_ORDER = 12

LAYOUT = COMMON.extend(
    gains=(
        ("ct_p", "Kp [1/s²]"),
        ("ct_d", "Kd [1/s]"),
        ("ct_i", "Ki [1/s³]"),
        ("outer_n", "order n of the state-space outer loop (0: the PID)"),
        *((f"ss_a{i}", "A, row-major, rows of OUTER_MAX_ORDER") for i in range(OUTER_MAX_ORDER * OUTER_MAX_ORDER)),
        *((f"ss_b{i}", "B, (e, ė) pairs per state") for i in range(2 * OUTER_MAX_ORDER)),
        *((f"ss_c{i}", "C per state") for i in range(OUTER_MAX_ORDER)),
        ("ss_d0", "D on e"),
        ("ss_d1", "D on ė"),
    ),
    state=(
        ("ip", "integral of the position error"),
        *((f"x{i}", "state of the state-space outer loop") for i in range(OUTER_MAX_ORDER)),
    ),
)
G_CTP = LAYOUT.g("ct_p")
G_CTD = LAYOUT.g("ct_d")
G_CTI = LAYOUT.g("ct_i")
G_OUTER_N = LAYOUT.g("outer_n")
G_SS_A = LAYOUT.g("ss_a0")
G_SS_B = LAYOUT.g("ss_b0")
G_SS_C = LAYOUT.g("ss_c0")
G_SS_D = LAYOUT.g("ss_d0")
S_IP = LAYOUT.s("ip")
S_OUTER = LAYOUT.s("x0")

_jit = nb.njit(cache=True, nogil=True)
# the step is inlined into each simulator loop variant at the numba IR level (see control/laws/__init__.py)
_jit_step = nb.njit(cache=True, nogil=True, inline="always")


@_jit_step
def computed_torque_step(cfg, gains, nominal, state, q_meas, qd_meas, ref_q, ref_qd, ref_qdd, n, work):
    """One servo sample of computed torque (base.STEP_SIGNATURE). ``work`` rows: 0 the acceleration command,
    1 the velocity the nominal model reads, 2 the model torque, 3… the outer loops' next states."""
    sense(cfg, state, q_meas, qd_meas, ref_q, ref_qdd, n, -1)
    aw = cfg[C_ANTI_WINDUP] != 0.0
    dt = cfg[C_DT_SERVO]
    for j in range(4):
        e = ref_q[n, j] - q_meas[j]
        ed = ref_qd[n, j] - state[j, S_WEST]
        order = int(gains[j, G_OUTER_N])
        if order == 0:
            v = gains[j, G_CTP] * e + gains[j, G_CTD] * ed + gains[j, G_CTI] * state[j, S_IP]
        else:
            v = statespace_output(gains, state, j, order, G_SS_C, G_SS_D, S_OUTER, e, ed)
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
        state[j, S_ICMD], state[j, S_IP] = pi_antiwindup(i_unsat, gains[j, G_IMAX], state[j, S_IP], e, dt, aw)
        order = int(gains[j, G_OUTER_N])
        if order > 0 and not saturated_against(i_unsat, gains[j, G_IMAX], e, aw):
            # the state-space block advances exactly when the integral does (conditional integration)
            # fmt: off
            statespace_advance(gains, state, work, j, order, G_SS_A, G_SS_B, S_OUTER, OUTER_MAX_ORDER, e,
                               ref_qd[n, j] - state[j, S_WEST])
            # fmt: on


class ComputedTorqueLaw(ControlLaw):
    name = "computed_torque"
    title = "computed torque (feedback linearisation) with a PID or state-space (e.g. H∞) outer loop, eqs. 49–51"
    layout = LAYOUT
    tables = ("cascade", "computed_torque", "outer")
    kernel = "computed_torque"
    kernel_files = (Path(__file__),)
    c_files = (Path(__file__).with_suffix(".c"),)
    tracks_velocity = True

    def step_function(self):
        return computed_torque_step

    def pack_law(self, config, nominal, gains):
        for j, (pd, loop) in enumerate(zip(config.computed_torque.as_tuple(), config.outer.as_tuple())):
            g = gains[j]
            g[G_CTP], g[G_CTD], g[G_CTI] = pd.kp, pd.kd, pd.integral
            if loop is not None and loop.order > 0:
                a, b, c, d = loop.matrices()
                n = loop.order
                g[G_OUTER_N] = n
                g[G_SS_A : G_SS_A + OUTER_MAX_ORDER * OUTER_MAX_ORDER].reshape(OUTER_MAX_ORDER, OUTER_MAX_ORDER)[
                    :n, :n
                ] = a
                g[G_SS_B : G_SS_B + 2 * OUTER_MAX_ORDER].reshape(OUTER_MAX_ORDER, 2)[:n] = b
                g[G_SS_C : G_SS_C + n] = c[0]
                g[G_SS_D : G_SS_D + 2] = d[0]
            elif loop is not None:  # a static gain block: v = D u
                g[G_OUTER_N] = 0
                g[G_CTP], g[G_CTD], g[G_CTI] = loop.d[0], loop.d[1], 0.0

    def settle(self, config, nominal, gains, state, q, hold):
        # the outer loop's integral carries the difference between the holding torque and Ĝ: M̂ v = K̂_t i − Ĝ with
        # v = K_i ∫e (axes without an integral carry none and cannot hold a difference of their own)
        v = np.linalg.solve(mass_matrix(nominal, q), hold * gains[:, G_KT] - gravity(nominal, q))
        state[:, S_IP] = safe_div(v, gains[:, G_CTI])
        # a state-space block holds v at e = ė = 0 in a state x with x = A x and C x = v (its integrators), found by
        # least squares (x = 0 for v = 0; a block without integral action cannot hold v ≠ 0)
        for j, loop in enumerate(config.outer.as_tuple()):
            if loop is not None and loop.order > 0:
                a, _, c, _ = loop.matrices()
                n = loop.order
                lhs = np.vstack([np.eye(n) - a, c])
                rhs = np.zeros(n + 1)
                rhs[n] = v[j]
                state[j, S_OUTER : S_OUTER + n] = np.linalg.lstsq(lhs, rhs, rcond=None)[0]

    def linear_controller(self, config, nominal, q):
        ts = config.servo_period
        blocks_ = []
        for j, (pd, outer) in enumerate(zip(config.computed_torque.as_tuple(), config.outer.as_tuple())):
            # per-axis inputs (e, w, qde, qdf, f): ė = qde − w; u = f + v
            if outer is not None and outer.order > 0 and np.any(np.asarray(outer.c) != 0.0):
                a, b, c, d = outer.matrices()
                bb = np.column_stack([b[:, 0], -b[:, 1], b[:, 1], np.zeros(len(b)), np.zeros(len(b))])
                dd = np.array([[d[0, 0], -d[0, 1], d[0, 1], 0.0, 1.0]])
                blocks_.append((a, bb, c, dd))
            else:
                # a block with C = 0 is its static D (its states are unobservable and would sit on the unit circle)
                kp, kd, ki = (outer.d[0], outer.d[1], 0.0) if outer is not None else (pd.kp, pd.kd, pd.integral)
                dd = np.array([[kp, -kd, kd, 0.0, 1.0]])
                if ki:
                    blocks_.append((np.ones((1, 1)), np.array([[ts, 0, 0, 0, 0]]), np.array([[ki]]), dd))
                else:  # no integral: no state (an unobservable integrator would put a pole on z = 1)
                    blocks_.append((np.zeros((0, 0)), np.zeros((0, 5)), np.zeros((1, 0)), dd))
        return axes_statespace([(a, bb, cc.reshape(-1), dd.reshape(-1)) for a, bb, cc, dd in blocks_], ts,
                               name=self.name)  # fmt: skip

    def command_matrix(self, config, nominal, q):
        kt = np.array([d.motor.torque_constant for d in nominal.drives.as_tuple()])
        return mass_matrix(nominal, q) / kt[:, None]


COMPUTED_TORQUE = ComputedTorqueLaw()
