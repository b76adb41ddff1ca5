/* The native core of the estimators; see kernel.h. Each function mirrors its numpy
 * reference operation by operation (the same expressions in the same order), so the two
 * agree to round-off; compile without floating-point contraction (-ffp-contract=off).
 *
 * Every function works on filters of ns = f->states states (5, or 6 with the shaft
 * identified); the per-filter functions are inline and called with a literal ns, so that
 * each size gets loops of a known length. */
#include <math.h>
#include <string.h>

#include "kernel.h"
#include "zoh_closed_form.h"

enum { W1 = 0, W2 = 1, MS = 2, ML = 3, INV_T2 = 4, PSI = 5 };
/* the per-filter functions are inlined into their 5- and 6-state callers, so that each gets
 * loops of constant length (an ns known only at run time costs 10-15 % of a step) */
#if defined(__GNUC__) || defined(__clang__)
#define PER_SIZE static inline __attribute__((always_inline))
#else
#define PER_SIZE static inline
#endif
#define AT(r, c) ((r) * ns + (c))

static double clip(double value, double lo, double hi)
{
    /* comparisons are false for NaN: a NaN passes through and is caught by the check */
    if (value < lo) value = lo;
    if (value > hi) value = hi;
    return value;
}

PER_SIZE void clip_parameters(const mnekf_filter *f, double *x, int ns)
{
    x[INV_T2] = clip(x[INV_T2], f->lo, f->hi);
    if (ns > PSI) x[PSI] = clip(x[PSI], f->psi_lo, f->psi_hi);
}

PER_SIZE void symmetrise(double *P, int ns)
{
    double out[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++)
            out[AT(r, c)] = (P[AT(r, c)] + P[AT(c, r)]) * 0.5;
    memcpy(P, out, (size_t)(ns * ns) * sizeof(double));
}

/* Measurement update with C = [1 0 0 0 0 ...], Joseph form without its products by 0 and 1
 * (see FilterBank.update): A = P - K p^T, P = A + (R K - A e1) K^T, p = row 0 of P. */
PER_SIZE void update_n(const mnekf_filter *f, double *x, double *P, double y, double *innovation, double *S,
                            double *K, int ns)
{
    double p[MNEKF_MAX_STATES], A[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    for (int j = 0; j < ns; j++) p[j] = P[AT(W1, j)];
    const double s = p[W1] + f->R;
    for (int j = 0; j < ns; j++) K[j] = p[j] / s;
    const double nu = y - x[W1];
    for (int j = 0; j < ns; j++) x[j] += K[j] * nu;
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++)
            A[AT(r, c)] = P[AT(r, c)] - K[r] * p[c];
    for (int r = 0; r < ns; r++) {
        const double g = f->R * K[r] - A[AT(r, W1)];
        for (int c = 0; c < ns; c++)
            P[AT(r, c)] = A[AT(r, c)] + g * K[c];
    }
    symmetrise(P, ns);
    clip_parameters(f, x, ns);
    *innovation = nu;
    *S = s;
}

static void update_one(const mnekf_filter *f, double *x, double *P, double y, double *innovation, double *S,
                       double *K)
{
    if (f->states == 6) update_n(f, x, P, y, innovation, S, K, 6);
    else update_n(f, x, P, y, innovation, S, K, 5);
}

/* One Euler step of h (Eq. 8-9): x <- x + h f(x, u), F = I + h J(x). Five states only. */
static void euler(const mnekf_filter *f, double *x, double u, double h, double *F)
{
    const int ns = 5;
    memset(F, 0, 25 * sizeof(double));
    for (int i = 0; i < 5; i++) F[AT(i, i)] = 1.0;
    F[AT(W1, MS)] = -h / f->T1;
    F[AT(MS, W1)] = h / f->Tc;
    F[AT(MS, W2)] = -h / f->Tc;
    const double theta = x[INV_T2], ms = x[MS];
    F[AT(W2, MS)] = h * theta;
    F[AT(W2, ML)] = -F[AT(W2, MS)];
    F[AT(W2, INV_T2)] = h * (ms - x[ML]);
    const double w1 = x[W1], w2 = x[W2];
    x[W1] = w1 + (h / f->T1) * (u - ms);
    x[W2] = w2 + F[AT(W2, INV_T2)] * theta;
    x[MS] = ms + (h / f->Tc) * (w1 - w2);
}

PER_SIZE void matmul(const double *A, const double *B, double *out, int ns)
{
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++) {
            double sum = 0.0;
            for (int k = 0; k < ns; k++) sum += A[AT(r, k)] * B[AT(k, c)];
            out[AT(r, c)] = sum;
        }
}

/* Exact zero-order hold: z = [w1, w2, ms, mL, me], rows w1..ms of expm(M Ts) z, and the
 * Jacobian with the column d expm(M Ts)/d theta z for 1/T2 (and d expm(M Ts)/d psi z for
 * psi, with 6 states). */
