/* What every fixed-point law shares (32-bit fixed point: int32_t signals and states, int64_t intermediates,
 * saturating): the integer operations, the sensing and the current loop; the C twin of codegen/fixed.py
 * (FixedCascade's sensing and current loop), operation for operation, so that the advisor's NumPy emulation is this
 * code's arithmetic bit for bit (tests/test_codegen_fixed.py). The law's servo step follows it (fixed_cascade.c,
 * fixed_computed_torque.c).
 *
 * Written against the names the fixed-point export generates (scaralab/codegen/fixed_emit.py): per axis the
 * fraction bits N_<SIGNAL>[4] of every signal's Q format, the constants K_<NAME>[4] (int32_t) with their fraction
 * bits NK_<NAME>[4], the limits L_<NAME>[4] in their signals' formats, KT_D[4] (double: the float part's torque
 * constant), the flags SL_FX_MEASURED, SL_FX_IDEAL_CURRENT, SL_FX_ANTI_WINDUP, SL_FX_DECOUPLE.
 *
 * A right shift of a negative int64_t is arithmetic on GCC, Clang and the usual drive compilers (C99 leaves it to
 * the implementation); a left shift is a multiplication by a power of two, never a shift of a negative value. */

#define SL_FX_BIG ((int64_t)1 << 60)

/* v moved by s fraction bits: s > 0 right with rounding half up (s > 62: 0), s < 0 left (by at most 62); the result
 * clipped to +-2^60 (an aligned operand may exceed int32; the sum it enters saturates once) */
static inline int64_t sl_fx_shift(int64_t v, int s)
{
    int64_t r;
    if (s > 62) {
        return 0;
    }
    if (s > 0) {
        r = (v + ((int64_t)1 << (s - 1))) >> s;
    } else if (s == 0) {
        r = v;
    } else {
        const int m = -s > 62 ? 62 : -s;
        const int64_t hi = SL_FX_BIG >> m;
        r = v > hi ? SL_FX_BIG : (v < -hi ? -SL_FX_BIG : v * ((int64_t)1 << m));
    }
    return r > SL_FX_BIG ? SL_FX_BIG : (r < -SL_FX_BIG ? -SL_FX_BIG : r);
}

/* the product x k in a format s bits coarser than the product's */
static inline int64_t sl_fx_mul(int32_t x, int32_t k, int s)
{
    return sl_fx_shift((int64_t)x * (int64_t)k, s);
}

/* saturated to int32 */
static inline int32_t sl_fx_sat(int64_t v)
{
    return v > INT32_MAX ? INT32_MAX : (v < INT32_MIN ? INT32_MIN : (int32_t)v);
}

/* x saturated to +-lim */
static inline int32_t sl_fx_clamp(int32_t x, int32_t lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

/* a real number in the format of n fraction bits: floor(x 2^n + 0.5), saturated; NaN -> 0 */
static inline int32_t sl_fx_from(double x, int n)
{
    const double y = floor(ldexp(x, n) + 0.5);
    if (y != y) {
        return 0;
    }
    if (y >= 2147483647.0) {
        return INT32_MAX;
    }
    if (y <= -2147483648.0) {
        return INT32_MIN;
    }
    return (int32_t)y;
}

/* v of n fraction bits as a real number (exact) */
static inline double sl_fx_to(int32_t v, int n)
{
    return ldexp((double)v, -n);
}

/* |x| (in int64: |INT32_MIN| does not fit int32), for the integrators' input dead bands DB_<SIGNAL> (-1: none) */
static inline int64_t sl_fx_abs(int32_t x)
{
    return x < 0 ? -(int64_t)x : (int64_t)x;
}

/* with anti-windup: the output saturates and integrating err would drive it further in (saturated_against) */
static inline int sl_fx_against(int32_t u, int32_t lim, int32_t err)
{
    return SL_FX_ANTI_WINDUP && ((u > lim && err >= 0) || (u < -lim && err <= 0));
}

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
