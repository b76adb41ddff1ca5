/* The MNEKF as a discrete-time FMU model over the shared FMI 2.0 framework.
 *
 * Included by the generated model.c after its value references (VR_*), N_MEMBERS and
 * VARIABLES table, and before the framework. The estimation itself is the project's one
 * native kernel (estimators/native/kernel.c, in the same translation unit): this file only
 * maps the FMU's variables onto the kernel's buffers, which live in r[] so that the FMU
 * state (get, set, serialise) holds the whole estimator.
 *
 * One fmi2DoStep(t, Ts) is one sample: the measurement w1 and the torque me set before the
 * step are the sample at t; after the step the outputs are that sample's estimate x(k|k)
 * (available one sampling period later, as on a digital drive where the estimator
 * computes during the period). A reset input rising above 0.5 puts its member back to its
 * initial T2 and P0 at that sample. */
#include <math.h>
#include <stdio.h>
#include <string.h>

/* The kernel's functions are this FMU's own: hidden, so that only the fmi2* functions are
 * exported (two estimator FMUs loaded into one process with RTLD_GLOBAL would otherwise
 * interpose each other's mnekf_* symbols). Compilers without the pragma export nothing but
 * what is marked for export (MSVC) or ignore it. The C library's headers come first: their
 * declarations must keep the default visibility. */
#if defined(__GNUC__) || defined(__clang__)
#pragma GCC visibility push(hidden)
#endif
#include "kernel.c"
#if defined(__GNUC__) || defined(__clang__)
#pragma GCC visibility pop
#endif

#define N N_MEMBERS

static void filter_settings(const double *r, mnekf_filter *f, mnekf_layer *l)
{
    int i;
    memset(f, 0, sizeof *f);
    f->states = N_X;
    f->T1 = r[VR_T1];
    f->Tc = r[VR_TC];
    f->Ts = r[VR_SAMPLE_TIME];
    f->R = r[VR_R];
    for (i = 0; i < N_X; i++) {
        f->Q[(N_X + 1) * i] = r[VR_Q + i];
        f->P0[(N_X + 1) * i] = r[VR_P0 + i];
    }
    f->lo = 1.0 / r[VR_T2_MAX];
    f->hi = 1.0 / r[VR_T2_MIN];
#if N_X > 5 /* estimators.FilterConfig.psi_bounds */
    f->psi_lo = (1.0 / f->T1 + f->lo) / r[VR_TC_MAX];
    f->psi_hi = (1.0 / f->T1 + f->hi) / r[VR_TC_MIN];
#endif
    f->discretisation = (int)r[VR_DISCRETISATION];
    f->substeps = (int)r[VR_SUBSTEPS];
    {
        const double beta = r[VR_BETA], gamma = r[VR_GAMMA], Ts = r[VR_SAMPLE_TIME];
        const double decay = beta > 0.0 ? exp(-beta * Ts) : 1.0;
        l->decay = decay;
        l->gain = beta > 0.0 ? gamma * (1.0 - decay) / beta : gamma * Ts; /* Eq. (11), exact for a held error */
    }
    l->floor = r[VR_ERROR_FLOOR];
    l->posterior = r[VR_POSTERIOR] > 0.5;
}

static mnekf_record record_in(double *r)
{
    double *b = r + VR_BLOCK, *m = b + N_X + 1;
    mnekf_record record = {b, b + N_X, m, m + N_X * N, m + 2 * N_X * N, m + (2 * N_X + 1) * N,
                           m + (2 * N_X + 2) * N};
    return record;
}

#ifdef CHANGE_DETECTION
/* The kernel's change detection (estimators/changes.py) on the FMU's parameters, its state in r[]. */
static void detection_settings(const double *r, mnekf_detection *d, mnekf_detector *det)
{
    d->threshold = r[VR_CHANGES_THRESHOLD];
    d->armed_level = r[VR_CHANGES_ARMED_BELOW] * r[VR_P0 + 4];
    d->spacing = SPACING_SAMPLES;
    d->hypotheses = HYPOTHESES;
    d->repeats = (int)(r[VR_CHANGES_REPEATS] + 0.5);
    /* ChangeDetection.samples */
    d->settle = (int)(r[VR_CHANGES_SETTLE] / r[VR_SAMPLE_TIME] + 0.5);
    if (d->settle < 1) d->settle = 1;
    d->confirm = (int)(r[VR_CHANGES_CONFIRM] / r[VR_SAMPLE_TIME] + 0.5);
    if (d->confirm < 1) d->confirm = 1;
    d->reopen = r[VR_CHANGES_REOPEN];
    d->reopen_within = r[VR_CHANGES_REOPEN_WITHIN];
    d->reopen_after = (int)(r[VR_CHANGES_REOPEN_AFTER] / r[VR_SAMPLE_TIME] + 0.5);
    if (d->reopen_after < 1) d->reopen_after = 1;
    d->reopen_hold = (int)(r[VR_CHANGES_REOPEN_HOLD] / r[VR_SAMPLE_TIME] + 0.5);
    det->D = r + VR_DETECTOR_D;
    det->a = r + VR_DETECTOR_A;
    det->J = r + VR_DETECTOR_J;
    det->start = r + VR_DETECTOR_START;
    det->start_T2 = r + VR_DETECTOR_START_T2;
    det->stepped = r + VR_DETECTOR_STEPPED;
    det->T2_last = r + VR_DETECTOR_T2_LAST;
    det->last = r + VR_DETECTOR_LAST;
    det->chain = r + VR_DETECTOR_CHAIN;
    det->detected = r + VR_DETECTOR_DETECTED;
    det->stopped = r + VR_DETECTOR_STOPPED;
    det->T2_before = r + VR_DETECTOR_T2_BEFORE;
    det->seen = r + VR_DETECTOR_SEEN;
}
#endif

