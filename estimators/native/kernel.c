/* The native core of the estimators; see kernel.h. Each function mirrors its numpy
 * reference operation by operation (the same expressions in the same order), so the two
 * agree to round-off; compile without floating-point contraction (-ffp-contract=off). */
#include <math.h>
#include <string.h>

#include "kernel.h"
#include "zoh_closed_form.h"

enum { W1 = 0, W2 = 1, MS = 2, ML = 3, INV_T2 = 4 };
#define AT(r, c) ((r) * MNEKF_STATES + (c))

static double clip(double value, double lo, double hi)
{
    /* comparisons are false for NaN: a NaN passes through and is caught by the check */
    if (value < lo) value = lo;
    if (value > hi) value = hi;
    return value;
}

static void symmetrise(double *P)
{
    double out[25];
    for (int r = 0; r < 5; r++)
        for (int c = 0; c < 5; c++)
            out[AT(r, c)] = (P[AT(r, c)] + P[AT(c, r)]) * 0.5;
    memcpy(P, out, sizeof out);
}

/* Measurement update with C = [1 0 0 0 0], Joseph form without its products by 0 and 1
 * (see FilterBank.update): A = P - K p^T, P = A + (R K - A e1) K^T, p = row 0 of P. */
static void update_one(const mnekf_filter *f, double *x, double *P, double y, double *innovation, double *S)
{
    double p[5], K[5], A[25];
    for (int j = 0; j < 5; j++) p[j] = P[AT(W1, j)];
    const double s = p[W1] + f->R;
    for (int j = 0; j < 5; j++) K[j] = p[j] / s;
    const double nu = y - x[W1];
    for (int j = 0; j < 5; j++) x[j] += K[j] * nu;
    for (int r = 0; r < 5; r++)
        for (int c = 0; c < 5; c++)
            A[AT(r, c)] = P[AT(r, c)] - K[r] * p[c];
    for (int r = 0; r < 5; r++) {
        const double g = f->R * K[r] - A[AT(r, W1)];
        for (int c = 0; c < 5; c++)
            P[AT(r, c)] = A[AT(r, c)] + g * K[c];
    }
    symmetrise(P);
    x[INV_T2] = clip(x[INV_T2], f->lo, f->hi);
    *innovation = nu;
    *S = s;
}

/* One Euler step of h (Eq. 8-9): x <- x + h f(x, u), F = I + h J(x). */
static void euler(const mnekf_filter *f, double *x, double u, double h, double *F)
{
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

static void matmul(const double *A, const double *B, double *out)
{
    for (int r = 0; r < 5; r++)
        for (int c = 0; c < 5; c++) {
            double sum = 0.0;
            for (int k = 0; k < 5; k++) sum += A[AT(r, k)] * B[AT(k, c)];
            out[AT(r, c)] = sum;
        }
}

/* Exact zero-order hold: z = [w1, w2, ms, mL, me], rows w1..ms of expm(M Ts) z, and the
 * Jacobian with the column d expm(M Ts)/d theta z for 1/T2. */
static void zoh(const mnekf_filter *f, double *x, double u, double *F)
{
    double phi[15], dphi[15];
    zoh_blocks(x[INV_T2], f->T1, f->Tc, f->Ts, phi, dphi);
    const double z[5] = {x[W1], x[W2], x[MS], x[ML], u};
    memset(F, 0, 25 * sizeof(double));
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
    }
    F[AT(ML, ML)] = 1.0;
    F[AT(INV_T2, INV_T2)] = 1.0;
    for (int r = 0; r < 3; r++) x[r] = next[r];
}

