/* The native core of the estimators; see kernel.h. Each function mirrors its numpy
 * reference operation by operation (the same expressions in the same order), so the two
 * agree to round-off; compile without floating-point contraction (-ffp-contract=off). One of
 * each: the EKF step (update_n, predict_n; numpy estimators/bank.py), the GLR signature bank
 * (glr_*; estimators/glr.py), the load-step and change tests on it (load_*, detect_*), the
 * second layer, and the one per-sample sequence, mnekf_sample (estimators/base.py), which the
 * online step, the replay and the estimator FMU all call.
 *
 * Every function works on filters of ns = STATES(f) states (5; one more, psi, with the shaft
 * identified; one more, 1/T1, last, with the motor identified); the per-filter functions are
 * inline and called with a literal ns, so that each size gets loops of a known length. */
#include <math.h>
#include <string.h>

#include "constants.h"
#include "kernel.h"
#include "zoh_closed_form.h"

enum { W1 = 0, W2 = 1, MS = 2, ML = 3, INV_T2 = 4, PSI = 5 };
/* the per-filter functions are inlined into their 5-, 6- and 7-state callers, so that each gets
 * loops of constant length (an ns known only at run time costs 10-15 % of a step) */
#if defined(__GNUC__) || defined(__clang__)
#define PER_SIZE static inline __attribute__((always_inline))
#else
#define PER_SIZE static inline
#endif
#define AT(r, c) ((r) * ns + (c))

/* The settings a build may fix (the embedded export, cosim/export/embedded.py, defines
 * MNEKF_FIXED_* from its scenario): each a constant there, so that what the scenario does
 * not use is compiled out and the loops get their length; otherwise read from the settings
 * at run time, as the Python extension and the estimator FMU do. */
#ifdef MNEKF_FIXED_JOINT
#define JOINT(f) ((void)(f), MNEKF_FIXED_JOINT)
#else
#define JOINT(f) ((f)->joint)
#endif
#ifdef MNEKF_FIXED_MOTOR
#define MOTOR(f) ((void)(f), MNEKF_FIXED_MOTOR)
#else
#define MOTOR(f) ((f)->motor)
#endif
/* STATES of the settings, SIZE of a state struct's states dimension (a bank's, a GLR bank's:
 * the same number) */
#if defined(MNEKF_FIXED_JOINT) && defined(MNEKF_FIXED_MOTOR)
#define STATES(f) ((void)(f), 5 + MNEKF_FIXED_JOINT + MNEKF_FIXED_MOTOR)
#define SIZE(s) ((void)(s), 5 + MNEKF_FIXED_JOINT + MNEKF_FIXED_MOTOR)
#else
#define STATES(f) ((f)->states)
#define SIZE(s) ((s)->states)
#endif
#ifdef MNEKF_FIXED_DISCRETISATION
#define DISCRETISATION(f) ((void)(f), MNEKF_FIXED_DISCRETISATION)
#else
#define DISCRETISATION(f) ((f)->discretisation)
#endif
#ifdef MNEKF_FIXED_OPENED /* the walk of 1/T2 opened (open_factor > 1) */
#define OPENED(f) ((void)(f), MNEKF_FIXED_OPENED)
#else
#define OPENED(f) ((f)->open_factor > 1)
#endif
#ifdef MNEKF_FIXED_DELAY
#define DELAY(f) ((void)(f), MNEKF_FIXED_DELAY)
#else
#define DELAY(f) ((f)->delay)
#endif
#ifdef MNEKF_FIXED_LAGGED /* a current loop (torque_lag > 0) */
#define LAGGED(f) ((void)(f), MNEKF_FIXED_LAGGED)
#else
#define LAGGED(f) ((f)->torque_lag > 0)
#endif
#ifdef MNEKF_FIXED_AVERAGED
#define AVERAGED(f) ((void)(f), MNEKF_FIXED_AVERAGED)
#else
#define AVERAGED(f) ((f)->averaged)
#endif
#ifdef MNEKF_FIXED_HOLDING /* members left behind held at weight 0 */
#define HOLDING(l) ((void)(l), MNEKF_FIXED_HOLDING)
#else
#define HOLDING(l) ((l)->hold)
#endif
#ifdef MNEKF_FIXED_DETECTING /* the change test */
#define DETECTING(e) ((void)(e), MNEKF_FIXED_DETECTING)
#else
#define DETECTING(e) ((e)->detection != 0)
#endif
#ifdef MNEKF_FIXED_LOAD_STEPS /* the load-step test */
#define STEP_TEST(e) ((void)(e), MNEKF_FIXED_LOAD_STEPS)
#else
#define STEP_TEST(e) ((e)->load_steps != 0)
#endif

static mnekf_real clip(mnekf_real value, mnekf_real lo, mnekf_real hi)
{
    /* comparisons are false for NaN: a NaN passes through and is caught by the check */
    if (value < lo) value = lo;
    if (value > hi) value = hi;
    return value;
}

/* 1/T1 of filter state x: the state's last entry where the motor is identified, else the known one */
static mnekf_real inverse_T1(const mnekf_filter *f, const mnekf_real *x)
{
    return MOTOR(f) ? x[STATES(f) - 1] : 1 / f->T1;
}

PER_SIZE void clip_parameters(const mnekf_filter *f, mnekf_real *x, int ns)
{
    x[INV_T2] = clip(x[INV_T2], f->lo, f->hi);
    if (JOINT(f)) x[PSI] = clip(x[PSI], f->psi_lo, f->psi_hi);
    if (MOTOR(f)) x[ns - 1] = clip(x[ns - 1], f->eta_lo, f->eta_hi);
}

/* P <- (P + P^T) / 2, in place: the sum is the same either way round, and a diagonal entry's
 * (x + x) / 2 is x. */
PER_SIZE void symmetrise(mnekf_real *P, int ns)
{
    for (int r = 0; r < ns; r++)
        for (int c = r + 1; c < ns; c++)
            P[AT(r, c)] = P[AT(c, r)] = (P[AT(r, c)] + P[AT(c, r)]) / 2;
}

/* Measurement update with C = [1 0 0 0 0 ...], Joseph form without its products by 0 and 1
 * (see FilterBank.update): A = P - K p^T, P = A + (R K - A e1) K^T, p = row 0 of P. */
PER_SIZE void update_n(const mnekf_filter *f, mnekf_real *x, mnekf_real *P, mnekf_real y, mnekf_real *innovation, mnekf_real *S,
                            mnekf_real *K, int ns)
{
    mnekf_real p[MNEKF_MAX_STATES], A[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    for (int j = 0; j < ns; j++) p[j] = P[AT(W1, j)];
    const mnekf_real s = p[W1] + f->R;
    for (int j = 0; j < ns; j++) K[j] = p[j] / s;
    const mnekf_real nu = y - x[W1];
    for (int j = 0; j < ns; j++) x[j] += K[j] * nu;
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++)
            A[AT(r, c)] = P[AT(r, c)] - K[r] * p[c];
    for (int r = 0; r < ns; r++) {
        const mnekf_real g = f->R * K[r] - A[AT(r, W1)];
        for (int c = 0; c < ns; c++)
            P[AT(r, c)] = A[AT(r, c)] + g * K[c];
    }
    symmetrise(P, ns);
    clip_parameters(f, x, ns);
    *innovation = nu;
    *S = s;
}

static void update_one(const mnekf_filter *f, mnekf_real *x, mnekf_real *P, mnekf_real y, mnekf_real *innovation, mnekf_real *S,
                       mnekf_real *K)
{
    if (STATES(f) == 7) update_n(f, x, P, y, innovation, S, K, 7);
    else if (STATES(f) == 6) update_n(f, x, P, y, innovation, S, K, 6);
    else update_n(f, x, P, y, innovation, S, K, 5);
}

