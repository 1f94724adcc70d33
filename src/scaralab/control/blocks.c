/* The shared blocks of the control laws in C99: the C twin of control/blocks.py, operation for operation (the
 * export's back-to-back tests compare the two tick for tick: tests/test_codegen.py).
 *
 * Written against the names the export generates (scaralab/codegen): real_t, pos_t and acc_t (the arithmetic,
 * the position and the accumulator types: the last two double in every precision), RL(x) (a literal in real_t), SL_COS/SL_SIN, the per-axis state sl_axis with the law's slots as
 * fields, the configuration CFG_*, the per-axis gains K_*[4] and SL_HAS_EPREV (the law keeps a previous position
 * error that the first sample starts at the first error). */

/* x saturated to +-lim (clamp) */
static inline real_t sl_clamp(real_t x, real_t lim)
{
    if (x > lim) {
        return lim;
    }
    if (x < -lim) {
        return -lim;
    }
    return x;
}

/* with anti-windup: the output saturates and integrating err would drive it further in (saturated_against) */
static inline int sl_saturated_against(real_t u_unsat, real_t lim, real_t err, int aw)
{
    return aw && ((u_unsat > lim && err >= RL(0)) || (u_unsat < -lim && err <= RL(0)));
}

/* saturate u_unsat to +-lim; integrate err into *integ unless that drives the output further into saturation
 * (pi_antiwindup) */
static inline real_t sl_pi_antiwindup(real_t u_unsat, real_t lim, acc_t *integ, real_t err, real_t dt, int aw)
{
    const real_t u = sl_clamp(u_unsat, lim);
    if (!sl_saturated_against(u_unsat, lim, err, aw)) {
        *integ = *integ + (acc_t)(err * dt);
    }
    return u;
}

/* the D term Kd s / (Tf s + 1) by backward Euler (filtered_derivative) */
static inline real_t sl_filtered_derivative(real_t df, real_t e, real_t e_prev, real_t kd, real_t tf, real_t dt)
{
    return (tf * df + kd * (e - e_prev)) / (tf + dt);
}

/* the sensing every law starts a servo sample with (sense): the velocity estimate and the low-passed reference
 * acceleration; on the first sample the memories start from the measurement */
static inline void sl_sense(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4], const pos_t q_ref[4],
                            const real_t qdd_ref[4])
{
    const real_t dt = CFG_DT_SERVO;
    const real_t av = CFG_VEL_ALPHA;
    const real_t aa = CFG_ACC_ALPHA;
    const int measured = CFG_VEL_MEASURED != RL(0);
    int j;
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        if (a->init == RL(0)) {
            a->qprev = q_meas[j];
            a->west = measured ? qd_meas[j] : RL(0);
            a->accf = qdd_ref[j];
#if SL_HAS_EPREV
            a->eprev = (real_t)(q_ref[j] - q_meas[j]);
#endif
            a->init = RL(1);
        }
        if (measured) {
            a->west = qd_meas[j];
        } else {
            const real_t raw = (real_t)(q_meas[j] - a->qprev) / dt;
            a->west += av * (raw - a->west);
        }
        a->qprev = q_meas[j];
        a->accf += aa * (qdd_ref[j] - a->accf);
    }
    (void)q_ref;
}

/* one current-loop sample for all axes (current_step): PI on the current error plus the back-EMF feedforward,
 * saturated to the bus with anti-windup; zero with an ideal current loop */
static inline void sl_current_step(sl_axis ax[4], const real_t i_cmd[4], const real_t i_meas[4], real_t v_out[4])
{
    const real_t dt = CFG_DT_CURRENT;
    const int aw = CFG_ANTI_WINDUP != RL(0);
    int j;
    if (CFG_IDEAL_CURRENT != RL(0)) {
        for (j = 0; j < 4; ++j) {
            v_out[j] = RL(0);
        }
        return;
    }
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        const real_t err = i_cmd[j] - i_meas[j];
        const real_t u_unsat = K_CURRENT_P[j] * err + K_CURRENT_I[j] * (real_t)a->ic + K_EMFF[j] * K_KE[j] * a->west;
        v_out[j] = sl_pi_antiwindup(u_unsat, K_VMAX[j], &a->ic, err, dt, aw);
    }
}
