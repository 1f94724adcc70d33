/* A discrete state-space block x[k+1] = A x + B (e, ed), v = C x + D (e, ed) in 32-bit fixed point: the C twin of
 * codegen/fixed_ss.py (FixedBlock.output, FixedBlock.advance), operation for operation, on the integer operations of
 * fixed_ops.c (before it in the generated source). C99 only: no __int128.
 *
 * Each state x_i is an int32_t in its own Q format, each coefficient an int32_t in its own (the finest that holds
 * it); the terms of a row (n states, then e and ed) are the int64_t products shifted to the row's result format,
 * each clipped to +-2^60 (sl_fx_mul). A row is summed in chunks: at most SL_FX_CHUNK = 7 values of at most 2^60 in
 * one int64_t (7 * 2^60 < 2^63), the running sum clipped to +-2^60 between chunks (it then counts as one of the
 * next chunk's values), and the sum saturated to int32 once at the end (a saturation counts as an overflow). So
 * every order up to SL_FX_SS_MAX is summed without int64 overflow. */

#define SL_FX_CHUNK 7
#define SL_FX_SS_MAX 12

/* the sum of x[i] k[i] over i < n, term i shifted by s[i] (sl_fx_mul), in chunks of at most SL_FX_CHUNK values */
static inline int64_t sl_fx_dot(const int32_t *x, const int32_t *k, const int *s, int n)
{
    int64_t acc = 0;
    int i, held = 0;
    for (i = 0; i < n; ++i) {
        if (held == SL_FX_CHUNK) {
            acc = acc > SL_FX_BIG ? SL_FX_BIG : (acc < -SL_FX_BIG ? -SL_FX_BIG : acc);
            held = 1;
        }
        acc += sl_fx_mul(x[i], k[i], s[i]);
        ++held;
    }
    return acc;
}

/* saturated to int32, counting a saturation in *over */
static inline int32_t sl_fx_sat_count(int64_t v, int32_t *over)
{
    if (v > INT32_MAX || v < INT32_MIN) {
        ++*over;
    }
    return sl_fx_sat(v);
}

/* z <- (x, e, ed): an order-n block's state and its two inputs, the vector its rows multiply */
static inline void sl_fx_ss_stack(int32_t *z, const int32_t *x, int n, int32_t e, int32_t ed)
{
    int i;
    for (i = 0; i < n; ++i) {
        z[i] = x[i];
    }
    z[n] = e;
    z[n + 1] = ed;
}

/* v = C x + D (e, ed) of an order-n block: kc, sc the n + 2 coefficients and shifts (C, then D); *over counts the
 * output's saturations */
static inline int32_t sl_fx_ss_output(const int32_t *x, int n, int32_t e, int32_t ed, const int32_t *kc,
                                      const int *sc, int32_t *over)
{
    int32_t z[SL_FX_SS_MAX + 2];
    sl_fx_ss_stack(z, x, n, e, ed);
    return sl_fx_sat_count(sl_fx_dot(z, kc, sc, n + 2), over);
}

/* x <- A x + B (e, ed) of an order-n block: ka, sa row-major, n rows of n + 2 coefficients and shifts ([A B]);
 * over[i] counts state i's saturations */
static inline void sl_fx_ss_advance(int32_t *x, int n, int32_t e, int32_t ed, const int32_t *ka, const int *sa,
                                    int32_t *over)
{
    int32_t z[SL_FX_SS_MAX + 2];
    int i;
    sl_fx_ss_stack(z, x, n, e, ed);
    for (i = 0; i < n; ++i) {
        x[i] = sl_fx_sat_count(sl_fx_dot(z, ka + i * (n + 2), sa + i * (n + 2), n + 2), &over[i]);
    }
}