/* One Euler step of h (Eq. 8-9): x <- x + h f(x, u), F = I + h J(x). Five states only. */
static void euler(const mnekf_filter *f, mnekf_real *x, mnekf_real u, mnekf_real h, mnekf_real *F)
{
    const int ns = 5;
    memset(F, 0, 25 * sizeof(mnekf_real));
    for (int i = 0; i < 5; i++) F[AT(i, i)] = 1;
    F[AT(W1, MS)] = -h / f->T1;
    F[AT(MS, W1)] = h / f->Tc;
    F[AT(MS, W2)] = -h / f->Tc;
    const mnekf_real theta = x[INV_T2], ms = x[MS];
    F[AT(W2, MS)] = h * theta;
    F[AT(W2, ML)] = -F[AT(W2, MS)];
    F[AT(W2, INV_T2)] = h * (ms - x[ML]);
    const mnekf_real w1 = x[W1], w2 = x[W2];
    x[W1] = w1 + (h / f->T1) * (u - ms);
    x[W2] = w2 + F[AT(W2, INV_T2)] * theta;
    x[MS] = ms + (h / f->Tc) * (w1 - w2);
}

PER_SIZE void matmul(const mnekf_real *A, const mnekf_real *B, mnekf_real *out, int ns)
{
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++) {
            mnekf_real sum = 0;
            for (int k = 0; k < ns; k++) sum += A[AT(r, k)] * B[AT(k, c)];
            out[AT(r, c)] = sum;
        }
}

/* Exact zero-order hold: z = [w1, w2, ms, mL, me], rows w1..ms of expm(M Ts) z, and the
 * Jacobian with the column d expm(M Ts)/d theta z for 1/T2 (and d expm(M Ts)/d psi z for
 * psi with the shaft identified, d expm(M Ts)/d eta z for 1/T1 with the motor). */
PER_SIZE void zoh(const mnekf_filter *f, mnekf_real *x, mnekf_real u, mnekf_real *F, int ns)
{
    mnekf_real phi[15], dphi[15], dpsi[15], deta[15];
    if (MOTOR(f)) {
        const mnekf_real T1 = 1 / x[ns - 1];
        if (JOINT(f)) zoh_blocks_joint_T1(x[INV_T2], x[PSI], T1, f->Ts, phi, dphi, dpsi, deta);
        else zoh_blocks_T1(x[INV_T2], T1, f->Tc, f->Ts, phi, dphi, deta);
    } else if (JOINT(f)) {
        zoh_blocks_joint(x[INV_T2], x[PSI], f->T1, f->Ts, phi, dphi, dpsi);
    } else {
        zoh_blocks(x[INV_T2], f->T1, f->Tc, f->Ts, phi, dphi);
    }
    const mnekf_real z[5] = {x[W1], x[W2], x[MS], x[ML], u};
    mnekf_real next[3];
    for (int r = 0; r < 3; r++) {
        mnekf_real sum = 0, dsum = 0;
        for (int j = 0; j < 5; j++) {
            sum += phi[r * 5 + j] * z[j];
            dsum += dphi[r * 5 + j] * z[j];
        }
        next[r] = sum;
        for (int c = 0; c < 4; c++) F[AT(r, c)] = phi[r * 5 + c];
        F[AT(r, INV_T2)] = dsum;
        if (JOINT(f)) {
            mnekf_real psum = 0;
            for (int j = 0; j < 5; j++) psum += dpsi[r * 5 + j] * z[j];
            F[AT(r, PSI)] = psum;
        }
        if (MOTOR(f)) {
            mnekf_real esum = 0;
            for (int j = 0; j < 5; j++) esum += deta[r * 5 + j] * z[j];
            F[AT(r, ns - 1)] = esum;
        }
    }
    for (int r = ML; r < ns; r++) /* the rows of w1, w2 and ms are whole; the others the identity's */
        for (int c = 0; c < ns; c++) F[AT(r, c)] = r == c ? 1 : 0;
    for (int r = 0; r < 3; r++) x[r] = next[r];
}

/* The discrete step x <- f_d(x, u) and its Jacobian F (TwoMassModel.transition). */
PER_SIZE void transition(const mnekf_filter *f, mnekf_real *x, mnekf_real u, mnekf_real *F, int ns)
{
    if (DISCRETISATION(f) == MNEKF_ZOH) {
        zoh(f, x, u, F, ns);
    } else if (DISCRETISATION(f) == MNEKF_SUBSTEPS) {
        const mnekf_real h = f->Ts / (mnekf_real)f->substeps;
        mnekf_real Fs[25], chained[25];
        euler(f, x, u, h, F);
        for (int s = 1; s < f->substeps; s++) {
            euler(f, x, u, h, Fs);
            matmul(Fs, F, chained, 5);
            memcpy(F, chained, sizeof chained);
        }
    } else {
        euler(f, x, u, f->Ts, F);
    }
}

/* out <- F A F^T, symmetrised, for a Jacobian F whose rows from mL on are the identity's (every
 * discretisation's: only w1, w2 and ms move with the other states). The products by those
 * rows' zeros and ones are left out: for finite values that is the full product's every bit. */
PER_SIZE void congruence(const mnekf_real *F, const mnekf_real *A, mnekf_real *out, int ns)
{
    mnekf_real T[MNEKF_MAX_STATES * MNEKF_MAX_STATES]; /* F A */
    for (int r = 0; r < ML; r++)
        for (int c = 0; c < ns; c++) {
            mnekf_real sum = 0;
            for (int k = 0; k < ns; k++) sum += F[AT(r, k)] * A[AT(k, c)];
            T[AT(r, c)] = sum;
        }
    for (int r = ML; r < ns; r++)
        for (int c = 0; c < ns; c++) T[AT(r, c)] = A[AT(r, c)];
    for (int r = 0; r < ns; r++) {
        for (int c = 0; c < ML; c++) {
            mnekf_real sum = 0;
            for (int k = 0; k < ns; k++) sum += T[AT(r, k)] * F[AT(c, k)];
            out[AT(r, c)] = sum;
        }
        for (int c = ML; c < ns; c++) out[AT(r, c)] = T[AT(r, c)];
    }
    symmetrise(out, ns);
}

/* Prediction (Eq. 8-10): x <- f_d(x, u), P <- F P F^T + D Q D, symmetrised, parameters clipped;
 * Q[mL, mL] is q_load (the load-step test's walk for this filter), D the opening's sqrt(g) at
 * 1/T2's row and column (1 elsewhere), F the Jacobian used. */
PER_SIZE void predict_n(const mnekf_filter *f, mnekf_real *x, mnekf_real *P, mnekf_real u, mnekf_real q_load,
                        mnekf_real open, mnekf_real *F, int ns)
{
    mnekf_real Pn[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    transition(f, x, u, F, ns);
    congruence(F, P, Pn, ns);
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++) {
            const int i = AT(r, c);
            mnekf_real q = i == AT(ML, ML) ? q_load : f->Q[i];
            if (open != 1) { /* row's factor, then column's: estimators.opening.opened_Q */
                if (r == INV_T2) q *= open;
                if (c == INV_T2) q *= open;
            }
            P[i] = Pn[i] + q;
        }
    clip_parameters(f, x, ns);
}

static void predict_one(const mnekf_filter *f, mnekf_real *x, mnekf_real *P, mnekf_real u, mnekf_real q_load,
                        mnekf_real open, mnekf_real *F)
{
    if (STATES(f) == 7) predict_n(f, x, P, u, q_load, open, F, 7);
    else if (STATES(f) == 6) predict_n(f, x, P, u, q_load, open, F, 6);
    else predict_n(f, x, P, u, q_load, open, F, 5);
}

/* The opening's part of P (estimators.opening.excess_update): E <- (I - K C) E (I - K C)^T, as the
 * Joseph update of update_n with R = 0. */
PER_SIZE void excess_update_n(mnekf_real *E, const mnekf_real *K, int ns)
{
    mnekf_real A[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++)
            A[AT(r, c)] = E[AT(r, c)] - K[r] * E[AT(W1, c)];
    for (int r = 0; r < ns; r++) {
        const mnekf_real g = -A[AT(r, W1)];
        for (int c = 0; c < ns; c++)
            E[AT(r, c)] = A[AT(r, c)] + g * K[c];
    }
    symmetrise(E, ns);
}

/* ... and its prediction (estimators.opening.excess_predict): E <- F E F^T, symmetrised, plus
 * D Q D - Q, the walk of 1/T2 the opening adds (open = sqrt(g) at 1/T2's row and column). */
PER_SIZE void excess_predict_n(const mnekf_filter *f, mnekf_real *E, const mnekf_real *F, mnekf_real open, int ns)
{
    mnekf_real En[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    congruence(F, E, En, ns);
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++) {
            const int i = AT(r, c);
            const mnekf_real q = f->Q[i];
            mnekf_real opened = q;
            if (r == INV_T2) opened *= open;
            if (c == INV_T2) opened *= open;
            E[i] = En[i] + (opened - q);
        }
}

