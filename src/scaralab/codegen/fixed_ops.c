/* The integer operations of the fixed-point export (32-bit fixed point: int32_t signals and states, int64_t
 * intermediates, saturating): the C twin of codegen/fixed.py's shift, to_fixed and the emulators' scalar ops
 * (_shift1, _from1), operation for operation. Every fixed-point source starts with it (fixed_common.c, the laws'
 * servo steps, fixed_statespace.c); it needs only <stdint.h> and <math.h> and the flag SL_FX_ANTI_WINDUP.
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