/* Prediction (Eq. 8-10): x <- f_d(x, u), P <- F P F^T + Q, symmetrised, 1/T2 clipped. */
static void predict_one(const mnekf_filter *f, double *x, double *P, double u)
{
    double F[25], T[25], Pn[25];
    if (f->discretisation == MNEKF_ZOH) {
        zoh(f, x, u, F);
    } else if (f->discretisation == MNEKF_SUBSTEPS) {
        const double h = f->Ts / f->substeps;
        double Fs[25], chained[25];
        euler(f, x, u, h, F);
        for (int s = 1; s < f->substeps; s++) {
            euler(f, x, u, h, Fs);
            matmul(Fs, F, chained);
            memcpy(F, chained, sizeof chained);
        }
    } else {
        euler(f, x, u, f->Ts, F);
    }
    matmul(F, P, T);
    for (int r = 0; r < 5; r++)
        for (int c = 0; c < 5; c++) {
            double sum = 0.0;
            for (int k = 0; k < 5; k++) sum += T[AT(r, k)] * F[AT(c, k)];
            Pn[AT(r, c)] = sum;
        }
    symmetrise(Pn);
    for (int i = 0; i < 25; i++) P[i] = Pn[i] + f->Q[i];
    x[INV_T2] = clip(x[INV_T2], f->lo, f->hi);
}

/* The Cholesky factorisation exists exactly for positive definite matrices. */
static int positive_definite(const double *A)
{
    double L[25] = {0};
    for (int j = 0; j < 5; j++) {
        double d = A[AT(j, j)];
        for (int k = 0; k < j; k++) d -= L[AT(j, k)] * L[AT(j, k)];
        if (!(d > 0.0)) return 0;
        L[AT(j, j)] = sqrt(d);
        for (int i = j + 1; i < 5; i++) {
            double v = A[AT(i, j)];
            for (int k = 0; k < j; k++) v -= L[AT(i, k)] * L[AT(j, k)];
            L[AT(i, j)] = v / L[AT(j, j)];
        }
    }
    return 1;
}

static int check_one(const double *x, const double *P)
{
    for (int i = 0; i < 5; i++)
        if (!isfinite(x[i])) return MNEKF_NOT_FINITE;
    for (int i = 0; i < 25; i++)
        if (!isfinite(P[i])) return MNEKF_NOT_FINITE;
    return positive_definite(P) ? MNEKF_OK : MNEKF_NOT_POSITIVE_DEFINITE;
}

void mnekf_bank_update(const mnekf_filter *f, int m, double *x, double *P, const double *y,
                       double *innovation, double *S)
{
    for (int i = 0; i < m; i++)
        update_one(f, x + 5 * i, P + 25 * i, y[i], innovation + i, S + i);
}

void mnekf_bank_predict(const mnekf_filter *f, int m, double *x, double *P, const double *u)
{
    for (int i = 0; i < m; i++)
        predict_one(f, x + 5 * i, P + 25 * i, u[i]);
}

int mnekf_bank_check(int m, const double *x, const double *P, int *reason)
{
    for (int i = 0; i < m; i++) {
        const int status = check_one(x + 5 * i, P + 25 * i);
        if (status != MNEKF_OK) {
            *reason = status;
            return i;
        }
    }
    *reason = MNEKF_OK;
    return -1;
}

void mnekf_bank_reset(const mnekf_filter *f, int m, double *x, double *P, const double *theta0,
                      const unsigned char *mask)
{
    for (int i = 0; i < m; i++)
        if (mask[i]) {
            x[5 * i + INV_T2] = theta0[i];
            memcpy(P + 25 * i, f->P0, 25 * sizeof(double));
        }
}

/* The second layer and the record of one run's members (Eq. 11-14). */
static void weigh_and_record(const mnekf_layer *l, int n, int r, const double *x, const double *P,
                             double *scores, const double *innovation, double y, const mnekf_record *out)
{
    double *weights = out->weights + r * n; /* first the inverse errors, then normalised */
    double total = 0.0;
    for (int i = 0; i < n; i++) {
        const double error = l->posterior ? y - x[5 * i + W1] : innovation[i];
        scores[i] = l->decay * scores[i] + l->gain * fabs(error);
        weights[i] = 1.0 / (scores[i] + l->floor);
        total += weights[i];
    }
    for (int i = 0; i < n; i++) weights[i] /= total;
    double *fused = out->x + 5 * r;
    double T2 = 0.0;
    for (int j = 0; j < 5; j++) {
        double sum = 0.0;
        for (int i = 0; i < n; i++) sum += weights[i] * x[5 * i + j];
        fused[j] = sum;
    }
    for (int i = 0; i < n; i++) T2 += weights[i] / x[5 * i + INV_T2];
    fused[INV_T2] = 1.0 / T2; /* the fused state carries 1/T2 of the fused T2 (Eq. 14 fuses T2) */
    out->T2[r] = T2;
    memcpy(out->members + 5 * n * r, x, 5 * n * sizeof(double));
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < 5; j++) out->P_diag[5 * (n * r + i) + j] = P[25 * i + AT(j, j)];
        out->scores[n * r + i] = scores[i];
        out->innovations[n * r + i] = innovation[i];
    }
}

