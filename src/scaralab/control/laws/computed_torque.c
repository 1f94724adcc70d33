/* Computed torque with a PID or a discrete state-space outer loop in C99: the C twin of computed_torque.py
 * (computed_torque_step) and of the state-space blocks of control/blocks.py, operation for operation. The blocks'
 * matrices are K_SS_A[4][SL_OUTER_MAX * SL_OUTER_MAX] (row-major), K_SS_B[4][2 * SL_OUTER_MAX] ((e, de) pairs),
 * K_SS_C[4][SL_OUTER_MAX], K_SS_D[4][2]; each axis' order is K_OUTER_N (0: the PID). */

#define SL_OUTER_MAX 12

/* y = C x + D (u0, u1) of axis j's block (statespace_output) */
static inline real_t sl_ss_output(const sl_axis *a, int j, int order, real_t u0, real_t u1)
{
    real_t y = K_SS_D[j][0] * u0 + K_SS_D[j][1] * u1;
    int i;
    for (i = 0; i < order; ++i) {
        y += K_SS_C[j][i] * a->x[i];
    }
    return y;
}

/* x <- A x + B (u0, u1) of axis j's block (statespace_advance) */
static inline void sl_ss_advance(sl_axis *a, int j, int order, real_t u0, real_t u1)
{
    real_t next[SL_OUTER_MAX];
    int i, k;
    for (i = 0; i < order; ++i) {
        real_t acc = K_SS_B[j][2 * i] * u0 + K_SS_B[j][2 * i + 1] * u1;
        for (k = 0; k < order; ++k) {
            acc += K_SS_A[j][i * SL_OUTER_MAX + k] * a->x[k];
        }
        next[i] = acc;
    }
    for (i = 0; i < order; ++i) {
        a->x[i] = next[i];
    }
}

/* one servo sample of computed torque (computed_torque_step) */
static inline void sl_computed_torque_step(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4],
                                           const pos_t q_ref[4], const real_t qd_ref[4], const real_t qdd_ref[4])
{
    const int aw = CFG_ANTI_WINDUP != RL(0);
    const real_t dt = CFG_DT_SERVO;
    real_t acc[4], vel[4], tau[4];
    int j;
    sl_sense(ax, q_meas, qd_meas, q_ref, qdd_ref);
    for (j = 0; j < 4; ++j) {
        const sl_axis *a = &ax[j];
        const real_t e = (real_t)(q_ref[j] - q_meas[j]);
        const real_t ed = qd_ref[j] - a->west;
        const int order = (int)K_OUTER_N[j];
        real_t v;
        if (order == 0) {
            v = K_CT_P[j] * e + K_CT_D[j] * ed + K_CT_I[j] * (real_t)a->ip;
        } else {
            v = sl_ss_output(a, j, order, e, ed);
        }
        acc[j] = a->accf + v;
        vel[j] = a->west;
    }
    sl_inverse_dynamics((real_t)q_meas[1], (real_t)q_meas[2], vel[0], vel[1], vel[2], acc[0], acc[1], acc[2], acc[3],
                        tau);
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        const real_t e = (real_t)(q_ref[j] - q_meas[j]);
        const real_t i_unsat = tau[j] / K_KT[j];
        const int order = (int)K_OUTER_N[j];
        a->tauff = tau[j];
        /* the integral (used from the next sample on) stops while the current saturates in its direction */
        a->icmd = sl_pi_antiwindup(i_unsat, K_IMAX[j], &a->ip, e, dt, aw);
        if (order > 0 && !sl_saturated_against(i_unsat, K_IMAX[j], e, aw)) {
            /* the state-space block advances exactly when the integral does (conditional integration) */
            sl_ss_advance(a, j, order, e, qd_ref[j] - a->west);
        }
    }
}
