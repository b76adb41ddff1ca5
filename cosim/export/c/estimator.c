/* The MNEKF as a discrete-time FMU model over the shared FMI 2.0 framework.
 *
 * Included by the generated model.c after its value references (VR_*), N_MEMBERS, the
 * VARIABLES table, the project's one native kernel (estimators/native/kernel.c) and the
 * generated bind_state / initial_state (the kernel's state structs on r[], from
 * estimators/layout.py), and before the framework. The estimation is the kernel's
 * mnekf_sample, the function the in-process estimator calls; this file maps the FMU's
 * variables onto its settings. The whole state lives in r[], so that the FMU state (get, set,
 * serialise) holds the whole estimator.
 *
 * One fmi2DoStep(t, Ts) is one sample: the measurement w1 and the torque me set before the
 * step are the sample at t; after the step the outputs are that sample's estimate x(k|k)
 * (available one sampling period later, as on a digital drive where the estimator
 * computes during the period). A reset input rising above 0.5 puts its member back to its
 * initial T2 and P0 at that sample. */

#define N N_MEMBERS

static void filter_settings(const double *r, mnekf_filter *f, mnekf_layer *l)
{
    int i;
    memset(f, 0, sizeof *f);
    f->states = N_X;
    f->joint = SHAFT_IDENTIFIED;
    f->motor = MOTOR_IDENTIFIED;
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
#if MOTOR_IDENTIFIED /* estimators.FilterConfig.inv_T1_bounds */
    f->eta_lo = 1.0 / r[VR_T1_MAX];
    f->eta_hi = 1.0 / r[VR_T1_MIN];
#endif
#if SHAFT_IDENTIFIED /* estimators.FilterConfig.psi_bounds */
#if MOTOR_IDENTIFIED
    f->psi_lo = (f->eta_lo + f->lo) / r[VR_TC_MAX];
    f->psi_hi = (f->eta_hi + f->hi) / r[VR_TC_MIN];
#else
    f->psi_lo = (1.0 / f->T1 + f->lo) / r[VR_TC_MAX];
    f->psi_hi = (1.0 / f->T1 + f->hi) / r[VR_TC_MIN];
#endif
#endif
    f->discretisation = (int)r[VR_DISCRETISATION];
    f->substeps = (int)r[VR_SUBSTEPS];
    f->delay = MEASUREMENT_DELAY;
    f->torque_lag = r[VR_TORQUE_LAG];
    f->averaged = SPEED_AVERAGED;
#ifdef OPENING /* estimators.opening.WalkOpening */
    f->open_factor = r[VR_OPENING_FACTOR];
    f->open_informed = r[VR_OPENING_INFORMED];
    f->open_samples = (int)ceil(r[VR_OPENING_SECONDS] / r[VR_SAMPLE_TIME] - 1e-9);
    if (f->open_samples < 1) f->open_samples = 1;
#endif
    {
        const double beta = r[VR_BETA], gamma = r[VR_GAMMA], Ts = r[VR_SAMPLE_TIME];
        const double decay = beta > 0.0 ? exp(-beta * Ts) : 1.0;
        l->decay = decay;
        l->gain = beta > 0.0 ? gamma * (1.0 - decay) / beta : gamma * Ts; /* Eq. (11), exact for a held error */
    }
    l->floor = r[VR_ERROR_FLOOR];
    l->posterior = r[VR_POSTERIOR] > 0.5;
#ifdef LOST_MEMBERS /* estimators.mnekf.LostMembers */
    l->hold = 1;
    l->likelihood_decay = exp(-r[VR_SAMPLE_TIME] / r[VR_LOST_WINDOW]);
    l->margin = r[VR_LOST_MARGIN];
    l->spread = r[VR_LOST_SPREAD];
    l->converged = r[VR_LOST_CONVERGED];
#endif
}

static mnekf_record record_in(double *r)
{
    double *b = r + VR_BLOCK, *m = b + N_X + 1;
    mnekf_record record = {b, b + N_X, m, m + N_X * N, m + 2 * N_X * N, m + (2 * N_X + 1) * N,
                           m + (2 * N_X + 2) * N};
    return record;
}