/* -- the first layer ------------------------------------------------------------ */

/* Filter i of a bank: its x, P, x0 and K, F. */
#define X_OF(b, i) ((b)->x + (long)SIZE(b) * (i))
#define P_OF(b, i) ((b)->P + (long)SIZE(b) * SIZE(b) * (i))

#define E_OF(b, i) ((b)->E + (long)SIZE(b) * SIZE(b) * (i))

static void update_filter(const mnekf_filter *f, mnekf_bank *b, int i, mnekf_real y)
{
    mnekf_real *K = b->K + (long)SIZE(b) * i;
    update_one(f, X_OF(b, i), P_OF(b, i), y, b->innovation + i, b->S + i, K);
    if (OPENED(f)) {
        if (STATES(f) == 7) excess_update_n(E_OF(b, i), K, 7);
        else if (STATES(f) == 6) excess_update_n(E_OF(b, i), K, 6);
        else excess_update_n(E_OF(b, i), K, 5);
    }
}

/* The opening of filter i's walk of 1/T2 for this prediction (estimators.opening: advance_age, walk_scale):
 * its age starts once the posterior P[1/T2] is below open_informed of P0, g from the age into
 * b->walk, the age one more; returns sqrt(g). Called only with an opening (OPENED: open_factor
 * above 1, which a zeroed struct's is not). */
static mnekf_real open_walk(const mnekf_filter *f, mnekf_bank *b, int i)
{
    const int ns = STATES(f), theta = AT(INV_T2, INV_T2);
    mnekf_real age = b->age[i];
    if (age < 0 && P_OF(b, i)[theta] < f->open_informed * f->P0[theta]) age = 0;
    const mnekf_real N = (mnekf_real)f->open_samples;
    const mnekf_real g = age < N ? f->open_factor
                         : age < 2 * N ? f->open_factor - (f->open_factor - 1) * (age - N) / N
                                       : 1;
    b->walk[i] = g;
    b->age[i] = age < 0 ? age : age + 1;
    return mnekf_sqrt(g);
}

static void predict_filter(const mnekf_filter *f, mnekf_bank *b, int i, mnekf_real u, mnekf_real q_load)
{
    const mnekf_real open = OPENED(f) ? open_walk(f, b, i) : 1;
    mnekf_real *F = b->F + (long)SIZE(b) * SIZE(b) * i;
    predict_one(f, X_OF(b, i), P_OF(b, i), u, q_load, open, F);
    if (OPENED(f)) {
        if (STATES(f) == 7) excess_predict_n(f, E_OF(b, i), F, open, 7);
        else if (STATES(f) == 6) excess_predict_n(f, E_OF(b, i), F, open, 6);
        else excess_predict_n(f, E_OF(b, i), F, open, 5);
    }
}

/* The Cholesky factorisation exists exactly for positive definite matrices. */
PER_SIZE int positive_definite(const mnekf_real *A, int ns)
{
    mnekf_real L[MNEKF_MAX_STATES * MNEKF_MAX_STATES]; /* each entry written before it is read */
    for (int j = 0; j < ns; j++) {
        mnekf_real d = A[AT(j, j)];
        for (int k = 0; k < j; k++) d -= L[AT(j, k)] * L[AT(j, k)];
        if (!(d > 0)) return 0;
        L[AT(j, j)] = mnekf_sqrt(d);
        for (int i = j + 1; i < ns; i++) {
            mnekf_real v = A[AT(i, j)];
            for (int k = 0; k < j; k++) v -= L[AT(i, k)] * L[AT(j, k)];
            L[AT(i, j)] = v / L[AT(j, j)];
        }
    }
    return 1;
}

PER_SIZE int check_n(const mnekf_real *x, const mnekf_real *P, int ns)
{
    for (int i = 0; i < ns; i++)
        if (!isfinite(x[i])) return MNEKF_NOT_FINITE;
    for (int i = 0; i < ns * ns; i++)
        if (!isfinite(P[i])) return MNEKF_NOT_FINITE;
    return positive_definite(P, ns) ? MNEKF_OK : MNEKF_NOT_POSITIVE_DEFINITE;
}

int mnekf_bank_check(const mnekf_filter *f, const mnekf_bank *b, int *reason)
{
    for (int i = 0; i < b->filters; i++) {
        const int status = STATES(f) == 7   ? check_n(X_OF(b, i), P_OF(b, i), 7)
                           : STATES(f) == 6 ? check_n(X_OF(b, i), P_OF(b, i), 6)
                                            : check_n(X_OF(b, i), P_OF(b, i), 5);
        if (status != MNEKF_OK) {
            *reason = status;
            return i;
        }
    }
    *reason = MNEKF_OK;
    return -1;
}

/* Filter i back to its initial parameters (1/T2, and psi and 1/T1 where identified) and P0. */
static void reset_filter(const mnekf_filter *f, mnekf_bank *b, int i)
{
    const int ns = STATES(f);
    for (int j = INV_T2; j < ns; j++) X_OF(b, i)[j] = b->x0[(long)ns * i + j];
    memcpy(P_OF(b, i), f->P0, (size_t)(ns * ns) * sizeof(mnekf_real));
    if (OPENED(f)) { /* the opening starts again, with no part of P yet */
        b->age[i] = -1;
        memset(E_OF(b, i), 0, (size_t)(ns * ns) * sizeof(mnekf_real));
    }
}

void mnekf_bank_update(const mnekf_filter *f, mnekf_bank *b, const mnekf_real *y)
{
    for (int i = 0; i < b->filters; i++) update_filter(f, b, i, y[i]);
}

void mnekf_bank_predict(const mnekf_filter *f, mnekf_bank *b, const mnekf_real *u, const mnekf_real *q_load)
{
    const mnekf_real q = f->Q[STATES(f) * ML + ML];
    for (int i = 0; i < b->filters; i++) predict_filter(f, b, i, u[i], q_load ? q_load[i] : q);
}

void mnekf_bank_reset(const mnekf_filter *f, mnekf_bank *b, const unsigned char *mask)
{
    for (int i = 0; i < b->filters; i++)
        if (mask[i]) reset_filter(f, b, i);
}

/* -- GLR signature banks (estimators/glr.py) --------------------------------------- */

/* hypothesis h of filter i: D at (i slots + h) columns states, a and applied at (...) columns,
 * J at (...) columns^2; the ring's sample t: rho at ((i ring + t) slots + h) columns */
#define SLOT(g, i, h) ((long)(i) * (g)->slots + (h))
#define G_D(g, i, h) ((g)->D + SLOT(g, i, h) * (g)->columns * SIZE(g))
#define G_A(g, i, h) ((g)->a + SLOT(g, i, h) * (g)->columns)
#define G_APPLIED(g, i, h) ((g)->applied + SLOT(g, i, h) * (g)->columns)
#define G_J(g, i, h) ((g)->J + SLOT(g, i, h) * (g)->columns * (g)->columns)
#define G_RHO(g, i, t, h) ((g)->rho + (((long)(i) * (g)->ring + (t)) * (g)->slots + (h)) * (g)->columns)

static void glr_clear_slot(const mnekf_glr *g, int i, int h)
{
    const long C = g->columns;
    memset(G_D(g, i, h), 0, (size_t)(C * SIZE(g)) * sizeof(mnekf_real));
    memset(G_A(g, i, h), 0, (size_t)C * sizeof(mnekf_real));
    memset(G_APPLIED(g, i, h), 0, (size_t)C * sizeof(mnekf_real));
    memset(G_J(g, i, h), 0, (size_t)(C * C) * sizeof(mnekf_real));
    g->used[SLOT(g, i, h)] = 0;
    g->onset[SLOT(g, i, h)] = -1;
}

/* Every hypothesis of filter i ends. */
static void glr_clear(const mnekf_glr *g, int i)
{
    for (int h = 0; h < g->slots; h++) glr_clear_slot(g, i, h);
}

static int glr_following(const mnekf_glr *g, int i)
{
    for (int h = 0; h < g->slots; h++)
        if (g->onset[SLOT(g, i, h)] >= 0) return 1;
    return 0;
}

