/* The native core of the estimators: one sample of a bank of NEKFs, its GLR tests and its
 * second layer, the same algorithm as the numpy reference (estimators/base.py and what it
 * calls), on arrays the caller owns. No allocation, no I/O, no global state.
 *
 * State [w1, w2, ms, mL, 1/T2] (5 states, Eq. 4), or with the shaft identified too
 * [w1, w2, ms, mL, 1/T2, psi] (6, psi = (1/T1 + 1/T2)/Tc the squared shaft resonance); input
 * me, measurement w1, per unit; every number of the number type mnekf_real (real.h: double,
 * or float where MNEKF_FLOAT is defined). The state structs (mnekf_bank, mnekf_glr, mnekf_detector,
 * mnekf_loads, mnekf_inputs, mnekf_window) are generated from estimators/layout.py into layout.h. */
#ifndef MNEKF_KERNEL_H
#define MNEKF_KERNEL_H

#include "layout.h"

#define MNEKF_MAX_STATES 7
#define MNEKF_MAX_COLUMNS 8

enum { MNEKF_EULER = 0, MNEKF_SUBSTEPS = 1, MNEKF_ZOH = 2 };
enum { MNEKF_OK = 0, MNEKF_NOT_FINITE = 1, MNEKF_NOT_POSITIVE_DEFINITE = 2 };
/* Not a failure: mnekf_online_step filled the last row of its innovation window. */
enum { MNEKF_WINDOW_FULL = -1 };

/* The filters' settings (estimators.FilterConfig). */
typedef struct {
    int states;          /* 5 + joint + motor */
    int joint;           /* 1: the shaft is identified, psi at index 5 (MNEKF_ZOH only) */
    int motor;           /* 1: T1 is identified, 1/T1 the last entry (MNEKF_ZOH only) */
    mnekf_real T1, Tc, Ts;   /* known time constants and the sampling time (s); where identified their initial values */
    mnekf_real R;            /* variance of the w1 measurement */
    mnekf_real Q[MNEKF_MAX_STATES * MNEKF_MAX_STATES];  /* process noise covariance, states x states row-major */
    mnekf_real P0[MNEKF_MAX_STATES * MNEKF_MAX_STATES]; /* initial covariance, also the covariance after a reset */
    mnekf_real lo, hi;       /* 1/T2 is clipped into [lo, hi] after every update and prediction */
    mnekf_real psi_lo, psi_hi; /* and psi into [psi_lo, psi_hi] (joint) */
    mnekf_real eta_lo, eta_hi; /* and 1/T1 into [eta_lo, eta_hi] (motor) */
    int discretisation;  /* MNEKF_EULER (Eq. 9), MNEKF_SUBSTEPS or MNEKF_ZOH */
    int substeps;
    int delay;           /* samples the measurement lags the torque: y(k) is paired with u(k - delay) */
    mnekf_real torque_lag;   /* the current loop's time constant (s), 0 none (estimators/inputs.py) */
    int averaged;        /* 1: y is the speed's mean over the sample before (an encoder), 0: at the sample */
    mnekf_real open_factor;   /* 1/T2's walk widened by this while a member is young, 1 or less none */
    mnekf_real open_informed; /* ... its age starting once P[1/T2] < open_informed P0[1/T2] */
    int open_samples;         /* ... for this many samples, then narrowed back to Q over as many (estimators/opening.py) */
} mnekf_filter;

/* The second layer (Eq. 11-13): Delta = decay Delta + gain |e|, a_n = 1 / (Delta_n + floor);
 * the error y - w1(k|k) (posterior 1) or the innovation (0). An NEKF: decay = gain = 0,
 * floor 1 (weight 1, score 0), hold 0. With hold, a member the data left behind gets weight 0
 * (hold_lost in kernel.c). */
typedef struct {
    mnekf_real decay, gain, floor;
    int posterior;
    int hold;                /* 1: members left behind get weight 0 (estimators.mnekf.LostMembers) */
    mnekf_real likelihood_decay, margin, spread, converged; /* its settings; converged a fraction of P0 */
} mnekf_layer;

/* The change test's settings (estimators.ChangeDetection, durations in samples). */
typedef struct {
    mnekf_real threshold, armed_level; /* the GLR level; armed once a member's P[1/T2] < armed_level */
    mnekf_real settled_within; /* ... and once the fused T2 moved by less than this fraction of itself */
    int settled_check, settled_checks; /* ... between checks settled_check samples apart, settled_checks in a row */
    int spacing;            /* a hypothesis begins at every sample that is a multiple of this */
    int settle;             /* a hypothesis detects once it is this many samples old */
    int confirm, repeats;   /* a chain of more than `repeats` detections `confirm` apart or less: a misfit */
    mnekf_real reopen, reopen_within; /* a small change: lambda above reopen, every jump within reopen_within of 1/T2 */
    int reopen_after;       /* ... of a best hypothesis at least this many samples old */
    int reopen_hold;        /* ... seen so at every sample for this many samples */
} mnekf_detection;

/* The load-step test's settings (estimators.LoadSteps). */
typedef struct {
    mnekf_real walk, threshold, armed_below, fit_max;
    int window, settle, fit_window;
} mnekf_load_steps;

/* Where one sample's estimates go, for runs x n members of s states (row-major, run
 * first): x (runs, s), T2 (runs), members and P_diag (runs, n, s), weights, scores and
 * innovations (runs, n). */
