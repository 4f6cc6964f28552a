/* The arm's native kernel: one macro step of dopri5 or RK4 in one C call (plant_fmu/native_kernel.py).
 *
 * The right-hand side is not written here: arm_rhs.h is generated at build time from
 * plant_fmu/arm_model.py by fmu_build/kernel_codegen.py (k_rates, k_details and the functions
 * they call). The integrators below mirror plant_fmu/ode_solvers.py (dopri5, rk4) and the clamp
 * of plant_fmu/arm_integration.py (arm_model.clamp_to_floor) line for line, in Python's order of
 * operations; the build compiles them with -ffp-contract=off and never fast-math
 * (fmu_build/kernel_build.py), so that every result is the Python's to the bit.
 *
 * A plain C ABI, no Python API: one library per platform serves every CPython. Each call returns
 * a status; anything but 0 means "redo this macro step in Python" (where the Python raises, or
 * may not agree), and the outputs are then not to be read:
 *   HK_PYTHON_RAISES  a division by zero, sqrt of a negative, cos/sin of an infinity, ** out of
 *                     its domain or overflowing: Python raises there, C would go on with inf/NaN;
 *   HK_STEP_FAILURE   dopri5's step count or step-size underflow (ode_solvers.StepFailure);
 *   HK_NON_FINITE     the end state is not finite (the Python reports it with its own numbers).
 */
#include <math.h>
#include <stddef.h>

#ifdef _WIN32
#define HK_EXPORT __declspec(dllexport)
#else
#define HK_EXPORT __attribute__((visibility("default")))
#endif

#define HK_PYTHON_RAISES 1
#define HK_STEP_FAILURE 2
#define HK_NON_FINITE 4
/* Where the rates and details at the end state start in a stepper's io array. */
#define HK_IO_DETAILS 10

/* The math functions. On Windows CPython calls the UCRT's (ucrtbase.dll), whose cos/sin/tanh/pow
 * are not MinGW's: the Python side hands the UCRT's over (hk_set_math) so that the kernel calls
 * the very functions the Python model calls. Elsewhere the C library's, as CPython's. */
typedef double (*hk_unary)(double);
typedef double (*hk_binary)(double, double);
#ifdef _WIN32
static hk_unary m_cos = cos, m_sin = sin, m_tanh = tanh, m_sqrt = sqrt;
static hk_binary m_pow = pow;
#else
#define m_cos cos
#define m_sin sin
#define m_tanh tanh
#define m_sqrt sqrt
#define m_pow pow
#endif

/* Python's float operations where they can raise: the result as C gives it, and a status bit
 * where Python would raise instead (the step is then redone in Python). */
static inline double hk_div(double a, double b, int *st)
{
    if (b == 0.0)
        *st |= HK_PYTHON_RAISES; /* ZeroDivisionError */
    return a / b;
}

static inline double hk_sqrt(double x, int *st)
{
    if (x < 0.0)
        *st |= HK_PYTHON_RAISES; /* math domain error (sqrt(-0.0) is -0.0, sqrt(nan) nan, as in Python) */
    return m_sqrt(x);
}

static inline double hk_cos(double x, int *st)
{
    if (isinf(x))
        *st |= HK_PYTHON_RAISES;
    return m_cos(x);
}

static inline double hk_sin(double x, int *st)
{
    if (isinf(x))
        *st |= HK_PYTHON_RAISES;
    return m_sin(x);
}

static inline double hk_tanh(double x, int *st)
{
    (void)st; /* math.tanh never raises */
    return m_tanh(x);
}

/* float.__pow__ (CPython's float_pow): 0 ** negative and negative ** non-integer raise, and so
 * does a finite ** finite that overflows; the special values agree with C99's pow. */
static inline double hk_pow(double a, double b, int *st)
{
    double r;
    if (isfinite(a) && isfinite(b)) {
        if ((a == 0.0 && b < 0.0) || (a < 0.0 && b != floor(b)))
            *st |= HK_PYTHON_RAISES;
    }
    r = m_pow(a, b);
    if (isinf(r) && isfinite(a) && isfinite(b) && a != 0.0)
        *st |= HK_PYTHON_RAISES; /* OverflowError */
    return r;
}

/* Python's max(a, b) and min(a, b): the first argument unless the second compares strictly
 * beyond it (so with a NaN, whichever comes first decides). */
static inline double hk_max2(double a, double b) { return b > a ? b : a; }
static inline double hk_min2(double a, double b) { return b < a ? b : a; }

/* The comparisons of the event-indicator variant (k_indicators): each stores its indicator,
 * left - right (whose sign is the outcome, up to the boundary itself), and returns the outcome. */
