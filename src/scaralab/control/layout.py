"""Index layout of the flat arrays that the compiled controller kernels read.

Kept in one module so the Python side that packs the arrays and the kernels that read them cannot disagree.
"""

from __future__ import annotations

import enum

__all__ = ["ControllerKind", "N_GAINS", "N_CFG", "N_STATE", "N_WORK", "OUTER_MAX_ORDER"]


class ControllerKind(enum.IntEnum):
    """Which control law the servo runs."""

    #: Independent-joint cascade (position PID → speed PI → current PI): the paper's non-decoupled baseline.
    INDEPENDENT = 0
    #: The cascade plus the inverse-dynamics torque of the reference as current feedforward (Figs. 6–7).
    DECOUPLED_FEEDFORWARD = 1
    #: Computed torque / feedback linearisation with a PD outer loop (eqs. 49–51); τ becomes the current command.
    COMPUTED_TORQUE = 2


# per-axis gain rows: gains[axis, G_*]
G_KPP = 0  # position P [1/s]
G_KPI = 1  # position I [1/s²]
G_KPD = 2  # position D [s]
G_TF = 3  # derivative filter time constant [s]
G_KVP = 4  # speed P [A·s/rad]
G_KVI = 5  # speed I [A/rad]
G_KCP = 6  # current P [V/A]
G_KCI = 7  # current I [V/(A·s)]
G_VFF = 8  # velocity feedforward fraction into the speed command [-]
G_CTP = 9  # computed-torque Kp [1/s²]
G_CTD = 10  # computed-torque Kd [1/s]
G_KT = 11  # nominal torque constant [N·m/A]
G_KE = 12  # nominal back-EMF constant used for voltage feedforward [V·s/rad]
G_IMAX = 13  # current command limit [A]
G_VMAX = 14  # voltage limit [V]
G_WMAX = 15  # speed command limit [rad/s]
G_EMFF = 16  # back-EMF feedforward on (1) or off (0)
G_AFF = 17  # acceleration feedforward into the current command [A·s²/rad]
G_CTI = 18  # computed-torque integral gain Ki [1/s³]
# computed torque's outer loop as a discrete state-space block x⁺ = A x + B u, v = C x + D u with u = (e, ė), of
# order n ≤ OUTER_MAX_ORDER (n = 0: the PD/PID gains above); its matrices, row-major, follow at G_SS:
G_OUTER_N = 19  # order n of the state-space outer loop (0: none)
OUTER_MAX_ORDER = 12
G_SS = 20
G_SS_A = G_SS  # A[i, k] at G_SS_A + i·OUTER_MAX_ORDER + k
G_SS_B = G_SS_A + OUTER_MAX_ORDER * OUTER_MAX_ORDER  # B[i, m] at G_SS_B + 2·i + m
G_SS_C = G_SS_B + 2 * OUTER_MAX_ORDER  # C[i] at G_SS_C + i
G_SS_D = G_SS_C + OUTER_MAX_ORDER  # D[m] at G_SS_D + m
N_GAINS = G_SS_D + 2

# global controller configuration: cfg[C_*]
C_KIND = 0
C_DT_SERVO = 1
C_DT_CURRENT = 2
C_VEL_ALPHA = 3  # velocity-estimate low-pass coefficient per servo sample (1 = plain difference)
C_ACC_ALPHA = 4  # acceleration-feedforward low-pass coefficient per servo sample (1 = no filter)
C_IDEAL_CURRENT = 5  # 1: current follows its command instantly
C_ANTI_WINDUP = 6  # 1: conditional integration in every PI/PID; 0: integrators always integrate
C_VEL_MEASURED = 7  # 1: the velocity is measured (qd_meas, unfiltered); 0: estimated from encoder differences
N_CFG = 8

# per-axis controller state: state[axis, S_*]
S_IP = 0  # position-loop integral (computed torque: integral of the position error)
S_EPREV = 1  # previous position error
S_DF = 2  # filtered derivative
S_IV = 3  # speed-loop integral
S_QPREV = 4  # previous measured position
S_WEST = 5  # velocity estimate
S_ACCF = 6  # filtered reference acceleration
S_IC = 7  # current-loop integral
S_ICMD = 8  # latest current command of the servo loop
S_TAUFF = 9  # latest feedforward / computed torque
S_INIT = 10  # 0 until the first servo sample
S_OUTER = 11  # first of OUTER_MAX_ORDER slots: the state x of the state-space outer loop
N_STATE = S_OUTER + OUTER_MAX_ORDER
N_WORK = 3 + (OUTER_MAX_ORDER + 3) // 4  # rows of the (N_WORK, 4) scratch of servo_step