PER_SIZE void zoh(const mnekf_filter *f, double *x, double u, double *F, int ns)
{
    double phi[15], dphi[15], dpsi[15];
    if (ns > PSI) zoh_blocks_joint(x[INV_T2], x[PSI], f->T1, f->Ts, phi, dphi, dpsi);
    else zoh_blocks(x[INV_T2], f->T1, f->Tc, f->Ts, phi, dphi);
    const double z[5] = {x[W1], x[W2], x[MS], x[ML], u};
    memset(F, 0, (size_t)(ns * ns) * sizeof(double));
    double next[3];
    for (int r = 0; r < 3; r++) {
        double sum = 0.0, dsum = 0.0;
        for (int j = 0; j < 5; j++) {
            sum += phi[r * 5 + j] * z[j];
            dsum += dphi[r * 5 + j] * z[j];
        }
        next[r] = sum;
        for (int c = 0; c < 4; c++) F[AT(r, c)] = phi[r * 5 + c];
        F[AT(r, INV_T2)] = dsum;
        if (ns > PSI) {
            double psum = 0.0;
            for (int j = 0; j < 5; j++) psum += dpsi[r * 5 + j] * z[j];
            F[AT(r, PSI)] = psum;
        }
    }
    for (int i = ML; i < ns; i++) F[AT(i, i)] = 1.0;
    for (int r = 0; r < 3; r++) x[r] = next[r];
}

