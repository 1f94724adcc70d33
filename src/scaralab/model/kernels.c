/* The nominal robot's dynamics the control laws use, in C99: the C twin of model/kernels.py
 * (inverse_dynamics_scalars, mass_diagonal_scalars), operation for operation. The packed constants NOM_A1..NOM_B13
 * are _constants() of kernels.py, computed by the export in double (scaralab/codegen/constants.py). */

/* cos and sin of thetaE, thetaW and thetaE + thetaW (the sum by the addition theorem; _trig_angles) */
static inline void sl_trig(real_t q_e, real_t q_w, real_t *ce, real_t *se, real_t *cw, real_t *sw, real_t *cew,
                           real_t *sew)
{
    *ce = SL_COS(q_e);
    *se = SL_SIN(q_e);
    *cw = SL_COS(q_w);
    *sw = SL_SIN(q_w);
    *cew = *ce * *cw - *se * *sw;
    *sew = *se * *cw + *ce * *sw;
}

/* the diagonal of M(q): (M11, M22, M33, M44) (mass_diagonal_scalars) */
static inline void sl_mass_diagonal(real_t q_e, real_t q_w, real_t out[4])
{
    real_t ce, se, cw, sw, cew, sew;
    sl_trig(q_e, q_w, &ce, &se, &cw, &sw, &cew, &sew);
    out[0] = NOM_A1 + NOM_A2 + NOM_A3 + RL(2) * (NOM_B12 * ce + NOM_B23 * cw + NOM_B13 * cew);
    out[1] = NOM_A2 + NOM_A3 + RL(2) * NOM_B23 * cw;
    out[2] = NOM_A3;
    out[3] = NOM_MZ;
}

/* tau = M(q) qdd + C(q, qd) qd + G(q) from (thetaE, thetaW, the three planar velocities, the four accelerations)
 * (inverse_dynamics_scalars) */
static inline void sl_inverse_dynamics(real_t q_e, real_t q_w, real_t w1, real_t w2, real_t w3, real_t a0, real_t a1,
                                       real_t a2, real_t a3, real_t tau[4])
{
    real_t ce, se, cw, sw, cew, sew;
    real_t m11, m12, m13, m22, m23, m33, he, hw, h3, c0, c1, c2;
    sl_trig(q_e, q_w, &ce, &se, &cw, &sw, &cew, &sew);
    m33 = NOM_A3;
    m23 = NOM_A3 + NOM_B23 * cw;
    m22 = NOM_A2 + NOM_A3 + RL(2) * NOM_B23 * cw;
    m13 = NOM_A3 + NOM_B23 * cw + NOM_B13 * cew;
    m12 = NOM_A2 + NOM_A3 + NOM_B12 * ce + RL(2) * NOM_B23 * cw + NOM_B13 * cew;
    m11 = NOM_A1 + NOM_A2 + NOM_A3 + RL(2) * (NOM_B12 * ce + NOM_B23 * cw + NOM_B13 * cew);
    he = NOM_B12 * se + NOM_B13 * sew;
    hw = NOM_B23 * sw + NOM_B13 * sew;
    h3 = NOM_B23 * sw;
    c0 = -he * (RL(2) * w1 + w2) * w2 - hw * (RL(2) * (w1 + w2) + w3) * w3;
    c1 = he * w1 * w1 - h3 * (RL(2) * (w1 + w2) + w3) * w3;
    c2 = NOM_B13 * sew * w1 * w1 + h3 * (w1 + w2) * (w1 + w2);
    tau[0] = m11 * a0 + m12 * a1 + m13 * a2 + c0;
    tau[1] = m12 * a0 + m22 * a1 + m23 * a2 + c1;
    tau[2] = m13 * a0 + m23 * a1 + m33 * a2 + c2;
    tau[3] = NOM_MZ * (a3 + NOM_G);
}