/* Hypothesis h of filter i begins at onset with the q columns of E (q x states). */
static void glr_begin(const mnekf_glr *g, int i, int h, const mnekf_real *E, int q, long onset)
{
    glr_clear_slot(g, i, h);
    memcpy(G_D(g, i, h), E, (size_t)(q * SIZE(g)) * sizeof(mnekf_real));
    g->used[SLOT(g, i, h)] = (mnekf_real)q;
    g->onset[SLOT(g, i, h)] = (mnekf_real)onset;
}

/* The sums on the prior innovation eps (variance S) of filter i, the corrections already
 * applied added back; the projections kept in the ring (SignatureBank.accumulate). */
static void glr_accumulate(const mnekf_glr *g, int i, long sample, mnekf_real eps, mnekf_real S)
{
    const int C = g->columns, ns = SIZE(g);
    const long t = g->ring ? sample % g->ring : 0;
    for (int h = 0; h < g->slots; h++) {
        mnekf_real *kept = g->ring ? G_RHO(g, i, t, h) : NULL;
        const int q = (int)g->used[SLOT(g, i, h)];
        if (g->onset[SLOT(g, i, h)] < 0) {
            if (kept) memset(kept, 0, (size_t)C * sizeof(mnekf_real));
            continue;
        }
        const mnekf_real *D = G_D(g, i, h), *applied = G_APPLIED(g, i, h);
        mnekf_real *a = G_A(g, i, h), *J = G_J(g, i, h), rho[MNEKF_MAX_COLUMNS];
        mnekf_real restored = eps;
        for (int c = 0; c < q; c++) {
            rho[c] = D[c * ns + W1];
            restored = restored + rho[c] * applied[c];
        }
        const mnekf_real w = restored / S;
        for (int c = 0; c < q; c++) {
            a[c] += rho[c] * w;
            for (int d = 0; d < q; d++) J[c * C + d] += rho[c] * rho[d] / S;
        }
        if (kept) {
            memset(kept, 0, (size_t)C * sizeof(mnekf_real));
            memcpy(kept, rho, (size_t)q * sizeof(mnekf_real));
        }
    }
    if (g->ring) {
        g->eps[(long)i * g->ring + t] = eps;
        g->S[(long)i * g->ring + t] = S;
    }
}

/* D <- (I - K C) D for filter i's hypotheses. */
static void glr_through_update(const mnekf_glr *g, int i, const mnekf_real *K)
{
    const int ns = SIZE(g);
    for (int h = 0; h < g->slots; h++) {
        if (g->onset[SLOT(g, i, h)] < 0) continue;
        mnekf_real *D = G_D(g, i, h);
        const int q = (int)g->used[SLOT(g, i, h)];
        for (int c = 0; c < q; c++) {
            const mnekf_real rho = D[c * ns + W1];
            for (int j = 0; j < ns; j++) D[c * ns + j] -= K[j] * rho;
        }
    }
}

/* D <- F D for filter i's hypotheses. Rows mL.. of F are unit rows (random walks, every
 * discretisation): those entries of D stay as they are, exactly what the product gives; the
 * others are summed in the order of the states, as the numpy reference sums them. */
static void glr_through_prediction(const mnekf_glr *g, int i, const mnekf_real *F)
{
    const int ns = SIZE(g);
    for (int h = 0; h < g->slots; h++) {
        if (g->onset[SLOT(g, i, h)] < 0) continue;
        mnekf_real *D = G_D(g, i, h);
        const int q = (int)g->used[SLOT(g, i, h)];
        for (int c = 0; c < q; c++) {
            mnekf_real v[MNEKF_MAX_STATES], *d = D + c * ns;
            for (int k = 0; k < ns; k++) v[k] = d[k]; /* a few values: no call to memcpy */
            for (int r = 0; r < ML; r++) d[r] = F[AT(r, 0)] * v[0];
            for (int k = 1; k < ns; k++)
                for (int r = 0; r < ML; r++) d[r] += F[AT(r, k)] * v[k];
        }
    }
}

/* J = L diag(d) L^T and y = L^-1 a of a q x q information matrix in the column order p (its
 * leading dimension C), Crout's order as glr._ldl: a pivot not positive leaves its column out. */
typedef struct {
    mnekf_real L[MNEKF_MAX_COLUMNS * MNEKF_MAX_COLUMNS], d[MNEKF_MAX_COLUMNS], y[MNEKF_MAX_COLUMNS];
} ldl_factor;

static void ldl(const mnekf_real *J, const mnekf_real *a, int C, const int *p, int q, ldl_factor *out)
{
    mnekf_real W[MNEKF_MAX_COLUMNS * MNEKF_MAX_COLUMNS];
    const int M = MNEKF_MAX_COLUMNS;
    for (int j = 0; j < q; j++) {
        mnekf_real dj = J[p[j] * C + p[j]], yj = a[p[j]];
        out->L[j * M + j] = 1;
        for (int k = 0; k < j; k++) {
            mnekf_real w = J[p[j] * C + p[k]];
            for (int m = 0; m < k; m++) w = w - out->L[k * M + m] * W[j * M + m];
            W[j * M + k] = w;
            out->L[j * M + k] = out->d[k] > 0 ? w / out->d[k] : 0;
            dj = dj - out->L[j * M + k] * w;
            yj = yj - out->L[j * M + k] * out->y[k];
        }
        out->d[j] = dj;
        out->y[j] = yj;
    }
}

/* lambda of column `tested` of hypothesis h of filter i, every other column in use a
 * nuisance (SignatureBank.statistic); 0 for a free slot. */
static mnekf_real glr_statistic(const mnekf_glr *g, int i, int h, int tested)
{
    const int q = (int)g->used[SLOT(g, i, h)];
    if (q <= tested) return 0;
    int p[MNEKF_MAX_COLUMNS], n = 0; /* its first q entries written below, the only ones read */
    for (int c = 0; c < q; c++)
        if (c != tested) p[n++] = c;
    p[n] = tested;
    ldl_factor f;
    ldl(G_J(g, i, h), G_A(g, i, h), g->columns, p, q, &f);
    const mnekf_real y = f.y[q - 1], d = f.d[q - 1];
    return d > 0 ? y * y / d : 0;
}

/* The jumps beta = J^-1 a and their covariance J^-1 (q x q, leading dimension
 * MNEKF_MAX_COLUMNS) of hypothesis h of filter i (SignatureBank.estimate); returns q. */
static int glr_estimate(const mnekf_glr *g, int i, int h, mnekf_real *beta, mnekf_real *cov)
{
    const int q = (int)g->used[SLOT(g, i, h)], M = MNEKF_MAX_COLUMNS;
    int p[MNEKF_MAX_COLUMNS] = {0};
    for (int c = 0; c < q; c++) p[c] = c;
    ldl_factor f;
    ldl(G_J(g, i, h), G_A(g, i, h), g->columns, p, q, &f);
    /* G's entries on and below the diagonal are written before they are read, the others never read */
    mnekf_real inv_d[MNEKF_MAX_COLUMNS], G[MNEKF_MAX_COLUMNS * MNEKF_MAX_COLUMNS];
    for (int k = 0; k < q; k++) inv_d[k] = f.d[k] > 0 ? 1 / f.d[k] : 0;
    for (int j = 0; j < q; j++) { /* G = L^-1 */
        G[j * M + j] = 1;
        for (int r = j + 1; r < q; r++) {
            mnekf_real s = 0;
            for (int k = j; k < r; k++) s = s + f.L[r * M + k] * G[k * M + j];
            G[r * M + j] = -s;
        }
    }
    for (int r = 0; r < q; r++) {
        mnekf_real b = 0;
        for (int k = r; k < q; k++) b = b + G[k * M + r] * (f.y[k] * inv_d[k]);
        beta[r] = b;
        for (int c = 0; c < q; c++) {
            mnekf_real v = 0;
            for (int k = r > c ? r : c; k < q; k++) v = v + G[k * M + r] * (inv_d[k] * G[k * M + c]);
            cov[r * M + c] = v;
        }
    }
    return q;
}

/* A jump found and corrected in another bank: its signature now, the correction it took, its
 * onset, the sample it was found at, its projections kept (ring entries, stride apart), and
 * the age a hypothesis must have had at its onset to take it. */