#ifdef LOAD_STEPS
/* The kernel's load-step test (estimators/load_steps.py) on the FMU's parameters, its state in r[]. */
static void load_settings(double *r, mnekf_load_steps *settings, mnekf_loads *loads)
{
    settings->walk = r[VR_LOADS_WALK];
    settings->threshold = r[VR_LOADS_THRESHOLD];
    settings->armed_below = r[VR_LOADS_ARMED_BELOW];
    settings->fit_max = r[VR_LOADS_FIT_MAX];
    settings->window = LOAD_WINDOW;
    settings->settle = (int)(r[VR_LOADS_SETTLE] + 0.5);
    settings->fit_window = LOAD_FIT_WINDOW;
    loads->settings = settings;
    loads->D = r + VR_LOADS_D;
    loads->a = r + VR_LOADS_A;
    loads->J = r + VR_LOADS_J;
    loads->onset = r + VR_LOADS_ONSET;
    loads->fitted = r + VR_LOADS_FITTED;
    loads->nis = r + VR_LOADS_NIS;
    loads->total = r + VR_LOADS_TOTAL;
    loads->seen = r + VR_LOADS_SEEN;
    loads->armed = r + VR_LOADS_ARMED;
    loads->found = r + VR_LOADS_FOUND;
    loads->sample = (long)r[VR_LOADS_SAMPLE];
    loads->found_at = -1; /* the FMU's outputs do not use it */
}
#endif

/* The outputs are the estimator's columns: fused w1 w2 ms mL T2 [Tc], then per member
 * w1 w2 ms mL T2 [Tc] weight score (estimators/reporting.py), then with change detection
 * change, change_onset, change_T2_before. */
static void publish(double *r)
{
    mnekf_filter f;
    mnekf_layer l;
    const mnekf_record record = record_in(r);
    filter_settings(r, &f, &l);
    mnekf_columns(&f, N, &record, r + VR_OUTPUTS);
#ifdef CHANGE_DETECTION
    r[VR_CHANGE] = mnekf_change_flag(r[VR_DETECTOR_DETECTED]);
#endif
}

static int whole(double value) { return value == floor(value); }