/* The discrete step x <- f_d(x, u) and its Jacobian F (TwoMassModel.transition). */
PER_SIZE void transition(const mnekf_filter *f, double *x, double u, double *F, int ns)
{
    if (f->discretisation == MNEKF_ZOH) {
        zoh(f, x, u, F, ns);
    } else if (f->discretisation == MNEKF_SUBSTEPS) {
        const double h = f->Ts / f->substeps;
        double Fs[25], chained[25];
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

/* Prediction (Eq. 8-10): x <- f_d(x, u), P <- F P F^T + Q, symmetrised, parameters clipped;
 * Q[mL, mL] is q_load (the load-step test's walk for this filter), F the Jacobian used. */
PER_SIZE void predict_n(const mnekf_filter *f, double *x, double *P, double u, double q_load, double *F, int ns)
{
    double T[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    double Pn[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    transition(f, x, u, F, ns);
    matmul(F, P, T, ns);
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++) {
            double sum = 0.0;
            for (int k = 0; k < ns; k++) sum += T[AT(r, k)] * F[AT(c, k)];
            Pn[AT(r, c)] = sum;
        }
    symmetrise(Pn, ns);
    for (int i = 0; i < ns * ns; i++) P[i] = Pn[i] + (i == AT(ML, ML) ? q_load : f->Q[i]);
    clip_parameters(f, x, ns);
}

static void predict_one(const mnekf_filter *f, double *x, double *P, double u, double q_load, double *F)
{
    if (f->states == 6) predict_n(f, x, P, u, q_load, F, 6);
    else predict_n(f, x, P, u, q_load, F, 5);
}

/* -- the load-step test (estimators/load_steps.py) ----------------------------------- */

/* Filter i's test at the update: the sums on the prior innovation nu (variance S), the
 * signatures through (I - K C), the NIS kept; a step found re-opens its posterior P. */
static void load_update(mnekf_loads *loads, int i, int ns, double nu, double S, const double *K, double *P)
{
    const mnekf_load_steps *s = loads->settings;
    const long W = s->window, at = (long)i * W;
    double *D = loads->D + at * ns, *a = loads->a + at, *J = loads->J + at;
    const double *onset = loads->onset + at, *fitted = loads->fitted + at;
    const double w = nu / S, sample = (double)loads->sample;
    for (long h = 0; h < W; h++) {
        const double rho = D[h * ns + W1];
        if (onset[h] >= 0.0) {
            a[h] += rho * w;
            J[h] += rho * rho / S;
        }
        for (int c = 0; c < ns; c++) D[h * ns + c] -= K[c] * rho;
    }
    double *kept = loads->nis + (long)i * s->fit_window + loads->sample % s->fit_window;
    const double nis = nu * nu / S;
    loads->total[i] += nis - *kept;
    *kept = nis;
    if (loads->seen[i] < (double)s->fit_window) loads->seen[i] += 1.0;
    long best = -1;
    double level = 0.0;
    if (loads->armed[i] != 0.0)
        for (long h = 0; h < W; h++) {
            if (!(onset[h] >= 0.0) || fitted[h] == 0.0 || sample - onset[h] < (double)s->settle || !(J[h] > 0.0))
                continue;
            const double lambda = a[h] * a[h] / J[h];
            if (lambda > level) {
                level = lambda;
                best = h;
            }
        }
    loads->found[i] = best >= 0 && level > s->threshold;
    if (loads->found[i] == 0.0) return;
    loads->found_at = loads->sample;
    const double *d = D + best * ns, mu = a[best] / J[best], size = mu * mu + 1.0 / J[best];
    for (int r = 0; r < ns; r++)
        for (int c = 0; c < ns; c++) P[AT(r, c)] += d[r] * d[c] * size;
    memset(D, 0, (size_t)(W * ns) * sizeof(double));
    for (long h = 0; h < W; h++) {
        a[h] = J[h] = 0.0;
        loads->onset[at + h] = -1.0;
    }
}

/* Whether filter i's test arms (its variances of 1/T2, and psi, below armed_below of P0),
 * then its random walk of the load for the prediction. */
static double load_walk(const mnekf_filter *f, mnekf_loads *loads, int i, const double *P)
{
    const int ns = f->states;
    const double below = loads->settings->armed_below;
    int armed = P[AT(INV_T2, INV_T2)] < below * f->P0[AT(INV_T2, INV_T2)];
    if (ns > PSI) armed = armed && P[AT(PSI, PSI)] < below * f->P0[AT(PSI, PSI)];
    if (armed) loads->armed[i] = 1.0;
    return loads->armed[i] != 0.0 ? loads->settings->walk : f->Q[AT(ML, ML)];
}

/* Filter i's signatures through the prediction with F, and a hypothesis of a step at the next sample. */
static void load_predict(mnekf_loads *loads, int i, int ns, const double *F)
{
    const mnekf_load_steps *s = loads->settings;
    const long W = s->window, at = (long)i * W, slot = (loads->sample + 1) % W;
    double *D = loads->D + at * ns;
    for (long h = 0; h < W; h++) {
        /* D <- F D. The load torque and the identified parameters are random walks: F's rows
         * from ML on are the identity's (every discretisation), and the numpy reference's full
         * product leaves those entries as they are; the others summed in the order of k, as
         * there, the rows accumulated side by side (one after the other waits on each sum). */
        double v[MNEKF_MAX_STATES], *d = D + h * ns;
        memcpy(v, d, (size_t)ns * sizeof(double));
        for (int r = 0; r < ML; r++) d[r] = F[AT(r, 0)] * v[0];
        for (int k = 1; k < ns; k++)
            for (int r = 0; r < ML; r++) d[r] += F[AT(r, k)] * v[k];
    }
    memset(D + slot * ns, 0, (size_t)ns * sizeof(double));
    D[slot * ns + ML] = 1.0;
    loads->a[at + slot] = loads->J[at + slot] = 0.0;
    loads->onset[at + slot] = (double)(loads->sample + 1);
    loads->fitted[at + slot] = loads->seen[i] >= (double)s->fit_window && loads->total[i] / s->fit_window <= s->fit_max;
}

static void load_reset(mnekf_loads *loads, int i, int ns)
{
    const mnekf_load_steps *s = loads->settings;
    const long W = s->window, at = (long)i * W;
    memset(loads->D + at * ns, 0, (size_t)(W * ns) * sizeof(double));
    for (long h = 0; h < W; h++) {
        loads->a[at + h] = loads->J[at + h] = 0.0;
        loads->onset[at + h] = -1.0;
    }
    memset(loads->nis + (long)i * s->fit_window, 0, (size_t)s->fit_window * sizeof(double));
    loads->seen[i] = loads->armed[i] = loads->total[i] = 0.0;
}

static void update_filter(const mnekf_filter *f, mnekf_loads *loads, int i, double *x, double *P, double y,
                          double *innovation, double *S)
{
    double K[MNEKF_MAX_STATES];
    update_one(f, x, P, y, innovation, S, K);
    if (loads) load_update(loads, i, f->states, *innovation, *S, K, P);
}

static void predict_filter(const mnekf_filter *f, mnekf_loads *loads, int i, double *x, double *P, double u)
{
    const int ns = f->states;
    double F[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
    predict_one(f, x, P, u, loads ? load_walk(f, loads, i, P) : f->Q[AT(ML, ML)], F);
    if (loads) load_predict(loads, i, f->states, F);
}

/* The Cholesky factorisation exists exactly for positive definite matrices. */
PER_SIZE int positive_definite(const double *A, int ns)
{
    double L[MNEKF_MAX_STATES * MNEKF_MAX_STATES] = {0};
    for (int j = 0; j < ns; j++) {
        double d = A[AT(j, j)];
        for (int k = 0; k < j; k++) d -= L[AT(j, k)] * L[AT(j, k)];
        if (!(d > 0.0)) return 0;
        L[AT(j, j)] = sqrt(d);
        for (int i = j + 1; i < ns; i++) {
            double v = A[AT(i, j)];
            for (int k = 0; k < j; k++) v -= L[AT(i, k)] * L[AT(j, k)];
            L[AT(i, j)] = v / L[AT(j, j)];
        }
    }
    return 1;
}

PER_SIZE int check_n(const double *x, const double *P, int ns)
{
    for (int i = 0; i < ns; i++)
        if (!isfinite(x[i])) return MNEKF_NOT_FINITE;
    for (int i = 0; i < ns * ns; i++)
        if (!isfinite(P[i])) return MNEKF_NOT_FINITE;
    return positive_definite(P, ns) ? MNEKF_OK : MNEKF_NOT_POSITIVE_DEFINITE;
}

void mnekf_bank_update(const mnekf_filter *f, int m, double *x, double *P, const double *y,
                       double *innovation, double *S, mnekf_loads *loads)
{
    const int ns = f->states;
    for (int i = 0; i < m; i++)
        update_filter(f, loads, i, x + ns * i, P + ns * ns * i, y[i], innovation + i, S + i);
}

void mnekf_bank_predict(const mnekf_filter *f, int m, double *x, double *P, const double *u, mnekf_loads *loads)
{
    const int ns = f->states;
    for (int i = 0; i < m; i++)
        predict_filter(f, loads, i, x + ns * i, P + ns * ns * i, u[i]);
    if (loads) loads->sample++;
}

static int check_one(const double *x, const double *P, int ns)
{
    return ns == 6 ? check_n(x, P, 6) : check_n(x, P, 5);
}

static int check_bank(int ns, int m, const double *x, const double *P, int *reason)
{
    for (int i = 0; i < m; i++) {
        const int status = check_one(x + ns * i, P + ns * ns * i, ns);
        if (status != MNEKF_OK) {
            *reason = status;
            return i;
        }
    }
    *reason = MNEKF_OK;
    return -1;
}

int mnekf_bank_check(const mnekf_filter *f, int m, const double *x, const double *P, int *reason)
{
    return check_bank(f->states, m, x, P, reason);
}

/* Filter i of a bank (x, P, x0 its first filter's) back to its initial parameters and P0. */
static void reset_filter(const mnekf_filter *f, mnekf_loads *loads, int i, double *x, double *P, const double *x0)
{
    const int ns = f->states;
    for (int j = INV_T2; j < ns; j++) x[ns * i + j] = x0[ns * i + j];
    memcpy(P + ns * ns * i, f->P0, (size_t)(ns * ns) * sizeof(double));
    if (loads) load_reset(loads, i, ns);
}

void mnekf_bank_reset(const mnekf_filter *f, int m, double *x, double *P, const double *x0,
                      const unsigned char *mask, mnekf_loads *loads)
{
    for (int i = 0; i < m; i++)
        if (mask[i]) reset_filter(f, loads, i, x, P, x0);
}

/* The second layer and the record of one run's members (Eq. 11-14). */
static void weigh_and_record(const mnekf_filter *f, const mnekf_layer *l, int n, int r, const double *x,
                             const double *P, double *scores, const double *innovation, double y,
                             const mnekf_record *out)
{
    const int ns = f->states;
    double *weights = out->weights + r * n; /* first the inverse errors, then normalised */
    double total = 0.0;
    for (int i = 0; i < n; i++) {
        const double error = l->posterior ? y - x[ns * i + W1] : innovation[i];
        scores[i] = l->decay * scores[i] + l->gain * fabs(error);
        weights[i] = 1.0 / (scores[i] + l->floor);
        total += weights[i];
    }
    for (int i = 0; i < n; i++) weights[i] /= total;
    double *fused = out->x + ns * r;
    double T2 = 0.0;
    for (int j = 0; j < ns; j++) {
        double sum = 0.0;
        for (int i = 0; i < n; i++) sum += weights[i] * x[ns * i + j];
        fused[j] = sum;
    }
    for (int i = 0; i < n; i++) T2 += weights[i] / x[ns * i + INV_T2];
    fused[INV_T2] = 1.0 / T2; /* the fused state carries 1/T2 of the fused T2 (Eq. 14 fuses T2) */
    if (ns > PSI) { /* and psi of the fused Tc = sum a_i Tc_i (Eq. 14 applied to Tc) */
        double Tc = 0.0;
        for (int i = 0; i < n; i++) Tc += weights[i] * ((1.0 / f->T1 + x[ns * i + INV_T2]) / x[ns * i + PSI]);
        fused[PSI] = (1.0 / f->T1 + fused[INV_T2]) / Tc;
    }
    out->T2[r] = T2;
    memcpy(out->members + ns * n * r, x, (size_t)(ns * n) * sizeof(double));
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < ns; j++) out->P_diag[ns * (n * r + i) + j] = P[ns * ns * i + AT(j, j)];
        out->scores[n * r + i] = scores[i];
        out->innovations[n * r + i] = innovation[i];
    }
}

int mnekf_step(const mnekf_filter *f, const mnekf_layer *l, int runs, int n, double *x, double *P,
               double *scores, double *innovation, double *S, const double *x0,
               const unsigned char *reset, const double *u, const double *y, const mnekf_record *out,
               mnekf_loads *loads, int *failed)
{
    const int m = runs * n, ns = f->states;
    if (reset) /* the members' mask, the same for every run */
        for (int r = 0; r < runs; r++)
            for (int i = 0; i < n; i++)
                if (reset[i]) reset_filter(f, loads, n * r + i, x, P, x0);
    for (int i = 0; i < m; i++)
        update_filter(f, loads, i, x + ns * i, P + ns * ns * i, y[i / n], innovation + i, S + i);
    for (int r = 0; r < runs; r++)
        weigh_and_record(f, l, n, r, x + ns * n * r, P + ns * ns * n * r, scores + n * r, innovation + n * r, y[r],
                         out);
    for (int i = 0; i < m; i++)
        predict_filter(f, loads, i, x + ns * i, P + ns * ns * i, u[i / n]);
    if (loads) loads->sample++;
    int reason;
    *failed = check_bank(ns, m, x, P, &reason);
    return reason;
}

/* -- change detection (estimators/changes.py) -------------------------------------- */

#define WIDEN 4.0 /* estimators.changes.WIDEN */
#define FREE 0.25 /* estimators.changes.FREE */

/* hypothesis h of member i of run r: D at (hyp(r, h) * n + i) * 2 * ns, a at ... * 2, J at ... * 3 */
#define HYP(r, h) ((long)(r) * d->hypotheses + (h))

void mnekf_detect_clear(const mnekf_detection *d, const mnekf_detector *det, int n, int ns, int run)
{
    const long m = d->hypotheses;
    for (long h = 0; h < m; h++) det->start[run * m + h] = -1.0;
    det->seen[run] = -1.0;
    memset(det->D + run * m * n * 2 * ns, 0, (size_t)(m * n * 2 * ns) * sizeof(double));
    memset(det->a + run * m * n * 2, 0, (size_t)(m * n * 2) * sizeof(double));
    memset(det->J + run * m * n * 3, 0, (size_t)(m * n * 3) * sizeof(double));
}

static int following(const mnekf_detection *d, const mnekf_detector *det, int r)
{
    for (int h = 0; h < d->hypotheses; h++)
        if (det->start[HYP(r, h)] >= 0.0) return 1;
    return 0;
}

/* lambda of the module docstring; 0 where the information is not positive */
static double glr(const double *a, const double *J)
{
    const double ratio = J[2] > 0.0 ? J[1] / J[2] : 0.0;
    const double a_c = a[0] - ratio * a[1];
    const double J_c = J[0] - ratio * J[1];
    return J_c > 0.0 ? a_c * a_c / J_c : 0.0;
}

/* A hypothesis' estimated jumps nu, mu and their covariance J^-1 (C00, C01, C11) from a, J
 * (ChangeDetector._jumps). */
static void jumps(const double *a, const double *J, double *nu, double *mu, double *C)
{
    const double det_ = J[0] * J[2] - J[1] * J[1];
    C[0] = J[2] / det_;
    C[1] = -J[1] / det_;
    C[2] = J[0] / det_;
    *nu = C[0] * a[0] + C[1] * a[1];
    *mu = C[1] * a[0] + C[2] * a[1];
}

/* Hypothesis h's every member's jump of 1/T2, nu D[1/T2] (ChangeDetector._small, _reopen). */
static double jump_of_theta(const mnekf_detector *det, int ns, long at)
{
    double nu, mu, C[3];
    jumps(det->a + at * 2, det->J + at * 3, &nu, &mu, C);
    return det->D[at * 2 * ns + INV_T2] * nu;
}

/* Whether hypothesis h of run r is old enough and its every jump of 1/T2 within reopen_within
 * of the member's 1/T2 (a large change is for the test to call). */
static int small_change(const mnekf_filter *f, const mnekf_detection *d, const mnekf_detector *det, int n, int r,
                        int h, long sample, const double *xr)
{
    const int ns = f->states;
    if ((double)sample - det->start[HYP(r, h)] < (double)d->reopen_after || det->stepped[HYP(r, h)] != 0.0) return 0;
    for (int i = 0; i < n; i++)
        if (fabs(jump_of_theta(det, ns, HYP(r, h) * n + i)) > d->reopen_within * xr[ns * i + INV_T2]) return 0;
    return 1;
}

/* A small change hypothesis h of run r sees but does not call (ChangeDetector._reopen): each
 * member's P[1/T2] grows by the square of its jump of 1/T2. */
static void reopen(const mnekf_filter *f, const mnekf_detection *d, const mnekf_detector *det, int n, int r, int h,
                   double *Pr)
{
    const int ns = f->states;
    for (int i = 0; i < n; i++) {
        const double step = jump_of_theta(det, ns, HYP(r, h) * n + i);
        Pr[ns * ns * i + AT(INV_T2, INV_T2)] += step * step;
    }
}

/* Each member of run r takes hypothesis h's estimate of the jumps (ChangeDetector._correct). */
static void correct(const mnekf_filter *f, const mnekf_detection *d, mnekf_detector *det, int n, int r, int h,
                    long sample, double *xr, double *Pr)
{
    const int ns = f->states;
    for (int i = 0; i < n; i++) {
        const long at = HYP(r, h) * n + i;
        const double *a = det->a + at * 2, *J = det->J + at * 3;
        const double *D0 = det->D + at * 2 * ns, *D1 = D0 + ns;
        double *x = xr + ns * i, *P = Pr + ns * ns * i;
        double nu, mu, C[3];
        jumps(a, J, &nu, &mu, C);
        const double C00 = C[0], C01 = C[1], C11 = C[2];
        double G0[MNEKF_MAX_STATES], G1[MNEKF_MAX_STATES], A[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
        for (int c = 0; c < ns; c++) {
            x[c] += D0[c] * nu + D1[c] * mu;
            G0[c] = D0[c] * C00 + D1[c] * C01;
            G1[c] = D0[c] * C01 + D1[c] * C11;
        }
        for (int p = 0; p < ns; p++)
            for (int q = 0; q < ns; q++) A[AT(p, q)] = WIDEN * (G0[p] * D0[q] + G1[p] * D1[q]);
        for (int p = 0; p < ns; p++)
            for (int q = 0; q < ns; q++) P[AT(p, q)] += 0.5 * (A[AT(p, q)] + A[AT(q, p)]);
        const double moved = FREE * D0[INV_T2] * nu;
        P[AT(INV_T2, INV_T2)] += moved * moved;
        clip_parameters(f, x, ns);
    }
    det->T2_before[r] = det->start_T2[HYP(r, h)];
    det->detected[r] = (double)sample - det->start[HYP(r, h)] + 1.0;
}

/* Hypothesis h of run r: a jump between the previous sample and this one. */
static void begin(const mnekf_filter *f, const mnekf_detection *d, mnekf_detector *det, int n, int r, int h,
                  long sample, const double *xr)
{
    const int ns = f->states;
    for (int i = 0; i < n; i++) {
        const long at = HYP(r, h) * n + i;
        double *D = det->D + at * 2 * ns;
        memset(D, 0, (size_t)(2 * ns) * sizeof(double));
        D[INV_T2] = 1.0;
        if (ns > PSI) D[PSI] = xr[ns * i + PSI] / (1.0 / f->T1 + xr[ns * i + INV_T2]);
        D[ns + ML] = 1.0;
        memset(det->a + at * 2, 0, 2 * sizeof(double));
        memset(det->J + at * 3, 0, 3 * sizeof(double));
    }
    det->start[HYP(r, h)] = (double)sample;
    det->start_T2[HYP(r, h)] = det->T2_last[r];
    det->stepped[HYP(r, h)] = 0.0;
}

void mnekf_detect(const mnekf_filter *f, const mnekf_detection *d, mnekf_detector *det, int runs, int n,
                  long sample, double *x, double *P, const double *y)
{
    const int ns = f->states, m = d->hypotheses;
    for (int r = 0; r < runs; r++) {
        double *xr = x + ns * n * r, *Pr = P + ns * ns * n * r;
        det->detected[r] = 0.0;
        int armed = 0;
        if (det->stopped[r] == 0.0)
            for (int i = 0; i < n; i++)
                if (Pr[ns * ns * i + AT(INV_T2, INV_T2)] < d->armed_level) armed = 1;
        if (!armed) {
            if (following(d, det, r)) mnekf_detect_clear(d, det, n, ns, r);
            continue;
        }
        if (sample % d->spacing == 0) begin(f, d, det, n, r, (int)((sample / d->spacing) % m), sample, xr);
        for (int i = 0; i < n; i++) { /* the innovation's projections on the signatures */
            const double S = Pr[ns * ns * i + AT(W1, W1)] + f->R;
            const double w = (y[r] - xr[ns * i + W1]) / S;
            for (int h = 0; h < m; h++) {
                const long at = HYP(r, h) * n + i;
                const double *D = det->D + at * 2 * ns;
                double *a = det->a + at * 2, *J = det->J + at * 3;
                const double rho0 = D[W1], rho1 = D[ns + W1];
                a[0] += rho0 * w;
                a[1] += rho1 * w;
                J[0] += rho0 * rho0 / S;
                J[1] += rho0 * rho1 / S;
                J[2] += rho1 * rho1 / S;
            }
        }
        int best = -1;
        double level = 0.0;
        for (int h = 0; h < m; h++) {
            const double start = det->start[HYP(r, h)];
            if (start < 0.0 || (double)sample - start < (double)d->settle) continue;
            double least = 0.0;
            for (int i = 0; i < n; i++) {
                const long at = HYP(r, h) * n + i;
                const double v = glr(det->a + at * 2, det->J + at * 3);
                if (i == 0 || v < least) least = v;
            }
            if (least > level) {
                level = least;
                best = h;
            }
        }
        if (best >= 0 && level > d->threshold) {
            const int near = det->last[r] >= 0.0 && (double)sample - det->last[r] < (double)d->confirm;
            det->chain[r] = near ? det->chain[r] + 1.0 : 1.0;
            det->last[r] = (double)sample;
            if (det->chain[r] > (double)d->repeats) {
                det->stopped[r] = 1.0; /* the corrections did not make the model fit: a misfit, no change */
                det->detected[r] = MNEKF_STOPPED;
            } else {
                correct(f, d, det, n, r, best, sample, xr, Pr);
            }
            mnekf_detect_clear(d, det, n, ns, r);
            continue;
        }
        if (best >= 0 && level > d->reopen && small_change(f, d, det, n, r, best, sample, xr)) {
            if (det->seen[r] < 0.0) det->seen[r] = (double)sample;
            if ((double)sample - det->seen[r] >= (double)d->reopen_hold) {
                reopen(f, d, det, n, r, best, Pr);
                det->T2_before[r] = det->start_T2[HYP(r, best)];
                det->detected[r] = MNEKF_REOPENED;
                mnekf_detect_clear(d, det, n, ns, r);
                continue;
            }
        } else {
            det->seen[r] = -1.0;
        }
        for (int i = 0; i < n; i++) { /* the posterior's signatures: (I - K C) D */
            const double *Pi = Pr + ns * ns * i;
            const double S = Pi[AT(W1, W1)] + f->R;
            double K[MNEKF_MAX_STATES];
            for (int c = 0; c < ns; c++) K[c] = Pi[AT(c, W1)] / S;
            for (int h = 0; h < m; h++) {
                double *D = det->D + (HYP(r, h) * n + i) * 2 * ns;
                for (int q = 0; q < 2; q++) {
                    const double rho = D[q * ns + W1];
                    for (int c = 0; c < ns; c++) D[q * ns + c] -= K[c] * rho;
                }
            }
        }
    }
}

void mnekf_detect_keep(const mnekf_filter *f, const mnekf_detection *d, mnekf_detector *det, int runs, int n,
                       const double *u, const mnekf_record *out)
{
    const int ns = f->states, m = d->hypotheses;
    for (int r = 0; r < runs; r++) {
        det->T2_last[r] = out->T2[r];
        if (!following(d, det, r)) continue;
        for (int i = 0; i < n; i++) { /* the signatures through the prediction: D <- F D */
            double xi[MNEKF_MAX_STATES], F[MNEKF_MAX_STATES * MNEKF_MAX_STATES];
            memcpy(xi, out->members + ns * (n * r + i), (size_t)ns * sizeof(double));
            if (ns == 6) transition(f, xi, u[r], F, 6);
            else transition(f, xi, u[r], F, 5);
            for (int h = 0; h < m; h++) {
                if (det->start[HYP(r, h)] < 0.0) continue;
                double *D = det->D + (HYP(r, h) * n + i) * 2 * ns;
                for (int q = 0; q < 2; q++) {
                    double v[MNEKF_MAX_STATES];
                    memcpy(v, D + q * ns, (size_t)ns * sizeof(double));
                    /* rows mL.. of F are unit rows (random walks, every discretisation): those
                     * entries of D stay as they are, exactly what the product gives */
                    for (int c = 0; c < ML; c++) {
                        double sum = 0.0;
                        for (int k = 0; k < ns; k++) sum += F[AT(c, k)] * v[k];
                        D[q * ns + c] = sum;
                    }
                }
            }
        }
    }
}

void mnekf_detect_after_steps(const mnekf_detection *d, const mnekf_detector *det, const mnekf_loads *loads,
                              int runs, int n)
{
    for (int r = 0; r < runs; r++)
        for (int i = 0; i < n; i++)
            if (loads->found[n * r + i] != 0.0) {
                mnekf_detect_stepped(d, det, r);
                break;
            }
}

void mnekf_detect_stepped(const mnekf_detection *d, const mnekf_detector *det, int run)
{
    for (int h = 0; h < d->hypotheses; h++)
        if (det->start[HYP(run, h)] >= 0.0) det->stepped[HYP(run, h)] = 1.0;
}

int mnekf_online_step(mnekf_online *s, double u, double y)
{
    const unsigned char *reset = NULL;
    while (s->next_reset < s->n_resets && s->reset_samples[s->next_reset] < s->sample) s->next_reset++;
    if (s->next_reset < s->n_resets && s->reset_samples[s->next_reset] == s->sample)
        reset = s->reset_masks + (long)s->n * s->next_reset;
    if (s->detection) {
        if (reset) mnekf_detect_clear(s->detection, s->detector, s->n, s->filter->states, 0);
        mnekf_detect(s->filter, s->detection, s->detector, 1, s->n, s->sample, s->x, s->P, &y);
    }
    const int status = mnekf_step(s->filter, s->layer, 1, s->n, s->x, s->P, s->scores, s->innovation, s->S,
                                  s->x0, reset, &u, &y, &s->record, s->loads, &s->failed);
    if (status != MNEKF_OK) return status;
    if (s->detection) {
        if (s->loads) mnekf_detect_after_steps(s->detection, s->detector, s->loads, 1, s->n);
        mnekf_detect_keep(s->filter, s->detection, s->detector, 1, s->n, &u, &s->record);
    }
    s->sample++;
    mnekf_window *w = s->innovations;
    if (!w) return MNEKF_OK;
    for (int i = 0; i < s->n; i++) {
        w->nu[(long)s->n * w->filled + i] = s->innovation[i];
        w->S[(long)s->n * w->filled + i] = s->S[i];
    }
    if (++w->filled < w->window) return MNEKF_OK;
    w->filled = 0;
    return MNEKF_WINDOW_FULL;
}

void mnekf_columns(const mnekf_filter *f, int n, const mnekf_record *record, double *out)
{
    const int ns = f->states, joint = ns > PSI, fused = 5 + joint, member_columns = 7 + joint;
    for (int j = 0; j < 4; j++) out[j] = record->x[j];
    out[4] = record->T2[0];
    if (joint) out[5] = (1.0 / f->T1 + record->x[INV_T2]) / record->x[PSI];
    for (int i = 0; i < n; i++) {
        const double *state = record->members + ns * i;
        double *member = out + fused + member_columns * i;
        for (int j = 0; j < 4; j++) member[j] = state[j];
        member[4] = 1.0 / state[INV_T2];
        if (joint) member[5] = (1.0 / f->T1 + state[INV_T2]) / state[PSI];
        member[5 + joint] = record->weights[i];
        member[6 + joint] = record->scores[i];
    }
}

int mnekf_online_row(mnekf_online *s, double u, double y, double *out)
{
    const int status = mnekf_online_step(s, u, y);
    if (status != MNEKF_OK && status != MNEKF_WINDOW_FULL) return status;
    mnekf_columns(s->filter, s->n, &s->record, out);
    if (s->detection) {
        const int joint = s->filter->states > PSI;
        out[5 + joint + (7 + joint) * s->n] = mnekf_change_flag(s->detector->detected[0]);
    }
    return status;
}

int mnekf_run(const mnekf_filter *f, const mnekf_layer *l, int runs, int n, int N, double *x, double *P,
              double *scores, double *innovation, double *S, const double *x0, int n_resets,
              const int *reset_samples, const unsigned char *reset_masks, const double *u, const double *y,
              const mnekf_record *out, const mnekf_detection *d, mnekf_detector *det, double *changes,
              mnekf_loads *loads, int *status, int *failed)
{
    const int m = runs * n, ns = f->states;
    int next_reset = 0;
    mnekf_record at = *out;
    *status = MNEKF_OK;
    *failed = -1;
    for (int k = 0; k < N; k++) {
        const unsigned char *reset = NULL;
        while (next_reset < n_resets && reset_samples[next_reset] < k) next_reset++;
        if (next_reset < n_resets && reset_samples[next_reset] == k) reset = reset_masks + n * next_reset;
        if (d) {
            if (reset)
                for (int r = 0; r < runs; r++) mnekf_detect_clear(d, det, n, ns, r);
            mnekf_detect(f, d, det, runs, n, k, x, P, y + k * runs);
            for (int r = 0; r < runs; r++) changes[k * runs + r] = det->detected[r];
        }
        *status = mnekf_step(f, l, runs, n, x, P, scores, innovation, S, x0, reset, u + k * runs,
                             y + k * runs, &at, loads, failed);
        if (*status != MNEKF_OK) return k;
        if (d) {
            if (loads) mnekf_detect_after_steps(d, det, loads, runs, n);
            mnekf_detect_keep(f, d, det, runs, n, u + k * runs, &at);
        }
        at.x += ns * runs;
        at.T2 += runs;
        at.members += ns * m;
        at.P_diag += ns * m;
        at.weights += m;
        at.scores += m;
        at.innovations += m;
    }
    return N;
}