#ifdef CHANGE_DETECTION
/* ChangeDetection.samples: a duration in samples, at least `least`. */
static int samples_of(double seconds, double Ts, int least)
{
    const int k = (int)(seconds / Ts + 0.5);
    return k < least ? least : k;
}

/* The kernel's change detection (estimators/changes.py) on the FMU's parameters. */
static void detection_settings(const double *r, mnekf_detection *d)
{
    const double Ts = r[VR_SAMPLE_TIME];
    d->threshold = r[VR_CHANGES_THRESHOLD];
    d->armed_level = r[VR_CHANGES_ARMED_BELOW] * r[VR_P0 + 4];
    d->settled_within = r[VR_CHANGES_SETTLED_WITHIN];
    d->settled_check = samples_of(MNEKF_SETTLED_CHECK, Ts, 1);
    d->settled_checks = (int)(r[VR_CHANGES_SETTLED_FOR] / MNEKF_SETTLED_CHECK + 0.5);
    d->spacing = SPACING_SAMPLES;
    d->repeats = (int)(r[VR_CHANGES_REPEATS] + 0.5);
    d->settle = samples_of(r[VR_CHANGES_SETTLE], Ts, 1);
    d->confirm = samples_of(r[VR_CHANGES_CONFIRM], Ts, 1);
    d->reopen = r[VR_CHANGES_REOPEN];
    d->reopen_within = r[VR_CHANGES_REOPEN_WITHIN];
    d->reopen_after = samples_of(r[VR_CHANGES_REOPEN_AFTER], Ts, 1);
    d->reopen_hold = samples_of(r[VR_CHANGES_REOPEN_HOLD], Ts, 0);
}
#endif

#ifdef LOAD_STEPS
/* The kernel's load-step test (estimators/load_steps.py) on the FMU's parameters. */
static void load_settings(const double *r, mnekf_load_steps *settings)
{
    settings->walk = r[VR_LOADS_WALK];
    settings->threshold = r[VR_LOADS_THRESHOLD];
    settings->armed_below = r[VR_LOADS_ARMED_BELOW];
    settings->fit_max = r[VR_LOADS_FIT_MAX];
    settings->window = LOAD_WINDOW;
    settings->settle = (int)(r[VR_LOADS_SETTLE] + 0.5);
    settings->fit_window = LOAD_FIT_WINDOW;
}
#endif