typedef struct {
    const mnekf_real *D;
    mnekf_real applied;
    long onset, sample;
    const mnekf_real *rho;
    long stride;
    long min_age;
} glr_column;

/* The jump enters the hypotheses of filter i at least min_age old at its onset as a nuisance
 * column, its sums from max(k0, onset) to the sample from the ring; a hypothesis with no
 * column free ends (SignatureBank.add_column). */
static void glr_add_column(const mnekf_glr *g, int i, const glr_column *col)
{
    const int C = g->columns, ns = SIZE(g);
    for (int h = 0; h < g->slots; h++) {
        const mnekf_real onset = g->onset[SLOT(g, i, h)];
        if (onset < 0 || (mnekf_real)col->onset - onset < (mnekf_real)col->min_age) continue;
        const int c = (int)g->used[SLOT(g, i, h)];
        if (c == C) {
            glr_clear_slot(g, i, h);
            continue;
        }
        mnekf_real *a = G_A(g, i, h), *J = G_J(g, i, h);
        const mnekf_real *applied = G_APPLIED(g, i, h);
        for (long k = (long)onset > col->onset ? (long)onset : col->onset; k <= col->sample; k++) {
            const long t = k % g->ring;
            mnekf_real *rho = G_RHO(g, i, t, h);
            const mnekf_real r_new = col->rho[t * col->stride], S = g->S[(long)i * g->ring + t];
            mnekf_real restored = g->eps[(long)i * g->ring + t];
            for (int j = 0; j < c; j++) restored = restored + rho[j] * applied[j];
            a[c] += r_new * (restored / S);
            for (int j = 0; j < c; j++) {
                J[j * C + c] += rho[j] * r_new / S;
                J[c * C + j] = J[j * C + c];
            }
            J[c * C + c] += r_new * r_new / S;
            rho[c] = r_new;
        }
        memcpy(G_D(g, i, h) + c * ns, col->D, (size_t)ns * sizeof(mnekf_real));
        G_APPLIED(g, i, h)[c] = col->applied;
        g->used[SLOT(g, i, h)] = (mnekf_real)(c + 1);
    }
}

/* The direction of a jump of 1/T2 at filter i's state (TwoMassModel.theta_jump): psi =
 * (1/T1 + theta)/Tc moves with theta at a fixed shaft. */
static void theta_jump(const mnekf_estimator *e, int i, mnekf_real *E)
{
    const mnekf_filter *f = e->filter;
    const mnekf_real *x = X_OF(&e->bank, i);
    E[INV_T2] = 1;
    if (JOINT(f)) E[PSI] = x[PSI] / (inverse_T1(f, x) + x[INV_T2]);
}

/* -- the change test (estimators/changes.py) -------------------------------------- */

#define THETA 0   /* the tested column: the jump of 1/T2 (the mL jump at the onset is column 1) */

static void detect_clear(mnekf_estimator *e, int r)
{
    for (int j = 0; j < e->members; j++) glr_clear(&e->detector.glr, e->members * r + j);
    e->detector.seen[r] = -1;
}

/* An announced reset of run r: its hypotheses start again and the test waits for T2 to settle
 * again (ChangeDetector.restart). */
static void detect_restart(mnekf_estimator *e, int r)
{
    detect_clear(e, r);
    e->detector.T2_checked[r] = 0;
    e->detector.calm[r] = 0;
    e->detector.settled[r] = 0;
}

/* Every settled_check samples, whether run r's fused T2 moved by less than settled_within of
 * itself since the last check; settled_checks such checks in a row and the run's test may arm,
 * until a reset (ChangeDetector._check_settled). */
static void detect_check_settled(mnekf_estimator *e, int r)
{
    const mnekf_detection *d = e->detection;
    mnekf_detector *det = &e->detector;
    if (e->sample % d->settled_check != 0) return;
    const mnekf_real T2 = det->T2_last[r], before = det->T2_checked[r];
    det->calm[r] = before > 0 && mnekf_fabs(T2 - before) < d->settled_within * T2 ? det->calm[r] + 1 : 0;
    det->T2_checked[r] = T2;
    if (det->calm[r] >= (mnekf_real)d->settled_checks) det->settled[r] = 1;
}

/* Hypothesis h of run r: the onset the run's members follow it from, -1 none. */
static mnekf_real detect_start(const mnekf_estimator *e, int r, int h)
{
    const mnekf_glr *g = &e->detector.glr;
    mnekf_real start = -1;
    for (int j = 0; j < e->members; j++) {
        const mnekf_real onset = g->onset[SLOT(g, e->members * r + j, h)];
        if (onset > start) start = onset;
    }
    return start;
}

/* Hypothesis h of run r: a jump of 1/T2 and of the load between the previous sample and this one. */
static void detect_begin(mnekf_estimator *e, int r, int h)
{
    const mnekf_filter *f = e->filter;
    const int ns = STATES(f);
    for (int j = 0; j < e->members; j++) {
        const int i = e->members * r + j;
        mnekf_real E[2 * MNEKF_MAX_STATES] = {0};
        theta_jump(e, i, E + THETA * ns);
        E[ns + ML] = 1;
        glr_begin(&e->detector.glr, i, h, E, 2, e->sample);
    }
    e->detector.start_T2[(long)r * e->detector.slots + h] = e->detector.T2_last[r];
    e->detector.confounded[(long)r * e->detector.slots + h] = 0;
}

/* Member i's estimated jump of 1/T2 at hypothesis h, nu D[1/T2]. */
static mnekf_real jump_of_theta(const mnekf_glr *g, int i, int h)
{
    mnekf_real beta[MNEKF_MAX_COLUMNS], cov[MNEKF_MAX_COLUMNS * MNEKF_MAX_COLUMNS];
    glr_estimate(g, i, h, beta, cov);
    return G_D(g, i, h)[THETA * SIZE(g) + INV_T2] * beta[THETA];
}

/* Whether hypothesis h of run r is old enough, not confounded with an ambiguous load step, and
 * its every jump of 1/T2 within reopen_within of the member's 1/T2 (a large change is for the
 * test to call). */
static int detect_small(const mnekf_estimator *e, int r, int h, mnekf_real start)
{
    const mnekf_glr *g = &e->detector.glr;
    if ((mnekf_real)e->sample - start < (mnekf_real)e->detection->reopen_after
        || e->detector.confounded[(long)r * e->detector.slots + h] != 0)
        return 0;
    for (int j = 0; j < e->members; j++) {
        const int i = e->members * r + j;
        if (mnekf_fabs(jump_of_theta(g, i, h)) > e->detection->reopen_within * X_OF(&e->bank, i)[INV_T2]) return 0;
    }
    return 1;
}

/* Each member's P[1/T2] grows by the square of its jump of 1/T2. */
static void detect_reopen(mnekf_estimator *e, int r, int h)
{
    const int ns = SIZE(&e->bank);
    for (int j = 0; j < e->members; j++) {
        const int i = e->members * r + j;
        const mnekf_real step = jump_of_theta(&e->detector.glr, i, h);
        P_OF(&e->bank, i)[AT(INV_T2, INV_T2)] += step * step;
    }
}

/* Each member of run r takes hypothesis h's estimate of the jumps, less what it was already
 * corrected by (ChangeDetector._correct). */
