/* Computed torque with the PID or a state-space outer loop in 32-bit fixed point: the C twin of codegen/fixed_ct.py
 * (FixedComputedTorque.servo), operation for operation, on the operations, the sensing and the state-space block of
 * fixed_ops.c, fixed_common.c and fixed_statespace.c (before it in the generated source). On an axis with
 * SS_N[j] > 0 the block v = C x + D (e, ed) replaces the PID and advances (x <- A x + B (e, ed)) when the integral
 * would (the current not saturated against the error; no dead band). The split: the sensing, the outer loop v = K_p e + K_d (qd_ref - west) + K_i ip, the
 * acceleration command accf + v, the current limit with anti-windup and the current loop in fixed point; the nominal
 * inverse dynamics M(q) (accf + v) + c(q, west) + g and tau / K_t in double (an FPU's share: trigonometric functions
 * and products of inertia terms), on the dequantised position, velocity estimate and acceleration command. */

/* one servo sample of computed torque (computed_torque_step) */
static inline void sl_fixed_step(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4], const pos_t q_ref[4],
                                 const real_t qd_ref[4], const real_t qdd_ref[4])
{
    double acc_d[4], tau[4];
    int32_t e[4], eds[4];
    int32_t over[SL_FX_SS_MAX + 1] = {0}; /* the block's saturations: counted by the emulation, unused here */
    int j;
    sl_fx_sense(ax, q_meas, qd_meas, qdd_ref);
    for (j = 0; j < 4; ++j) {
        const sl_axis *a = &ax[j];
        const int32_t qm = sl_fx_from(q_meas[j], N_Q[j]);
        const int32_t qr = sl_fx_from(q_ref[j], N_Q[j]);
        const int32_t qdr = sl_fx_from(qd_ref[j], N_QD_REF[j]);
        int32_t ed, v, acc;
        e[j] = sl_fx_sat(sl_fx_shift((int64_t)qr - qm, N_Q[j] - N_E[j]));
        ed = sl_fx_sat(sl_fx_shift(qdr, N_QD_REF[j] - N_ED[j]) - sl_fx_shift(a->west, N_WEST[j] - N_ED[j]));
        eds[j] = ed;
        if (SS_N[j] > 0) {
            v = sl_fx_ss_output(a->x, SS_N[j], e[j], ed, SS_KC[j], SS_SC[j], &over[SL_FX_SS_MAX]);
        } else {
            v = sl_fx_sat(sl_fx_mul(e[j], K_KP[j], N_E[j] + NK_KP[j] - N_V[j]) +
                          sl_fx_mul(ed, K_KD[j], N_ED[j] + NK_KD[j] - N_V[j]) +
                          sl_fx_mul(a->ip, K_KI[j], N_IP[j] + NK_KI[j] - N_V[j]));
        }
        acc = sl_fx_sat(sl_fx_shift(a->accf, N_ACCF[j] - N_ACC[j]) + sl_fx_shift(v, N_V[j] - N_ACC[j]));
        acc_d[j] = sl_fx_to(acc, N_ACC[j]);
    }
    /* the nominal inverse dynamics in double (the FPU's share of the split) */
    sl_inverse_dynamics(sl_fx_to(sl_fx_from(q_meas[1], N_Q[1]), N_Q[1]), sl_fx_to(sl_fx_from(q_meas[2], N_Q[2]), N_Q[2]),
                        sl_fx_to(ax[0].west, N_WEST[0]), sl_fx_to(ax[1].west, N_WEST[1]),
                        sl_fx_to(ax[2].west, N_WEST[2]), acc_d[0], acc_d[1], acc_d[2], acc_d[3], tau);
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        const int32_t i = sl_fx_from(tau[j] / KT_D[j], N_I[j]);
        a->icmd = sl_fx_clamp(i, L_IMAX[j]);
        /* the integral (used from the next sample on) stops while the current saturates in its direction */
        if (!sl_fx_against(i, L_IMAX[j], e[j]) && sl_fx_abs(e[j]) > DB_E[j]) {
            a->ip = sl_fx_sat((int64_t)a->ip + sl_fx_mul(e[j], K_DT[j], N_E[j] + NK_DT[j] - N_IP[j]));
        }
        /* the state-space block advances exactly when the law's does */
        if (SS_N[j] > 0 && !sl_fx_against(i, L_IMAX[j], e[j])) {
            sl_fx_ss_advance(a->x, SS_N[j], e[j], eds[j], SS_KA[j], SS_SA[j], over);
        }
        a->tauff = tau[j];
    }
}