static int model_initialize(double *r, char *message, size_t size)
{
    int i;
    const double lo = r[VR_T2_MIN], hi = r[VR_T2_MAX];
    double T2_sum = 0.0;
    if (!(r[VR_SAMPLE_TIME] > 0.0)) return snprintf(message, size, "Ts = %g s must be > 0", r[VR_SAMPLE_TIME]), 0;
    if (!(r[VR_R] > 0.0)) return snprintf(message, size, "R = %g must be > 0", r[VR_R]), 0;
    if (!(r[VR_T1] > 0.0) || !(r[VR_TC] > 0.0))
        return snprintf(message, size, "T1 = %g s and Tc = %g s must be > 0", r[VR_T1], r[VR_TC]), 0;
    if (!(r[VR_GAMMA] > 0.0) || !(r[VR_BETA] >= 0.0) || !(r[VR_ERROR_FLOOR] > 0.0))
        return snprintf(message, size, "gamma > 0, beta >= 0 and error_floor > 0 are required"), 0;
    if (!(0.0 < lo && lo < hi)) return snprintf(message, size, "0 < T2_min < T2_max is required"), 0;
    if (!whole(r[VR_DISCRETISATION]) || r[VR_DISCRETISATION] < 0 || r[VR_DISCRETISATION] > 2)
        return snprintf(message, size, "discretisation = %g: expected 0 (euler), 1 (substeps) or 2 (zoh)",
                        r[VR_DISCRETISATION]), 0;
    if (!whole(r[VR_SUBSTEPS]) || r[VR_SUBSTEPS] < 1 || r[VR_SUBSTEPS] > 1000)
        return snprintf(message, size, "substeps = %g: expected a whole number from 1 to 1000", r[VR_SUBSTEPS]), 0;
#if N_X > 5
    if (!(0.0 < r[VR_TC_MIN] && r[VR_TC_MIN] < r[VR_TC_MAX])) return snprintf(message, size, "0 < Tc_min < Tc_max is required"), 0;
    if ((int)r[VR_DISCRETISATION] != 2)
        return snprintf(message, size, "discretisation = %g: the shaft is identified with 2 (zoh) only",
                        r[VR_DISCRETISATION]), 0;
    for (i = 0; i < N; i++) {
        const double Tc = r[VR_TC_INITIAL + i];
        if (!(Tc >= r[VR_TC_MIN] && Tc <= r[VR_TC_MAX]))
            return snprintf(message, size, "NEKF%d.Tc_initial = %g s must lie in [Tc_min, Tc_max] = [%g, %g] s",
                            i + 1, Tc, r[VR_TC_MIN], r[VR_TC_MAX]), 0;
    }
#endif
    for (i = 0; i < N_X; i++) {
        if (!(r[VR_P0 + i] > 0.0)) return snprintf(message, size, "P0[%d] = %g must be > 0", i + 1, r[VR_P0 + i]), 0;
        if (!(r[VR_Q + i] >= 0.0)) return snprintf(message, size, "Q[%d] = %g must be >= 0", i + 1, r[VR_Q + i]), 0;
    }
    for (i = 0; i < N; i++) {
        const double T2 = r[VR_T2_INITIAL + i];
        if (!(T2 > 0.0) || T2 < lo || T2 > hi)
            return snprintf(message, size, "T2_initial[%d] = %g s must lie in [T2_min, T2_max] = [%g, %g] s", i + 1,
                            T2, lo, hi), 0;
    }
    memset(r + VR_INTERNAL, 0, (N_REALS - VR_INTERNAL) * sizeof(double));
#ifdef CHANGE_DETECTION
    if (!(r[VR_CHANGES_THRESHOLD] > 0.0) || !(0.0 < r[VR_CHANGES_ARMED_BELOW] && r[VR_CHANGES_ARMED_BELOW] < 1.0)
        || !(r[VR_CHANGES_CONFIRM] > 0.0) || !(r[VR_CHANGES_SETTLE] > 0.0)
        || !(r[VR_CHANGES_SETTLE] < HYPOTHESES * SPACING_SAMPLES * r[VR_SAMPLE_TIME])
        || !(r[VR_CHANGES_REPEATS] >= 1.0)
        || !(0.0 < r[VR_CHANGES_REOPEN] && r[VR_CHANGES_REOPEN] <= r[VR_CHANGES_THRESHOLD])
        || !(r[VR_CHANGES_REOPEN_AFTER] > 0.0) || !(r[VR_CHANGES_REOPEN_WITHIN] > 0.0)
        || !(r[VR_CHANGES_REOPEN_HOLD] >= 0.0))
        return snprintf(message, size, "changes: threshold > 0, 0 < armed_below < 1, confirm > 0, repeats >= 1, "
                                       "0 < reopen <= threshold, reopen_after > 0, reopen_within > 0, reopen_hold >= 0 and "
                                       "0 < settle < the window (%g s) are required",
                        HYPOTHESES * SPACING_SAMPLES * r[VR_SAMPLE_TIME]), 0;
    for (i = 0; i < HYPOTHESES; i++) r[VR_DETECTOR_START + i] = -1.0;
    r[VR_DETECTOR_LAST] = -1.0;
    r[VR_DETECTOR_SEEN] = -1.0;
    r[VR_CHANGE_ONSET] = 0.0;
    r[VR_CHANGE_T2_BEFORE] = 0.0;
#endif
#ifdef LOAD_STEPS
    if (!(r[VR_LOADS_WALK] > 0.0) || !(r[VR_LOADS_THRESHOLD] > 0.0) || !(r[VR_LOADS_FIT_MAX] > 0.0)
        || !(0.0 < r[VR_LOADS_ARMED_BELOW] && r[VR_LOADS_ARMED_BELOW] < 1.0) || !whole(r[VR_LOADS_SETTLE])
        || !(r[VR_LOADS_SETTLE] >= 1.0 && r[VR_LOADS_SETTLE] < LOAD_WINDOW))
        return snprintf(message, size, "load_steps: walk > 0, threshold > 0, fit_max > 0, 0 < armed_below < 1 and "
                                       "settle a whole number of samples from 1 to %d are required", LOAD_WINDOW - 1), 0;
    for (i = 0; i < N * LOAD_WINDOW; i++) r[VR_LOADS_ONSET + i] = -1.0;
#endif
    {
        mnekf_record record = record_in(r);
        double Tc_sum = 0.0;
        for (i = 0; i < N; i++) {
            const double theta = 1.0 / r[VR_T2_INITIAL + i];
            int j;
            r[VR_X0 + N_X * i + 4] = theta;
#if N_X > 5 /* psi = (1/T1 + 1/T2)/Tc, estimators.initial_states */
            r[VR_X0 + N_X * i + 5] = (1.0 / r[VR_T1] + theta) / r[VR_TC_INITIAL + i];
            Tc_sum += r[VR_TC_INITIAL + i] / N;
#endif
            for (j = 4; j < N_X; j++) {
                r[VR_X + N_X * i + j] = r[VR_X0 + N_X * i + j];
                record.members[N_X * i + j] = r[VR_X0 + N_X * i + j];
            }
            for (j = 0; j < N_X; j++) r[VR_P + N_X * N_X * i + (N_X + 1) * j] = r[VR_P0 + j];
            record.weights[i] = 1.0 / N;
            T2_sum += r[VR_T2_INITIAL + i] / N;
        }
        record.T2[0] = T2_sum; /* before the first sample: equal weights, Eq. (14) */
        record.x[4] = 1.0 / T2_sum;
#if N_X > 5
        record.x[5] = (1.0 / r[VR_T1] + record.x[4]) / Tc_sum;
#else
        (void)Tc_sum;
#endif
    }
    publish(r);
    return 1;
}