/* The outputs are the estimator's columns: fused w1 w2 ms mL T2 [Tc] [T1], then per member
 * w1 w2 ms mL T2 [Tc] [T1] weight score (estimators/reporting.py), then with change detection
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
    if (!(r[VR_TORQUE_LAG] >= 0.0 && r[VR_TORQUE_LAG] <= MAX_TORQUE_LAG))
        return snprintf(message, size, "torque_lag = %g s: expected a time constant from 0 to %g s", r[VR_TORQUE_LAG],
                        MAX_TORQUE_LAG), 0;
#if MOTOR_IDENTIFIED
    if (!(0.0 < r[VR_T1_MIN] && r[VR_T1_MIN] <= r[VR_T1] && r[VR_T1] <= r[VR_T1_MAX]))
        return snprintf(message, size, "0 < T1_min <= T1 <= T1_max is required"), 0;
    if ((int)r[VR_DISCRETISATION] != 2)
        return snprintf(message, size, "discretisation = %g: T1 is identified with 2 (zoh) only",
                        r[VR_DISCRETISATION]), 0;
#endif
#if SHAFT_IDENTIFIED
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
#ifdef CHANGE_DETECTION
    if (!(r[VR_CHANGES_THRESHOLD] > 0.0) || !(0.0 < r[VR_CHANGES_ARMED_BELOW] && r[VR_CHANGES_ARMED_BELOW] < 1.0)
        || !(r[VR_CHANGES_CONFIRM] > 0.0) || !(r[VR_CHANGES_SETTLE] > 0.0)
        || !(r[VR_CHANGES_SETTLE] < HYPOTHESES * SPACING_SAMPLES * r[VR_SAMPLE_TIME])
        || !(r[VR_CHANGES_REPEATS] >= 1.0)
        || !(0.0 < r[VR_CHANGES_REOPEN] && r[VR_CHANGES_REOPEN] <= r[VR_CHANGES_THRESHOLD])
        || !(r[VR_CHANGES_REOPEN_AFTER] > 0.0) || !(r[VR_CHANGES_REOPEN_WITHIN] > 0.0)
        || !(r[VR_CHANGES_REOPEN_HOLD] >= 0.0) || !(r[VR_CHANGES_SETTLED_WITHIN] > 0.0)
        || !(r[VR_CHANGES_SETTLED_FOR] >= 0.0 && r[VR_CHANGES_SETTLED_FOR] <= 1e6) /* in range of the cast below */
        || r[VR_CHANGES_SETTLED_FOR] != (double)(long)(r[VR_CHANGES_SETTLED_FOR] / MNEKF_SETTLED_CHECK + 0.5) * MNEKF_SETTLED_CHECK)
        return snprintf(message, size, "changes: threshold > 0, 0 < armed_below < 1, settled_within > 0, settled_for "
                                       "whole seconds >= 0, "
                                       "confirm > 0, repeats >= 1, "
                                       "0 < reopen <= threshold, reopen_after > 0, reopen_within > 0, reopen_hold >= 0 and "
                                       "0 < settle < the window (%g s) are required",
                        HYPOTHESES * SPACING_SAMPLES * r[VR_SAMPLE_TIME]), 0;
#endif
#ifdef LOST_MEMBERS
    if (!(r[VR_LOST_WINDOW] > 0.0) || !(r[VR_LOST_MARGIN] > 0.0) || !(r[VR_LOST_SPREAD] > 0.0)
        || !(0.0 < r[VR_LOST_CONVERGED] && r[VR_LOST_CONVERGED] < 1.0))
        return snprintf(message, size, "lost_members: window > 0, margin > 0, spread > 0 and 0 < converged < 1 are "
                                       "required"), 0;
#endif
#ifdef OPENING
    if (!(r[VR_OPENING_FACTOR] > 1.0) || !(r[VR_OPENING_SECONDS] > 0.0)
        || !(0.0 < r[VR_OPENING_INFORMED] && r[VR_OPENING_INFORMED] < 1.0))
        return snprintf(message, size, "opening: factor > 1, seconds > 0 and 0 < informed < 1 are required"), 0;
#endif
#ifdef LOAD_STEPS
    if (!(r[VR_LOADS_WALK] > 0.0) || !(r[VR_LOADS_THRESHOLD] > 0.0) || !(r[VR_LOADS_FIT_MAX] > 0.0)
        || !(0.0 < r[VR_LOADS_ARMED_BELOW] && r[VR_LOADS_ARMED_BELOW] < 1.0) || !whole(r[VR_LOADS_SETTLE])
        || !(r[VR_LOADS_SETTLE] >= 1.0 && r[VR_LOADS_SETTLE] < LOAD_WINDOW))
        return snprintf(message, size, "load_steps: walk > 0, threshold > 0, fit_max > 0, 0 < armed_below < 1 and "
                                       "settle a whole number of samples from 1 to %d are required", LOAD_WINDOW - 1), 0;
#endif
    memset(r + VR_INTERNAL, 0, (N_REALS - VR_INTERNAL) * sizeof(double));
    initial_state(r);
#ifdef CHANGE_DETECTION
    r[VR_CHANGE_ONSET] = 0.0;
    r[VR_CHANGE_T2_BEFORE] = 0.0;
