/* What every fixed-point law shares (32-bit fixed point: int32_t signals and states, int64_t intermediates,
 * saturating), on the integer operations of fixed_ops.c (before it in the generated source): the sensing and the
 * current loop; the C twin of codegen/fixed.py
 * (FixedCascade's sensing and current loop), operation for operation, so that the advisor's NumPy emulation is this
 * code's arithmetic bit for bit (tests/test_codegen_fixed.py). The law's servo step follows it (fixed_cascade.c,
 * fixed_computed_torque.c).
 *
 * Written against the names the fixed-point export generates (scaralab/codegen/fixed_emit.py): per axis the
 * fraction bits N_<SIGNAL>[4] of every signal's Q format, the constants K_<NAME>[4] (int32_t) with their fraction
 * bits NK_<NAME>[4], the limits L_<NAME>[4] in their signals' formats, KT_D[4] (double: the float part's torque
 * constant), the flags SL_FX_MEASURED, SL_FX_IDEAL_CURRENT, SL_FX_ANTI_WINDUP, SL_FX_DECOUPLE. */

/* the sensing every law starts a servo sample with (blocks.sense): the velocity estimate (the encoder difference
 * low-passed, or the measured velocity) and the low-passed reference acceleration; the first sample starts them */
static inline void sl_fx_sense(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4], const real_t qdd_ref[4])
{
    int j;
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        const int32_t qm = sl_fx_from(q_meas[j], N_Q[j]);
        const int32_t qddr = sl_fx_from(qdd_ref[j], N_QDD_REF[j]);
        if (a->init == 0) {
            a->qprev = qm;
            a->west = SL_FX_MEASURED ? sl_fx_from(qd_meas[j], N_WEST[j]) : 0;
            a->accf = sl_fx_from(qdd_ref[j], N_ACCF[j]);
            a->init = 1;
        }
        if (SL_FX_MEASURED) {
            const int32_t qdm = sl_fx_from(qd_meas[j], N_QD_MEAS[j]);
            a->west = sl_fx_sat(sl_fx_shift(qdm, N_QD_MEAS[j] - N_WEST[j]));
        } else {
            const int32_t dq = sl_fx_sat(sl_fx_shift((int64_t)qm - a->qprev, N_Q[j] - N_DQ[j]));
            a->west = sl_fx_sat(sl_fx_mul(a->west, K_WA[j], NK_WA[j]) +
                                sl_fx_mul(dq, K_WB[j], N_DQ[j] + NK_WB[j] - N_WEST[j]));
        }
        a->qprev = qm;
        a->accf = sl_fx_sat(sl_fx_mul(a->accf, K_AA0[j], NK_AA0[j]) +
                            sl_fx_mul(qddr, K_AA[j], N_QDD_REF[j] + NK_AA[j] - N_ACCF[j]));
    }
}

/* one current-loop sample: PI on the current error plus the back-EMF feedforward, saturated with anti-windup */
static inline void sl_fixed_current_step(sl_axis ax[4], const real_t i_cmd[4], const real_t i_meas[4], real_t v_out[4])
{
    int j;
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        int32_t ic_in, im, err, u, v;
        if (SL_FX_IDEAL_CURRENT) {
            v_out[j] = 0.0;
            continue;
        }
        ic_in = sl_fx_from(i_cmd[j], N_I[j]);
        im = sl_fx_from(i_meas[j], N_IMEAS[j]);
        err = sl_fx_sat(sl_fx_shift(ic_in, N_I[j] - N_IERR[j]) - sl_fx_shift(im, N_IMEAS[j] - N_IERR[j]));
        u = sl_fx_sat(sl_fx_mul(err, K_KCP[j], N_IERR[j] + NK_KCP[j] - N_U[j]) +
                      sl_fx_mul(a->ic, K_KCI[j], N_IC[j] + NK_KCI[j] - N_U[j]) +
                      sl_fx_mul(a->west, K_KEMF[j], N_WEST[j] + NK_KEMF[j] - N_U[j]));
        v = sl_fx_clamp(u, L_VMAX[j]);
        if (!sl_fx_against(u, L_VMAX[j], err)) {
            a->ic = sl_fx_sat((int64_t)a->ic + sl_fx_mul(err, K_DTC[j], N_IERR[j] + NK_DTC[j] - N_IC[j]));
        }
        v_out[j] = sl_fx_to(v, N_U[j]);
    }
}