static inline int hk_z_lt(double *z, int k, double a, double b) { z[k] = a - b; return a < b; }
static inline int hk_z_gt(double *z, int k, double a, double b) { z[k] = a - b; return a > b; }
static inline int hk_z_le(double *z, int k, double a, double b) { z[k] = a - b; return a <= b; }
static inline int hk_z_ge(double *z, int k, double a, double b) { z[k] = a - b; return a >= b; }
static inline int hk_z_eq(double *z, int k, double a, double b) { z[k] = a - b; return a == b; }
static inline int hk_z_ne(double *z, int k, double a, double b) { z[k] = a - b; return a != b; }

#include "arm_rhs.h"

HK_EXPORT int hk_abi(void) { return 1; }
HK_EXPORT const char *hk_model_digest(void) { return HK_MODEL_DIGEST; }
HK_EXPORT const char *hk_parameter_names(void) { return HK_PARAMETER_NAMES; }
HK_EXPORT const char *hk_detail_names(void) { return HK_DETAIL_NAMES; }

/* Returns 1 where the kernel calls the functions given (Windows), 0 where it ignores them. */
HK_EXPORT int hk_set_math(void *cos_fn, void *sin_fn, void *tanh_fn, void *sqrt_fn, void *pow_fn)
{
#ifdef _WIN32
    if (!cos_fn || !sin_fn || !tanh_fn || !sqrt_fn || !pow_fn)
        return -1;
    m_cos = (hk_unary)cos_fn;
    m_sin = (hk_unary)sin_fn;
    m_tanh = (hk_unary)tanh_fn;
    m_sqrt = (hk_unary)sqrt_fn;
    m_pow = (hk_binary)pow_fn;
    return 1;
#else
    (void)cos_fn; (void)sin_fn; (void)tanh_fn; (void)sqrt_fn; (void)pow_fn;
    return 0;
#endif
}

/* One right-hand side (the tests compare it with the Python's): out[5] rates. */
HK_EXPORT int hk_rates(const double *P, const double *state, double i_valve, double tau_ext, double *out)
{
    int st = 0;
    k_rates(P, &st, state, i_valve, tau_ext, out);
    return st;
}

/* The rates and the details (HK_DETAIL_NAMES) at a state: out[5 + HK_DETAIL_COUNT]. */
HK_EXPORT int hk_details(const double *P, const double *state, double i_valve, double tau_ext, double *out)
{
    int st = 0;
    k_details(P, &st, state, i_valve, tau_ext, out);
    return st;
}

HK_EXPORT int hk_detail_count(void) { return HK_DETAIL_COUNT; }

/* The event indicators of a Model Exchange host: "label|scale key" of each, ';'-separated, in
 * the order hk_indicators writes them (one per comparison of the right-hand side). */
HK_EXPORT const char *hk_indicator_names(void) { return HK_INDICATOR_NAMES; }
HK_EXPORT int hk_indicator_count(void) { return HK_INDICATOR_COUNT; }

/* The rates (out[5], as hk_rates's) and every comparison's indicator, left - right, in
 * z[HK_INDICATOR_COUNT]; a comparison the state does not reach (a branch not taken, the right
 * operand of an `and` whose left is false) leaves NaN. */
HK_EXPORT int hk_indicators(const double *P, const double *state, double i_valve, double tau_ext, double *out, double *z)
{
    int st = 0, k;
    for (k = 0; k < HK_INDICATOR_COUNT; k++)
        z[k] = NAN;
    k_indicators(P, &st, state, i_valve, tau_ext, out, z);
    return st;
}

/* arm_integration.ArmIntegrator._clamp / arm_model.clamp_to_floor: 1 when it made a new state
 * (the Python's `y is y_new` is then false), the pressures each max(p, floor). */
static inline int clamp_to_floor(double *y, double floor_pa)
{
    if (y[2] >= floor_pa && y[3] >= floor_pa)
        return 0;
    y[2] = hk_max2(y[2], floor_pa);
    y[3] = hk_max2(y[3], floor_pa);
    return 1;
}

static inline int finite5(const double *y)
{
    return isfinite(y[0]) && isfinite(y[1]) && isfinite(y[2]) && isfinite(y[3]) && isfinite(y[4]);
}

/* The seconds of the accepted internal steps whose end state (after the clamp) has a chamber
 * at the cavitation floor, and at or above the relief setting: summed in the order of the
 * steps, as the Python integrators' on_accept callers sum them. */