#endif
    {
        mnekf_record record = record_in(r);
        double Tc_sum = 0.0;
        for (i = 0; i < N; i++) {
            const double theta = 1.0 / r[VR_T2_INITIAL + i];
            int j;
            r[VR_BANK_X0 + N_X * i + 4] = theta;
#if MOTOR_IDENTIFIED /* 1/T1 last, estimators.initial_states */
            r[VR_BANK_X0 + N_X * i + N_X - 1] = 1.0 / r[VR_T1];
#endif
#if SHAFT_IDENTIFIED /* psi = (1/T1 + 1/T2)/Tc, estimators.initial_states */
            r[VR_BANK_X0 + N_X * i + 5] = (1.0 / r[VR_T1] + theta) / r[VR_TC_INITIAL + i];
            Tc_sum += r[VR_TC_INITIAL + i] / N;
#endif
            for (j = 4; j < N_X; j++) {
                r[VR_BANK_X + N_X * i + j] = r[VR_BANK_X0 + N_X * i + j];
                record.members[N_X * i + j] = r[VR_BANK_X0 + N_X * i + j];
            }
            for (j = 0; j < N_X; j++) r[VR_BANK_P + N_X * N_X * i + (N_X + 1) * j] = r[VR_P0 + j];
            record.weights[i] = 1.0 / N;
            T2_sum += r[VR_T2_INITIAL + i] / N;
        }
        record.T2[0] = T2_sum; /* before the first sample: equal weights, Eq. (14) */
        record.x[4] = 1.0 / T2_sum;
#if MOTOR_IDENTIFIED
        record.x[N_X - 1] = 1.0 / r[VR_T1];
#endif
#if SHAFT_IDENTIFIED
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
    mnekf_estimator e;
    unsigned char reset[N];
    int i, any = 0, status;
    const double u = r[VR_ME], y = r[VR_W1];
    const mnekf_record record = record_in(r);
#ifdef CHANGE_DETECTION
    mnekf_detection d;
#endif
#ifdef LOAD_STEPS
    mnekf_load_steps load_steps;
#endif
    int due;
    memset(&e, 0, sizeof e);
    filter_settings(r, &f, &l);
    e.filter = &f;
    e.layer = &l;
#ifdef CHANGE_DETECTION
    detection_settings(r, &d);
    e.detection = &d;
#endif
#ifdef LOAD_STEPS
    load_settings(r, &load_steps);
    e.load_steps = &load_steps;
#endif
    e.runs = 1;
    e.members = N;
    bind_state(r, &e);
    e.sample = (long)r[VR_SAMPLE];
    e.found_at = -1;
    for (i = 0; i < N; i++) { /* a rising edge of the reset input: a reset due at this sample */
        const int high = r[VR_RESET + i] > 0.5;
        reset[i] = high && !(r[VR_RESET_PREVIOUS + i] > 0.5);
        any |= reset[i];
        r[VR_RESET_PREVIOUS + i] = high;
    }
    due = (int)e.sample;
    e.resets.count = any;
    e.resets.samples = &due;
    e.resets.masks = reset;
    status = mnekf_sample(&e, &u, &y, &record);
    if (status != MNEKF_OK) {
        snprintf(message, size, "NEKF%d diverged at t = %g s: %s", e.failed + 1, time,
                 status == MNEKF_NOT_FINITE ? "state or covariance is not finite"
                                            : "covariance P is no longer positive definite");
        return 0;
    }
#ifdef CHANGE_DETECTION
    if (r[VR_DETECTOR_DETECTED] > 0.0) {
        r[VR_CHANGE_ONSET] = (double)(e.sample - (long)r[VR_DETECTOR_DETECTED]) * r[VR_SAMPLE_TIME];
        r[VR_CHANGE_T2_BEFORE] = r[VR_DETECTOR_T2_BEFORE];
    } else if (r[VR_DETECTOR_DETECTED] == MNEKF_REOPENED) {
        r[VR_CHANGE_T2_BEFORE] = r[VR_DETECTOR_T2_BEFORE];
    }
#endif
    r[VR_SAMPLE] = (double)e.sample;
    publish(r);
    return 1;
}

static void model_start_values(double *r);
static void model_calculated_parameters(double *r) { (void)r; }
static void model_evaluate(double *r, double time) { (void)r, (void)time; }