static void detect_correct(mnekf_estimator *e, int r, int h, mnekf_real start)
{
    const mnekf_glr *g = &e->detector.glr;
    const int ns = SIZE(&e->bank), M = MNEKF_MAX_COLUMNS;
    for (int j = 0; j < e->members; j++) {
        const int i = e->members * r + j;
        mnekf_real beta[MNEKF_MAX_COLUMNS], cov[MNEKF_MAX_COLUMNS * MNEKF_MAX_COLUMNS];
        const int q = (int)g->used[SLOT(g, i, h)];
        if (q == 0) continue;
        glr_estimate(g, i, h, beta, cov);
        const mnekf_real *D = G_D(g, i, h), *applied = G_APPLIED(g, i, h);
        mnekf_real *x = X_OF(&e->bank, i), *P = P_OF(&e->bank, i);
        mnekf_real G[MNEKF_MAX_COLUMNS * MNEKF_MAX_STATES], A[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
        for (int p = 0; p < ns; p++) {
            mnekf_real step = 0;
            for (int c = 0; c < q; c++) step = step + D[c * ns + p] * (beta[c] - applied[c]);
            x[p] += step;
        }
        for (int c = 0; c < q; c++) /* J^-1 D, row by row */
            for (int p = 0; p < ns; p++) {
                mnekf_real v = 0;
                for (int d = 0; d < q; d++) v = v + cov[c * M + d] * D[d * ns + p];
                G[c * ns + p] = v;
            }
        for (int p = 0; p < ns; p++)
            for (int k = 0; k < ns; k++) {
                mnekf_real v = 0;
                for (int c = 0; c < q; c++) v = v + G[c * ns + p] * D[c * ns + k];
                A[AT(p, k)] = MNEKF_WIDEN * v;
            }
        for (int p = 0; p < ns; p++)
            for (int k = 0; k < ns; k++) P[AT(p, k)] += (A[AT(p, k)] + A[AT(k, p)]) / 2;
        const mnekf_real moved = MNEKF_FREE * D[THETA * ns + INV_T2] * beta[THETA];
        P[AT(INV_T2, INV_T2)] += moved * moved;
        clip_parameters(e->filter, x, ns);
    }
    e->detector.T2_before[r] = e->detector.start_T2[(long)r * e->detector.slots + h];
    e->detector.detected[r] = (mnekf_real)e->sample - start + 1;
}

/* Run r's test on its members' prior with the run's measurement y (ChangeDetector.before_update):
 * a run that detects a change is corrected. */
static void detect_run(mnekf_estimator *e, int r, mnekf_real y)
{
    const mnekf_detection *d = e->detection;
    mnekf_detector *det = &e->detector;
    mnekf_glr *g = &det->glr;
    const int ns = SIZE(&e->bank), n = e->members;
    const long sample = e->sample;
    det->detected[r] = 0;
    det->level[r] = 0;
    detect_check_settled(e, r);
    int armed = 0, following = 0;
    for (int j = 0; j < n; j++) {
        if (P_OF(&e->bank, n * r + j)[AT(INV_T2, INV_T2)] < d->armed_level) armed = 1;
        if (glr_following(g, n * r + j)) following = 1;
    }
    if (det->stopped[r] != 0 || det->settled[r] == 0) armed = 0;
    if (!armed) {
        if (following) detect_clear(e, r);
        return;
    }
    if (sample % d->spacing == 0) detect_begin(e, r, (int)((sample / d->spacing) % det->slots));
    for (int j = 0; j < n; j++) {
        const int i = n * r + j;
        const mnekf_real *P = P_OF(&e->bank, i);
        glr_accumulate(g, i, sample, y - X_OF(&e->bank, i)[W1], P[AT(W1, W1)] + e->filter->R);
    }
    int best = -1;
    mnekf_real level = 0, best_start = -1;
    for (int h = 0; h < det->slots; h++) {
        const mnekf_real start = detect_start(e, r, h);
        if (start < 0 || (mnekf_real)sample - start < (mnekf_real)d->settle) continue;
        mnekf_real least = 0;
        for (int j = 0; j < n; j++) {
            const mnekf_real v = glr_statistic(g, n * r + j, h, THETA);
            if (j == 0 || v < least) least = v;
        }
        if (least > level) {
            level = least;
            best = h;
            best_start = start;
        }
    }
    det->level[r] = level;
    if (best >= 0 && level > d->threshold) {
        const int near = det->last[r] >= 0 && (mnekf_real)sample - det->last[r] < (mnekf_real)d->confirm;
        det->chain[r] = near ? det->chain[r] + 1 : 1;
        det->last[r] = (mnekf_real)sample;
        if (det->chain[r] > (mnekf_real)d->repeats) {
            det->stopped[r] = 1; /* the corrections did not make the model fit: a misfit, no change */
            det->detected[r] = MNEKF_STOPPED;
        } else {
            detect_correct(e, r, best, best_start);
        }
        detect_clear(e, r);
        return;
    }
    if (best >= 0 && level > d->reopen && detect_small(e, r, best, best_start)) {
        if (det->seen[r] < 0) det->seen[r] = (mnekf_real)sample;
        if ((mnekf_real)sample - det->seen[r] >= (mnekf_real)d->reopen_hold) {
            detect_reopen(e, r, best);
            det->T2_before[r] = det->start_T2[(long)r * det->slots + best];
            det->detected[r] = MNEKF_REOPENED;
            detect_clear(e, r);
        }
    } else {
        det->seen[r] = -1;
    }
}

/* An ambiguous step found by member i: the hypotheses of its run that span it no longer
 * re-open (ChangeDetector.load_step_found). */
static void detect_confounded(mnekf_estimator *e, int i)
{
    const mnekf_glr *g = &e->detector.glr;
    const int r = i / e->members;
    for (int h = 0; h < g->slots; h++)
        if (g->onset[SLOT(g, i, h)] >= 0) e->detector.confounded[(long)r * g->slots + h] = 1;
}

/* -- the load-step test (estimators/load_steps.py) -------------------------------- */

enum { STEP = 0, RIVAL = 1 }; /* a step hypothesis' columns: the step of the load, a jump of 1/T2 */

/* Filter i's test after its update (LoadStepTest.after_update): the sums, the signatures
 * through (I - K C), the NIS kept; a step found corrects x and P (Willsky and Jones), or where
 * the window could not tell it from a jump of 1/T2 hedges P, and with the change test enters its
 * hypotheses as a nuisance. */
static void load_after_update(mnekf_estimator *e, int i)
{
    const mnekf_load_steps *s = e->load_steps;
    mnekf_loads *L = &e->loads;
    const mnekf_glr *g = &L->glr;
    mnekf_bank *b = &e->bank;
    const int ns = SIZE(b);
    const long sample = e->sample;
    const mnekf_real eps = b->innovation[i], S = b->S[i];
    glr_accumulate(g, i, sample, eps, S);
    glr_through_update(g, i, b->K + (long)ns * i);
    mnekf_real *kept = L->nis + (long)i * s->fit_window + sample % s->fit_window;
    const mnekf_real nis = eps * eps / S;
    L->total[i] += nis - *kept;
    *kept = nis;
    if (L->seen[i] < (mnekf_real)s->fit_window) L->seen[i] += 1;
    int best = -1;
    mnekf_real level = 0;
    if (L->armed[i] != 0)
        for (int h = 0; h < g->slots; h++) {
            const mnekf_real onset = g->onset[SLOT(g, i, h)], J = G_J(g, i, h)[STEP * g->columns + STEP],
                         a = G_A(g, i, h)[STEP];
            if (!(onset >= 0) || L->fitted[SLOT(g, i, h)] == 0 || (mnekf_real)sample - onset < (mnekf_real)s->settle
                || !(J > 0))
                continue;
            const mnekf_real lambda = a * a / J;
            if (lambda > level) {
                level = lambda;
                best = h;
            }
        }
    L->found[i] = best >= 0 && level > s->threshold;
    L->found_slot[i] = L->found[i] != 0 ? (mnekf_real)best : -1;
    if (L->found[i] == 0) return;
    e->found_at = sample;
    const int C = g->columns;
    const mnekf_real *d = G_D(g, i, best), *Jh = G_J(g, i, best), J = Jh[STEP * C + STEP], mu = G_A(g, i, best)[STEP] / J;
    const mnekf_real r2 = Jh[RIVAL * C + RIVAL] > 0 ? Jh[STEP * C + RIVAL] * Jh[STEP * C + RIVAL]
                                                     / (Jh[STEP * C + STEP] * Jh[RIVAL * C + RIVAL]) : 0;
    mnekf_real *x = X_OF(b, i), *P = P_OF(b, i);
    L->ambiguous[i] = r2 > MNEKF_AMBIGUOUS_R2;
    if (L->ambiguous[i] != 0) { /* hedged: the data after it decide */
        const mnekf_real size = mu * mu + 1 / J;
        L->step[i] = 0;
        for (int r = 0; r < ns; r++)
            for (int c = 0; c < ns; c++) P[AT(r, c)] += d[r] * d[c] * size;
    } else { /* Willsky and Jones: the state takes the step, the covariance its uncertainty */
        L->step[i] = mu;
        for (int r = 0; r < ns; r++) x[r] += d[r] * mu;
        for (int r = 0; r < ns; r++)
            for (int c = 0; c < ns; c++) P[AT(r, c)] += d[r] * d[c] / J;
        clip_parameters(e->filter, x, ns);
    }
    if (DETECTING(e)) {
        const glr_column column = {d, L->step[i], (long)g->onset[SLOT(g, i, best)], sample,
                                   g->rho + ((long)i * g->ring * g->slots + best) * g->columns + STEP,
                                   (long)g->slots * g->columns,
                                   L->ambiguous[i] != 0 ? (long)e->detection->settle : 0};
        if (L->ambiguous[i] != 0) detect_confounded(e, i);
        glr_add_column(&e->detector.glr, i, &column);
    }
    glr_clear(g, i);
}

/* Whether filter i's test arms (its variances of 1/T2, psi and 1/T1 below armed_below of P0),
 * then its random walk of the load for the prediction (LoadStepTest.walk). */
static mnekf_real load_walk(const mnekf_estimator *e, int i)
{
    const mnekf_filter *f = e->filter;
    const int ns = STATES(f);
    const mnekf_real below = e->load_steps->armed_below, *P = P_OF(&e->bank, i);
    int armed = 1;
    for (int j = INV_T2; j < ns; j++) armed = armed && P[AT(j, j)] < below * f->P0[AT(j, j)];
    if (armed) e->loads.armed[i] = 1;
    return e->loads.armed[i] != 0 ? e->load_steps->walk : f->Q[AT(ML, ML)];
}

/* Filter i's signatures through the prediction, and a hypothesis of a step at the next
 * sample, its rival a jump of 1/T2 (LoadStepTest.through_prediction). */
static void load_through_prediction(mnekf_estimator *e, int i)
{
    const mnekf_load_steps *s = e->load_steps;
    mnekf_loads *L = &e->loads;
    const int ns = SIZE(&e->bank), slot = (int)((e->sample + 1) % s->window);
    glr_through_prediction(&L->glr, i, e->bank.F + (long)ns * ns * i);
    mnekf_real E[2 * MNEKF_MAX_STATES] = {0};
    E[STEP * ns + ML] = 1;
    theta_jump(e, i, E + RIVAL * ns);
    glr_begin(&L->glr, i, slot, E, 2, e->sample + 1);
    L->fitted[SLOT(&L->glr, i, slot)] = L->seen[i] >= (mnekf_real)s->fit_window
                                        && L->total[i] / (mnekf_real)s->fit_window <= s->fit_max;
}

static void load_reset(mnekf_loads *L, const mnekf_load_steps *s, int i)
{
    glr_clear(&L->glr, i);
    memset(L->nis + (long)i * s->fit_window, 0, (size_t)s->fit_window * sizeof(mnekf_real));
    L->seen[i] = L->armed[i] = L->total[i] = 0;
}

/* -- the second layer and the record (Eq. 11-14) ----------------------------------- */

/* Whether member i of a run is more than l->spread from member b in T2 (or Tc, T1 where
 * identified); x the run's posterior states (estimators.mnekf.hold_lost). */
static int far_from(const mnekf_filter *f, const mnekf_layer *l, const mnekf_real *x, int i, int b)
{
    const int ns = STATES(f);
    const mnekf_real *xi = x + ns * i, *xb = x + ns * b;
    int far = mnekf_fabs((1 / xi[INV_T2]) / (1 / xb[INV_T2]) - 1) > l->spread;
    if (JOINT(f)) {
        const mnekf_real Tci = (inverse_T1(f, xi) + xi[INV_T2]) / xi[PSI], Tcb = (inverse_T1(f, xb) + xb[INV_T2]) / xb[PSI];
        far = far || mnekf_fabs(Tci / Tcb - 1) > l->spread;
    }
    if (MOTOR(f)) far = far || mnekf_fabs((1 / xi[ns - 1]) / (1 / xb[ns - 1]) - 1) > l->spread;
    return far;
}

/* Run r's members left behind by the data (estimators.mnekf.LostMembers): each member's leaky
 * innovation log-likelihood, and, once the likeliest has converged, the weights of those less
 * likely than it by more than the margin and far from it held at zero, the others renormalised. */
static void hold_lost(const mnekf_estimator *e, int r, mnekf_real *weights)
{
    const mnekf_filter *f = e->filter;
    const mnekf_layer *l = e->layer;
    const int ns = STATES(f), n = e->members;
    const mnekf_bank *b = &e->bank;
    const mnekf_real *x = X_OF(b, n * r), *nu = b->innovation + n * r, *S = b->S + n * r;
    mnekf_real *likelihood = b->likelihood + n * r, *held = b->held + n * r;
    int best = 0, any = 0;
    for (int i = 0; i < n; i++) {
        likelihood[i] = l->likelihood_decay * likelihood[i] - (nu[i] * nu[i] / S[i] + mnekf_log(S[i])) / 2;
        if (likelihood[i] > likelihood[best]) best = i;
    }
    const int converged = P_OF(b, n * r + best)[AT(INV_T2, INV_T2)] < l->converged * f->P0[AT(INV_T2, INV_T2)];
    for (int i = 0; i < n; i++) {
        held[i] = (converged && likelihood[best] - likelihood[i] > l->margin && far_from(f, l, x, i, best)) ? 1 : 0;
        any = any || held[i] != 0;
    }
    if (!any) return;
    mnekf_real total = 0;
    for (int i = 0; i < n; i++) {
        if (held[i] != 0) weights[i] = 0;
        total += weights[i];
    }
    for (int i = 0; i < n; i++) weights[i] /= total;
}

static void weigh_and_record(const mnekf_estimator *e, int r, mnekf_real y, const mnekf_record *out)
{
    const mnekf_filter *f = e->filter;
    const mnekf_layer *l = e->layer;
    const int ns = STATES(f), n = e->members, opened = OPENED(f);
    const mnekf_bank *b = &e->bank;
    const mnekf_real *x = X_OF(b, n * r), *innovation = b->innovation + n * r;
    mnekf_real *scores = b->scores + n * r;
    mnekf_real *weights = out->weights + r * n; /* first the inverse errors, then normalised */
    mnekf_real total = 0;
    for (int i = 0; i < n; i++) {
        const mnekf_real error = l->posterior ? y - x[ns * i + W1] : innovation[i];
        scores[i] = l->decay * scores[i] + l->gain * mnekf_fabs(error);
        weights[i] = 1 / (scores[i] + l->floor);
        total += weights[i];
    }
    for (int i = 0; i < n; i++) weights[i] /= total;
    if (HOLDING(l)) hold_lost(e, r, weights);
    mnekf_real *fused = out->x + ns * r;
    mnekf_real T2 = 0;
    for (int j = 0; j < ns; j++) {
        mnekf_real sum = 0;
        for (int i = 0; i < n; i++) sum += weights[i] * x[ns * i + j];
        fused[j] = sum;
    }
    for (int i = 0; i < n; i++) T2 += weights[i] / x[ns * i + INV_T2];
    fused[INV_T2] = 1 / T2; /* the fused state carries 1/T2 of the fused T2 (Eq. 14 fuses T2) */
    if (MOTOR(f)) { /* 1/T1 of the fused T1 = sum a_i T1_i */
        mnekf_real T1 = 0;
        for (int i = 0; i < n; i++) T1 += weights[i] / x[ns * i + ns - 1];
        fused[ns - 1] = 1 / T1;
    }
    if (JOINT(f)) { /* and psi of the fused Tc = sum a_i Tc_i (Eq. 14 applied to Tc) */
        mnekf_real Tc = 0;
        for (int i = 0; i < n; i++)
            Tc += weights[i] * ((inverse_T1(f, x + ns * i) + x[ns * i + INV_T2]) / x[ns * i + PSI]);
        fused[PSI] = (inverse_T1(f, fused) + fused[INV_T2]) / Tc;
    }
    out->T2[r] = T2;
    memcpy(out->members + ns * n * r, x, (size_t)(ns * n) * sizeof(mnekf_real));
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < ns; j++) /* the band's: P less the opening's part (estimators.opening) */
            out->P_diag[ns * (n * r + i) + j] = opened ? P_OF(b, n * r + i)[AT(j, j)] - E_OF(b, n * r + i)[AT(j, j)]
                                                       : P_OF(b, n * r + i)[AT(j, j)];
        out->scores[n * r + i] = scores[i];
        out->innovations[n * r + i] = innovation[i];
    }
}