static inline void count_limits(double dt, const double *y, double p_floor, double p_relief, double *cavitation,
                                double *relief)
{
    if (y[2] <= p_floor || y[3] <= p_floor)
        *cavitation += dt;
    if (y[2] >= p_relief || y[3] >= p_relief)
        *relief += dt;
}

/* After a macro step: the end state checked, the details at it written from io[HK_IO_DETAILS] on. */
static int finish(const double *P, const double *y, int want_details, double *io)
{
    int st = 0;
    if (!finite5(y))
        return HK_NON_FINITE;
    if (want_details) {
        k_details(P, &st, y, 0.0, 0.0, io + HK_IO_DETAILS);
    }
    return st;
}

/* ode_solvers.dopri5 with post_step = the clamp, over one macro step.
 * cfg: rtol, the five error floors, p_vapor (Pa, the clamp's floor), max_steps, want_details,
 * the relief setting (Pa).
 * io in: state[5], h (s), h_try (s), i_valve (mA), tau_ext (N.m);
 * io out: state[5], h_next (s), accepted, rejected, cavitation and relief seconds (count_limits),
 * then (want_details) rates[5] and the details. */
HK_EXPORT int hk_dopri5(const double *P, const double *cfg, double *io)
{
    const double rtol = cfg[0], floor0 = cfg[1], floor1 = cfg[2], floor2 = cfg[3], floor3 = cfg[4], floor4 = cfg[5];
    const double p_floor = cfg[6], max_steps = cfg[7], p_relief = cfg[9];
    const int want_details = cfg[8] != 0.0;
    const double h = io[5], h_try = io[6], i_valve = io[7], tau_ext = io[8];
    double y[5], yn[5], k1[5], k2[5], k3[5], k4[5], k5[5], k6[5], k7[5], s[5];
    double t = 0.0, dt_natural, dt, w1, w2, w3, w4, w5, w6, err, factor;
    double accepted = 0.0, rejected = 0.0, cavitation = 0.0, relief = 0.0;
    int st = 0, last, clamped, i;

    for (i = 0; i < 5; i++)
        y[i] = io[i];
    k_rates(P, &st, y, i_valve, tau_ext, k1);
    if (st)
        return st;
    dt_natural = hk_min2(h_try, h);
    for (;;) {
        if (accepted + rejected >= max_steps)
            return HK_STEP_FAILURE;
        last = t + dt_natural >= h * (1.0 - 1e-12);
        dt = last ? h - t : dt_natural;
        w1 = dt * DP_A21;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + w1 * k1[i];
        k_rates(P, &st, s, i_valve, tau_ext, k2);
        if (st)
            return st;
        w1 = dt * DP_A31; w2 = dt * DP_A32;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + w1 * k1[i] + w2 * k2[i];
        k_rates(P, &st, s, i_valve, tau_ext, k3);
        if (st)
            return st;
        w1 = dt * DP_A41; w2 = dt * DP_A42; w3 = dt * DP_A43;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + w1 * k1[i] + w2 * k2[i] + w3 * k3[i];
        k_rates(P, &st, s, i_valve, tau_ext, k4);
        if (st)
            return st;
        w1 = dt * DP_A51; w2 = dt * DP_A52; w3 = dt * DP_A53; w4 = dt * DP_A54;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + w1 * k1[i] + w2 * k2[i] + w3 * k3[i] + w4 * k4[i];
        k_rates(P, &st, s, i_valve, tau_ext, k5);
        if (st)
            return st;
        w1 = dt * DP_A61; w2 = dt * DP_A62; w3 = dt * DP_A63; w4 = dt * DP_A64; w5 = dt * DP_A65;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + w1 * k1[i] + w2 * k2[i] + w3 * k3[i] + w4 * k4[i] + w5 * k5[i];
        k_rates(P, &st, s, i_valve, tau_ext, k6);
        if (st)
            return st;
        w1 = dt * DP_B1; w2 = dt * DP_B3; w3 = dt * DP_B4; w4 = dt * DP_B5; w5 = dt * DP_B6;
        for (i = 0; i < 5; i++)
            yn[i] = y[i] + w1 * k1[i] + w2 * k3[i] + w3 * k4[i] + w4 * k5[i] + w5 * k6[i];
        k_rates(P, &st, yn, i_valve, tau_ext, k7);
        if (st)
            return st;
        w1 = dt * DP_E1; w2 = dt * DP_E3; w3 = dt * DP_E4; w4 = dt * DP_E5; w5 = dt * DP_E6; w6 = dt * DP_E7;
        /* max() over the five, in Python's order: the first stays unless a later one is greater. */
        err = fabs(w1 * k1[0] + w2 * k3[0] + w3 * k4[0] + w4 * k5[0] + w5 * k6[0] + w6 * k7[0]) / (rtol * (floor0 + fabs(yn[0])));
        err = hk_max2(err, fabs(w1 * k1[1] + w2 * k3[1] + w3 * k4[1] + w4 * k5[1] + w5 * k6[1] + w6 * k7[1]) / (rtol * (floor1 + fabs(yn[1]))));
        err = hk_max2(err, fabs(w1 * k1[2] + w2 * k3[2] + w3 * k4[2] + w4 * k5[2] + w5 * k6[2] + w6 * k7[2]) / (rtol * (floor2 + fabs(yn[2]))));
        err = hk_max2(err, fabs(w1 * k1[3] + w2 * k3[3] + w3 * k4[3] + w4 * k5[3] + w5 * k6[3] + w6 * k7[3]) / (rtol * (floor3 + fabs(yn[3]))));
        err = hk_max2(err, fabs(w1 * k1[4] + w2 * k3[4] + w3 * k4[4] + w4 * k5[4] + w5 * k6[4] + w6 * k7[4]) / (rtol * (floor4 + fabs(yn[4]))));

        if (err != err) /* NaN: reject and shrink hard */
            err = 1e10;
        if (err <= 1.0) {
            accepted += 1.0;
            factor = err == 0.0 ? 5.0 : hk_min2(5.0, 0.9 * hk_pow(err, -0.2, &st));
            for (i = 0; i < 5; i++)
                y[i] = yn[i];
            clamped = clamp_to_floor(y, p_floor);
            count_limits(dt, y, p_floor, p_relief, &cavitation, &relief);
            if (last) {
                /* A step cut short to land on h says nothing against the natural step size. */
                for (i = 0; i < 5; i++)
                    io[i] = y[i];
                io[5] = hk_max2(dt_natural, dt * factor);
                io[6] = accepted;
                io[7] = rejected;
                io[8] = cavitation;
                io[9] = relief;
                return st | finish(P, y, want_details, io);
            }
            if (clamped) {
                k_rates(P, &st, y, i_valve, tau_ext, k1); /* the rates at the clamped state */
                if (st)
                    return st;
            } else {
                for (i = 0; i < 5; i++)
                    k1[i] = k7[i];
            }
            t += dt;
            dt_natural = dt * factor;
        } else {
            rejected += 1.0;
            dt_natural = dt * hk_max2(0.2, 0.9 * hk_pow(err, -0.2, &st));
            if (dt_natural < 1e-14 * h)
                return HK_STEP_FAILURE;
        }
    }
}

