/* The cascade's servo step in 32-bit fixed point: the C twin of codegen/fixed.py (FixedCascade.servo), operation
 * for operation, on the operations and the sensing of fixed_common.c (before it in the generated source). */

/* one servo sample: the sensing, the float feedforward torque, the position and speed loops */
static inline void sl_fixed_step(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4], const pos_t q_ref[4],
                                 const real_t qd_ref[4], const real_t qdd_ref[4])
{
    double tau[4] = {0.0, 0.0, 0.0, 0.0};
    int j;
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        if (a->init == 0) { /* the first sample: the previous error is this one (the sensing starts the rest) */
            const int32_t qm = sl_fx_from(q_meas[j], N_Q[j]);
            const int32_t qr = sl_fx_from(q_ref[j], N_Q[j]);
            a->eprev = sl_fx_sat(sl_fx_shift((int64_t)qr - qm, N_Q[j] - N_E[j]));
        }
    }
    sl_fx_sense(ax, q_meas, qd_meas, qdd_ref);
#if SL_FX_DECOUPLE
    /* the feedforward torque in double (the motion controller's share of the split) */
    sl_inverse_dynamics((real_t)q_ref[1], (real_t)q_ref[2], qd_ref[0], qd_ref[1], qd_ref[2],
                        sl_fx_to(ax[0].accf, N_ACCF[0]), sl_fx_to(ax[1].accf, N_ACCF[1]),
                        sl_fx_to(ax[2].accf, N_ACCF[2]), sl_fx_to(ax[3].accf, N_ACCF[3]), tau);
#endif
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        const int32_t qm = sl_fx_from(q_meas[j], N_Q[j]);
        const int32_t qr = sl_fx_from(q_ref[j], N_Q[j]);
        const int32_t qdr = sl_fx_from(qd_ref[j], N_QD_REF[j]);
        int32_t e, de, w, wc, ev, iff, i;
        e = sl_fx_sat(sl_fx_shift((int64_t)qr - qm, N_Q[j] - N_E[j]));
        de = sl_fx_sat(sl_fx_shift((int64_t)e - a->eprev, N_E[j] - N_DE[j]));
        a->df = sl_fx_sat(sl_fx_mul(a->df, K_AL[j], NK_AL[j]) + sl_fx_mul(de, K_BE[j], N_DE[j] + NK_BE[j] - N_DF[j]));
        a->eprev = e;
        w = sl_fx_sat(sl_fx_mul(e, K_KPP[j], N_E[j] + NK_KPP[j] - N_W[j]) +
                      sl_fx_mul(a->ip, K_KPI[j], N_IP[j] + NK_KPI[j] - N_W[j]) + sl_fx_shift(a->df, N_DF[j] - N_W[j]) +
                      sl_fx_mul(qdr, K_VFF[j], N_QD_REF[j] + NK_VFF[j] - N_W[j]));
        wc = sl_fx_clamp(w, L_WMAX[j]);
        if (!sl_fx_against(w, L_WMAX[j], e) && sl_fx_abs(e) > DB_E[j]) {
            a->ip = sl_fx_sat((int64_t)a->ip + sl_fx_mul(e, K_DT[j], N_E[j] + NK_DT[j] - N_IP[j]));
        }
        ev = sl_fx_sat(sl_fx_shift(wc, N_W[j] - N_EV[j]) - sl_fx_shift(a->west, N_WEST[j] - N_EV[j]));
        iff = sl_fx_sat((int64_t)sl_fx_from(tau[j] / KT_D[j], N_IFF[j]) +
                        sl_fx_mul(a->accf, K_AFF[j], N_ACCF[j] + NK_AFF[j] - N_IFF[j]));
        i = sl_fx_sat(sl_fx_mul(ev, K_KVP[j], N_EV[j] + NK_KVP[j] - N_I[j]) +
                      sl_fx_mul(a->iv, K_KVI[j], N_IV[j] + NK_KVI[j] - N_I[j]) + sl_fx_shift(iff, N_IFF[j] - N_I[j]));
        a->icmd = sl_fx_clamp(i, L_IMAX[j]);
        if (!sl_fx_against(i, L_IMAX[j], ev) && sl_fx_abs(ev) > DB_EV[j]) {
            a->iv = sl_fx_sat((int64_t)a->iv + sl_fx_mul(ev, K_DT[j], N_EV[j] + NK_DT[j] - N_IV[j]));
        }
        a->tauff = tau[j];
    }
}