/* -- one sample ---------------------------------------------------------------------- */

/* The resets due at this sample: the members' filters, their load tests, and every run's
 * change hypotheses. */
static void reset_due(mnekf_estimator *e)
{
    mnekf_resets *s = &e->resets;
    while (s->next < s->count && s->samples[s->next] < e->sample) s->next++;
    if (!(s->next < s->count && s->samples[s->next] == e->sample)) return;
    const unsigned char *mask = s->masks + (long)e->members * s->next;
    for (int r = 0; r < e->runs; r++) {
        for (int j = 0; j < e->members; j++)
            if (mask[j]) {
                reset_filter(e->filter, &e->bank, e->members * r + j);
                if (STEP_TEST(e)) load_reset(&e->loads, e->load_steps, e->members * r + j);
            }
        if (DETECTING(e)) detect_restart(e, r);
    }
}

/* The torque the prediction of run r takes (estimators/inputs.py, applied_torque): u itself;
 * with a delay d the torque of d samples before, from the ring e->inputs.past; with a current
 * loop of time constant Tq the mean over the sample of the torque lagging it; for a speed
 * averaged over the sample, the mean of that and the last sample's. The first sample fills
 * the line with its own torque and starts the lag and the mean there. */
static mnekf_real applied_torque(mnekf_estimator *e, int r, mnekf_real u)
{
    const mnekf_filter *f = e->filter;
    const int d = DELAY(f);
    mnekf_real torque = u;
    if (d) {
        mnekf_real *past = e->inputs.past + (long)d * r;
        if (e->sample == 0)
            for (int j = 0; j < d; j++) past[j] = torque;
        /* a ring: the slot of sample k - d is that of sample k (d > 0 here: the guard keeps a build
         * with the delay fixed at 0 free of a division by zero) */
        const long slot = e->sample % (d > 0 ? d : 1);
        torque = past[slot];
        past[slot] = u;
    }
    if (LAGGED(f)) {
        mnekf_real *lagged = e->inputs.lagged + r;
        if (e->sample == 0) *lagged = torque;
        const mnekf_real a = mnekf_exp(-f->Ts / f->torque_lag), offset = *lagged - torque;
        *lagged = torque + offset * a;
        torque = torque + offset * (f->torque_lag / f->Ts * (1 - a));
    }
    if (AVERAGED(f)) {
        mnekf_real *previous = e->inputs.previous + r;
        if (e->sample == 0) *previous = torque;
        const mnekf_real mean = (*previous + torque) / 2;
        *previous = torque;
        torque = mean;
    }
    return torque;
}