static int model_step(double *r, double time, char *message, size_t size)
{
    mnekf_filter f;
    mnekf_layer l;
    unsigned char reset[N];
    int i, any = 0, failed = -1, status;
    const double u = r[VR_ME], y = r[VR_W1];
    mnekf_record record = record_in(r);
#ifdef CHANGE_DETECTION
    /* the sample's index: the FMU steps once per Ts from its start (the kernel's ring and
     * its intervals count samples) */
    const long sample = (long)r[VR_DETECTOR_SAMPLE];
    mnekf_detection d;
    mnekf_detector det;
    detection_settings(r, &d, &det);
#endif
#ifdef LOAD_STEPS
    mnekf_load_steps load_steps;
    mnekf_loads loads_state, *loads = &loads_state;
    load_settings(r, &load_steps, loads);
#else
    mnekf_loads *loads = NULL;
#endif
    filter_settings(r, &f, &l);
    for (i = 0; i < N; i++) { /* a rising edge of the reset input */
        const int high = r[VR_RESET + i] > 0.5;
        reset[i] = high && !(r[VR_RESET_PREVIOUS + i] > 0.5);
        any |= reset[i];
        r[VR_RESET_PREVIOUS + i] = high;
    }
#ifdef CHANGE_DETECTION
    if (any) mnekf_detect_clear(&d, &det, N, N_X, 0);
    mnekf_detect(&f, &d, &det, 1, N, sample, r + VR_X, r + VR_P, &y);
#endif
    status = mnekf_step(&f, &l, 1, N, r + VR_X, r + VR_P, r + VR_SCORES, r + VR_INNOVATION, r + VR_S,
                        r + VR_X0, any ? reset : NULL, &u, &y, &record, loads, &failed);
    if (status != MNEKF_OK) {
        snprintf(message, size, "NEKF%d diverged at t = %g s: %s", failed + 1, time,
                 status == MNEKF_NOT_FINITE ? "state or covariance is not finite"
                                            : "covariance P is no longer positive definite");
        return 0;
    }
#ifdef LOAD_STEPS
    r[VR_LOADS_SAMPLE] = (double)loads->sample;
#endif
#ifdef CHANGE_DETECTION
    if (loads) mnekf_detect_after_steps(&d, &det, loads, 1, N);
    mnekf_detect_keep(&f, &d, &det, 1, N, &u, &record);
    if (r[VR_DETECTOR_DETECTED] > 0.0) {
        r[VR_CHANGE_ONSET] = (double)(sample + 1 - (long)r[VR_DETECTOR_DETECTED]) * r[VR_SAMPLE_TIME];
        r[VR_CHANGE_T2_BEFORE] = r[VR_DETECTOR_T2_BEFORE];
    } else if (r[VR_DETECTOR_DETECTED] == MNEKF_REOPENED) {
        r[VR_CHANGE_T2_BEFORE] = r[VR_DETECTOR_T2_BEFORE];
    }
    r[VR_DETECTOR_SAMPLE] = (double)(sample + 1);
#endif
    publish(r);
    return 1;
}

static void model_start_values(double *r);
static void model_calculated_parameters(double *r) { (void)r; }
static void model_evaluate(double *r, double time) { (void)r, (void)time; }