int mnekf_step(const mnekf_filter *f, const mnekf_layer *l, int runs, int n, double *x, double *P,
               double *scores, double *innovation, double *S, const double *theta0,
               const unsigned char *reset, const double *u, const double *y, const mnekf_record *out,
               int *failed)
{
    const int m = runs * n;
    if (reset) /* the members' mask, the same for every run */
        for (int r = 0; r < runs; r++)
            mnekf_bank_reset(f, n, x + 5 * n * r, P + 25 * n * r, theta0 + n * r, reset);
    for (int i = 0; i < m; i++)
        update_one(f, x + 5 * i, P + 25 * i, y[i / n], innovation + i, S + i);
    for (int r = 0; r < runs; r++)
        weigh_and_record(l, n, r, x + 5 * n * r, P + 25 * n * r, scores + n * r, innovation + n * r, y[r], out);
    for (int i = 0; i < m; i++)
        predict_one(f, x + 5 * i, P + 25 * i, u[i / n]);
    int reason;
    *failed = mnekf_bank_check(m, x, P, &reason);
    return reason;
}

int mnekf_online_step(mnekf_online *s, double u, double y)
{
    const unsigned char *reset = NULL;
    while (s->next_reset < s->n_resets && s->reset_samples[s->next_reset] < s->sample) s->next_reset++;
    if (s->next_reset < s->n_resets && s->reset_samples[s->next_reset] == s->sample)
        reset = s->reset_masks + (long)s->n * s->next_reset;
    const int status = mnekf_step(s->filter, s->layer, 1, s->n, s->x, s->P, s->scores, s->innovation, s->S,
                                  s->theta0, reset, &u, &y, &s->record, &s->failed);
    if (status == MNEKF_OK) s->sample++;
    return status;
}

void mnekf_columns(int n, const mnekf_record *record, double *out)
{
    for (int j = 0; j < 4; j++) out[j] = record->x[j];
    out[4] = record->T2[0];
    for (int i = 0; i < n; i++) {
        double *member = out + 5 + 7 * i;
        for (int j = 0; j < 4; j++) member[j] = record->members[5 * i + j];
        member[4] = 1.0 / record->members[5 * i + INV_T2];
        member[5] = record->weights[i];
        member[6] = record->scores[i];
    }
}

int mnekf_run(const mnekf_filter *f, const mnekf_layer *l, int runs, int n, int N, double *x, double *P,
              double *scores, double *innovation, double *S, const double *theta0, int n_resets,
              const int *reset_samples, const unsigned char *reset_masks, const double *u, const double *y,
              const mnekf_record *out, int *status, int *failed)
{
    const int m = runs * n;
    int next_reset = 0;
    mnekf_record at = *out;
    *status = MNEKF_OK;
    *failed = -1;
    for (int k = 0; k < N; k++) {
        const unsigned char *reset = NULL;
        while (next_reset < n_resets && reset_samples[next_reset] < k) next_reset++;
        if (next_reset < n_resets && reset_samples[next_reset] == k) reset = reset_masks + n * next_reset;
        *status = mnekf_step(f, l, runs, n, x, P, scores, innovation, S, theta0, reset, u + k * runs,
                             y + k * runs, &at, failed);
        if (*status != MNEKF_OK) return k;
        at.x += 5 * runs;
        at.T2 += runs;
        at.members += 5 * m;
        at.P_diag += 5 * m;
        at.weights += m;
        at.scores += m;
        at.innovations += m;
    }
    return N;
}