int mnekf_sample(mnekf_estimator *e, const mnekf_real *u, const mnekf_real *y, const mnekf_record *out)
{
    const mnekf_filter *f = e->filter;
    mnekf_bank *b = &e->bank;
    const int n = e->members, m = e->runs * n, ns = STATES(f);
    reset_due(e);
    if (DETECTING(e))
        for (int r = 0; r < e->runs; r++) {
            detect_run(e, r, y[r]);
            if (STEP_TEST(e) && e->detector.detected[r] > 0) /* a corrected state: the load hypotheses' sums no longer hold */
                for (int j = 0; j < n; j++) glr_clear(&e->loads.glr, n * r + j);
        }
    for (int i = 0; i < m; i++) {
        update_filter(f, b, i, y[i / n]);
        if (DETECTING(e)) glr_through_update(&e->detector.glr, i, b->K + (long)ns * i);
        if (STEP_TEST(e)) load_after_update(e, i);
    }
    for (int r = 0; r < e->runs; r++) weigh_and_record(e, r, y[r], out);
    mnekf_real torque = 0;
    for (int i = 0; i < m; i++) {
        if (i % n == 0) torque = applied_torque(e, i / n, u[i / n]);
        predict_filter(f, b, i, torque, STEP_TEST(e) ? load_walk(e, i) : f->Q[AT(ML, ML)]);
        if (STEP_TEST(e)) load_through_prediction(e, i);
        if (DETECTING(e)) glr_through_prediction(&e->detector.glr, i, b->F + (long)ns * ns * i);
    }
    if (DETECTING(e))
        for (int r = 0; r < e->runs; r++) e->detector.T2_last[r] = out->T2[r];
    int reason;
    e->failed = mnekf_bank_check(f, b, &reason);
    if (reason == MNEKF_OK) e->sample++;
    return reason;
}

int mnekf_run(mnekf_estimator *e, const mnekf_series *series, int *status)
{
    const int runs = e->runs, m = runs * e->members, ns = STATES(e->filter);
    mnekf_record at = series->record;
    *status = MNEKF_OK;
    for (int k = 0; k < series->N; k++) {
        *status = mnekf_sample(e, series->u + (long)k * runs, series->y + (long)k * runs, &at);
        if (series->changes)
            for (int r = 0; r < runs; r++) series->changes[(long)k * runs + r] = e->detector.detected[r];
        if (*status != MNEKF_OK) return k;
        at.x += ns * runs;
        at.T2 += runs;
        at.members += ns * m;
        at.P_diag += ns * m;
        at.weights += m;
        at.scores += m;
        at.innovations += m;
    }
    return series->N;
}

void mnekf_reset(mnekf_estimator *e, const unsigned char *mask)
{
    for (int j = 0; j < e->members; j++)
        if (mask[j]) {
            reset_filter(e->filter, &e->bank, j);
            if (STEP_TEST(e)) load_reset(&e->loads, e->load_steps, j);
        }
    if (DETECTING(e)) detect_restart(e, 0);
}

int mnekf_online_step(mnekf_online *s, mnekf_real u, mnekf_real y)
{
    mnekf_estimator *e = &s->estimator;
    const int status = mnekf_sample(e, &u, &y, &s->record);
    if (status != MNEKF_OK) return status;
    mnekf_window *w = s->window;
    if (!w) return MNEKF_OK;
    for (int i = 0; i < e->members; i++) {
        w->nu[(long)e->members * s->filled + i] = e->bank.innovation[i];
        w->S[(long)e->members * s->filled + i] = e->bank.S[i];
    }
    if (++s->filled < w->window) return MNEKF_OK;
    s->filled = 0;
    return MNEKF_WINDOW_FULL;
}

/* After T2, the identified parameters' columns of state x (reporting.parameter_values): Tc
 * = (1/T1 + x[4])/x[5] with the shaft identified, T1 = 1/x[-1] with the motor; how many. */
static int parameter_columns(const mnekf_filter *f, const mnekf_real *x, mnekf_real *out)
{
    int k = 0;
    if (JOINT(f)) out[k++] = (inverse_T1(f, x) + x[INV_T2]) / x[PSI];
    if (MOTOR(f)) out[k++] = 1 / x[STATES(f) - 1];
    return k;
}

void mnekf_columns(const mnekf_filter *f, int n, const mnekf_record *record, mnekf_real *out)
{
    const int ns = STATES(f), extra = JOINT(f) + MOTOR(f), fused = 5 + extra, member_columns = 7 + extra;
    for (int j = 0; j < 4; j++) out[j] = record->x[j];
    out[4] = record->T2[0];
    parameter_columns(f, record->x, out + 5);
    for (int i = 0; i < n; i++) {
        const mnekf_real *state = record->members + ns * i;
        mnekf_real *member = out + fused + member_columns * i;
        for (int j = 0; j < 4; j++) member[j] = state[j];
        member[4] = 1 / state[INV_T2];
        parameter_columns(f, state, member + 5);
        member[5 + extra] = record->weights[i];
        member[6 + extra] = record->scores[i];
    }
}

void mnekf_online_columns(const mnekf_online *s, mnekf_real *out)
{
    const mnekf_estimator *e = &s->estimator;
    mnekf_columns(e->filter, s->published, &s->record, out);
    if (DETECTING(e)) {
        const int extra = JOINT(e->filter) + MOTOR(e->filter);
        out[5 + extra + (7 + extra) * s->published] = mnekf_change_flag(e->detector.detected[0]);
    }
}

int mnekf_online_row(mnekf_online *s, mnekf_real u, mnekf_real y, mnekf_real *out)
{
    const int status = mnekf_online_step(s, u, y);
    if (status != MNEKF_OK && status != MNEKF_WINDOW_FULL) return status;
    mnekf_online_columns(s, out);
    return status;
}