/* ode_solvers.rk4 with post_step = the clamp.
 * cfg: substeps, p_vapor (Pa), want_details, the relief setting (Pa).
 * io in: state[5], h (s), i_valve (mA), tau_ext (N.m); io out: state[5], io[8] and io[9] the
 * cavitation and relief seconds (count_limits), then (want_details) rates[5] and the details. */
HK_EXPORT int hk_rk4(const double *P, const double *cfg, double *io)
{
    const double substeps = cfg[0], p_floor = cfg[1], p_relief = cfg[3];
    const int want_details = cfg[2] != 0.0;
    const double h = io[5], i_valve = io[6], tau_ext = io[7];
    const double dt = h / substeps, half = 0.5 * dt, sixth = dt / 6.0;
    double y[5], a[5], b[5], c[5], d[5], s[5], cavitation = 0.0, relief = 0.0;
    int st = 0, i;
    long n, count = (long)substeps;

    for (i = 0; i < 5; i++)
        y[i] = io[i];
    for (n = 0; n < count; n++) {
        k_rates(P, &st, y, i_valve, tau_ext, a);
        if (st)
            return st;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + half * a[i];
        k_rates(P, &st, s, i_valve, tau_ext, b);
        if (st)
            return st;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + half * b[i];
        k_rates(P, &st, s, i_valve, tau_ext, c);
        if (st)
            return st;
        for (i = 0; i < 5; i++)
            s[i] = y[i] + dt * c[i];
        k_rates(P, &st, s, i_valve, tau_ext, d);
        if (st)
            return st;
        for (i = 0; i < 5; i++)
            y[i] = y[i] + sixth * (a[i] + 2.0 * (b[i] + c[i]) + d[i]);
        clamp_to_floor(y, p_floor);
        count_limits(dt, y, p_floor, p_relief, &cavitation, &relief);
    }
    for (i = 0; i < 5; i++)
        io[i] = y[i];
    io[8] = cavitation;
    io[9] = relief;
    return finish(P, y, want_details, io);
}
