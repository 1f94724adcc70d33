/* The cascade (position PID -> speed PI, with or without the inverse-dynamics decoupling feedforward) in C99: the
 * C twin of cascade.py (cascade_currents, cascade_step), operation for operation. Gains K_*[4] as the cascade's
 * Layout names them; the blocks of control/blocks.c, the dynamics of model/kernels.c. */

/* the position and speed loops for all axes after the sensing: the current command ax[j].icmd and the feedforward
 * torque ax[j].tauff; extra (or NULL) is added to each axis' command before its saturation (cascade_currents) */
static inline void sl_cascade_currents(sl_axis ax[4], const pos_t q_ref[4], const real_t qd_ref[4],
                                       const pos_t q_meas[4], const real_t *extra)
{
    const int aw = CFG_ANTI_WINDUP != RL(0);
    const real_t dt = CFG_DT_SERVO;
    real_t tau[4];
    real_t m[4] = {RL(1), RL(1), RL(1), RL(1)};
    int scheduled = 0;
    int j;
    if (K_DECOUPLE[0] != RL(0)) {
        sl_inverse_dynamics((real_t)q_ref[1], (real_t)q_ref[2], qd_ref[0], qd_ref[1], qd_ref[2], ax[0].accf,
                            ax[1].accf, ax[2].accf, ax[3].accf, tau);
    } else {
        for (j = 0; j < 4; ++j) {
            tau[j] = RL(0);
        }
    }
    for (j = 0; j < 4; ++j) {
        if (K_SPEED_SCHEDULE[j] > RL(0)) {
            scheduled = 1;
        }
    }
    if (scheduled) {
        sl_mass_diagonal((real_t)q_meas[1], (real_t)q_meas[2], m);
    }
    for (j = 0; j < 4; ++j) {
        sl_axis *a = &ax[j];
        const real_t e = (real_t)(q_ref[j] - q_meas[j]);
        real_t w_unsat, w_cmd, ev, i_ff, s, i_unsat;
        a->df = sl_filtered_derivative(a->df, e, a->eprev, K_POSITION_D[j], K_DERIVATIVE_FILTER[j], dt);
        a->eprev = e;
        w_unsat = K_POSITION_P[j] * e + K_POSITION_I[j] * (real_t)a->ip + a->df + K_VELOCITY_FEEDFORWARD[j] * qd_ref[j];
        w_cmd = sl_pi_antiwindup(w_unsat, K_WMAX[j], &a->ip, e, dt, aw);
        ev = w_cmd - a->west;
        i_ff = tau[j] / K_KT[j] + K_ACCELERATION_FEEDFORWARD[j] * a->accf;
        s = RL(1);
        if (K_SPEED_SCHEDULE[j] > RL(0)) {
            s = m[j] / K_SPEED_SCHEDULE[j];
        }
        i_unsat = s * (K_SPEED_P[j] * ev + K_SPEED_I[j] * (real_t)a->iv) + i_ff;
        if (extra) {
            i_unsat += extra[j];
        }
        a->icmd = sl_pi_antiwindup(i_unsat, K_IMAX[j], &a->iv, ev, dt, aw);
        a->tauff = tau[j];
    }
}

/* one servo sample of the cascade (cascade_step) */
static inline void sl_cascade_step(sl_axis ax[4], const pos_t q_meas[4], const real_t qd_meas[4],
                                   const pos_t q_ref[4], const real_t qd_ref[4], const real_t qdd_ref[4])
{
    sl_sense(ax, q_meas, qd_meas, q_ref, qdd_ref);
    sl_cascade_currents(ax, q_ref, qd_ref, q_meas, 0);
}