typedef struct {
    mnekf_real *x, *T2, *members, *P_diag, *weights, *scores, *innovations;
} mnekf_record;

/* Announced resets: at samples[i] (ascending) the members with masks[n i + j] != 0 of every run. */
typedef struct {
    int count, next;
    const int *samples;
    const unsigned char *masks;
} mnekf_resets;

/* An estimator of `runs` runs of `members` members: its settings (detection and load_steps
 * NULL where off), its state (the layout's structs; detector and loads unused where off,
 * inputs unused where the logged torque is taken as it is), its reset schedule, the next
 * sample's index. */
typedef struct {
    const mnekf_filter *filter;
    const mnekf_layer *layer;
    const mnekf_detection *detection;
    const mnekf_load_steps *load_steps;
    int runs, members;
    mnekf_bank bank;
    mnekf_detector detector;
    mnekf_loads loads;
    mnekf_inputs inputs;
    mnekf_resets resets;
    long sample;
    long found_at;  /* the last sample at which a filter found a load step, -1 none */
    int failed;     /* the filter that diverged, after a failed sample */
} mnekf_estimator;

/* The change test's decisions besides a detection's look-back (> 0) and nothing (0). */
#define MNEKF_STOPPED (-1)
#define MNEKF_REOPENED (-2)
/* The .change column (and the estimator FMU's change output) of a decision: 1 a detected
 * change, -1 a re-opening for a small change, 0 otherwise (a stopped detection included). */
#define mnekf_change_flag(detected) ((detected) > 0 ? 1 : (detected) == MNEKF_REOPENED ? -1 : 0)

/* One sample of every run (estimators/base.py, MultipleModelEstimator._advance): the resets
 * due; the change test on the prior, which may correct a run's members; the update with y
 * (one per run), the change test's signatures through it, the load-step test; the second
 * layer, its record in out; the prediction with u (one per run; what a delay, a current loop
 * and an averaged speed make of it, from e->inputs), both tests' signatures through it; the
 * check. Returns MNEKF_OK or the reason of a divergence (filter in e->failed); e->sample
 * advances on success. */
int mnekf_sample(mnekf_estimator *e, const mnekf_real *u, const mnekf_real *y, const mnekf_record *out);

/* A replay of N samples: u, y (N, runs); record the first sample's, advanced by one sample
 * per step; changes (N, runs) the change test's decisions (NULL without it). */
typedef struct {
    int N;
    const mnekf_real *u, *y;
    mnekf_record record;
    mnekf_real *changes;
} mnekf_series;

/* mnekf_sample over a series; returns the samples done (N, or the failing sample), the reason
 * in *status. */
int mnekf_run(mnekf_estimator *e, const mnekf_series *series, int *status);

/* Members of run 0 with mask[j] != 0 back to their initial parameters and P0 (an online reset). */
void mnekf_reset(mnekf_estimator *e, const unsigned char *mask);

/* An online estimator (runs = 1): the record of its last sample; the members whose columns
 * its row holds (published: n for an MNEKF, 0 for an NEKF, its own only member); the
 * innovation test's window, which mnekf_online_step fills a row a sample (NULL: none); when
 * that was the last row, filled goes back to 0 and the step returns MNEKF_WINDOW_FULL, for the
 * caller to close the window before the next sample overwrites it. */
typedef struct {
    mnekf_estimator estimator;
    mnekf_record record;
    int published;
    mnekf_window *window;
    int filled;
} mnekf_online;

int mnekf_online_step(mnekf_online *s, mnekf_real u, mnekf_real y);

/* One sample's record (runs = 1) in the column layout of the estimators' reports
 * (estimators/reporting.py): fused w1 w2 ms mL T2 [Tc], then for each of the first n members
 * w1 w2 ms mL T2 [Tc] weight score (a member's T2 is 1/x[4], its Tc (1/T1 + x[4])/x[5]; Tc
 * with 6 states). */
void mnekf_columns(const mnekf_filter *f, int n, const mnekf_record *record, mnekf_real *out);

/* The last sample's columns into out: those of mnekf_columns and, with change detection, one
 * more: mnekf_change_flag of the sample's decision. */
void mnekf_online_columns(const mnekf_online *s, mnekf_real *out);

/* mnekf_online_step, then (when it succeeded) mnekf_online_columns. Returns what
 * mnekf_online_step returned. */
int mnekf_online_row(mnekf_online *s, mnekf_real u, mnekf_real y, mnekf_real *out);

/* The first layer alone, for the second layers that stay numpy (MMAE, IMM): the update with
 * y (one per filter; innovation, S and K into the bank), the prediction with u (one per
 * filter; q_load one per filter in place of Q[mL, mL], or NULL; F into the bank), the check
 * (the first filter whose state or covariance is not finite or whose covariance is not
 * positive definite, or -1; *reason says which), the reset of the filters with mask[i] != 0. */
void mnekf_bank_update(const mnekf_filter *f, mnekf_bank *b, const mnekf_real *y);
void mnekf_bank_predict(const mnekf_filter *f, mnekf_bank *b, const mnekf_real *u, const mnekf_real *q_load);
int mnekf_bank_check(const mnekf_filter *f, const mnekf_bank *b, int *reason);
void mnekf_bank_reset(const mnekf_filter *f, mnekf_bank *b, const unsigned char *mask);

#endif
