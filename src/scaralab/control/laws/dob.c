/* The disturbance observer on the independent cascade in C99: the C twin of dob.py (dob_step), operation for
 * operation; the cascade's part is sl_cascade_currents of cascade.c. */

/* one servo sample: sensing, the observers' estimates as currents, the cascade with them added before its
 * saturation, then the observers' memories (dob_step) */
static inline void sl_dob_step(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4], const pos_t q_ref[4],
                               const real_t qd_ref[4], const real_t qdd_ref[4])
{
    const real_t dt = CFG_DT_SERVO;
    real_t corr[4];
    real_t m[4] = {RL(0), RL(0), RL(0), RL(0)};
    int pose = 0;
    int j, k;
    sl_sense(ax, q_meas, qd_meas, q_ref, qdd_ref);
    for (j = 0; j < 4; ++j) {
        if (K_DOB_ON[j] != RL(0) && K_DOB_INERTIA[j] <= RL(0)) {
            pose = 1;
        }
    }
    if (pose) {
        sl_mass_diagonal((real_t)q_meas[1], (real_t)q_meas[2], m);
    }
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        real_t w, jn, x, alpha;
        corr[j] = RL(0);
        if (K_DOB_ON[j] == RL(0)) {
            continue;
        }
        w = a->west;
        if (a->dob_started == RL(0)) { /* a cold start: no previous sample to difference against */
            a->dob_wprev = w;
            a->dob_started = RL(1);
        }
        jn = K_DOB_INERTIA[j];
        if (jn <= RL(0)) {
            jn = m[j];
        }
        x = jn * (w - a->dob_wprev) / dt - a->dob_tprev;
        alpha = K_DOB_ALPHA[j];
        for (k = 0; k < (int)K_DOB_ORDER[j]; ++k) {
            a->dob_z[k] += (acc_t)(alpha * (x - (real_t)a->dob_z[k]));
            x = (real_t)a->dob_z[k];
        }
        corr[j] = -x / K_KT[j];
    }
    sl_cascade_currents(ax, q_ref, qd_ref, q_meas, corr);
    for (j = 0; j < 4; ++j) {
        if (K_DOB_ON[j] != RL(0)) {
            ax[j].dob_wprev = ax[j].west;
            ax[j].dob_tprev = K_KT[j] * ax[j].icmd;
        }
    }
}
