/* The native core of the estimators: a bank of NEKFs and the MNEKF's second layer.
 *
 * The same algorithm as the numpy reference (estimators/bank.py, estimators/mnekf.py,
 * estimators/two_mass_model.py), on arrays the caller owns: states x (m, s), covariances
 * P (m, s, s), row-major float64, m filters of s states. No allocation, no I/O, no global
 * state. State [w1, w2, ms, mL, 1/T2] (s = 5, Eq. 4), or with the shaft identified too
 * [w1, w2, ms, mL, 1/T2, psi] (s = 6, psi = (1/T1 + 1/T2)/Tc the squared shaft resonance);
 * input me, measurement w1, per unit. */
#ifndef MNEKF_KERNEL_H
#define MNEKF_KERNEL_H

#define MNEKF_MAX_STATES 6

enum { MNEKF_EULER = 0, MNEKF_SUBSTEPS = 1, MNEKF_ZOH = 2 };
enum { MNEKF_OK = 0, MNEKF_NOT_FINITE = 1, MNEKF_NOT_POSITIVE_DEFINITE = 2 };
/* Not a failure: mnekf_online_step filled the last row of its innovation window. */
enum { MNEKF_WINDOW_FULL = -1 };

typedef struct {
    int states;          /* 5 (T2 identified) or 6 (T2 and the shaft; MNEKF_ZOH only) */
    double T1, Tc, Ts;   /* known time constants and the sampling time (s); Tc unused with 6 states */
    double R;            /* variance of the w1 measurement */
    double Q[36];        /* process noise covariance, states x states row-major */
    double P0[36];       /* initial covariance, also the covariance after a reset */
    double lo, hi;       /* 1/T2 is clipped into [lo, hi] after every update and prediction */
    double psi_lo, psi_hi; /* and psi into [psi_lo, psi_hi] (6 states) */
    int discretisation;  /* MNEKF_EULER (Eq. 9), MNEKF_SUBSTEPS or MNEKF_ZOH */
    int substeps;
} mnekf_filter;

typedef struct {
    double decay, gain;  /* Eq. (11) discretised: Delta = decay Delta + gain |e| */
    double floor;        /* Eq. (12): a_n = 1 / (Delta_n + floor) */
    int posterior;       /* the error is y - w1(k|k) (1) or the innovation y - w1(k|k-1) (0) */
} mnekf_layer;

/* Where one sample's estimates go, for runs x n members of s states (row-major, run
 * first): x (runs, s), T2 (runs), members and P_diag (runs, n, s), weights, scores and
 * innovations (runs, n). */
typedef struct {
    double *x, *T2, *members, *P_diag, *weights, *scores, *innovations;
} mnekf_record;

/* The load-step test (estimators/load_steps.py): each filter takes its load torque as a random
 * walk of `walk` once armed (its variances of 1/T2 and psi below armed_below of P0) and finds
 * its steps, a GLR lambda = a^2 / J on the signature d <- F (I - K C) d of a step at each of the
 * last `window` samples; a hypothesis at least `settle` samples old whose lambda exceeds
 * threshold, begun where the mean NIS of the fit_window samples before it was at most fit_max,
 * re-opens P += d d^T (mu^2 + 1/J), mu = a / J, and the filter's hypotheses start again. */
typedef struct {
    double walk, threshold, armed_below, fit_max;
    int window, settle, fit_window;
} mnekf_load_steps;

/* Its state for m filters of s states, arrays the caller owns (filter first): D (m, window, s),
 * a, J, onset (-1 none) and fitted (0 or 1) (m, window), nis (m, fit_window), and per filter
 * total (the sum of its nis, kept as they change: total += new - old), seen (NIS kept, up to
 * fit_window), armed and found (a step found at the last update). */
typedef struct {
    const mnekf_load_steps *settings;
    double *D, *a, *J, *onset, *fitted, *nis, *total, *seen, *armed, *found;
    long sample;   /* the next update's sample */
    long found_at; /* the last sample at which some filter found a step, -1 none (for the caller) */
} mnekf_loads;

/* The first layer. y and u hold one value per filter. S receives C P C^T + R. With loads not
 * NULL, the load-step test of the m filters (loads->sample advances with each prediction). */
void mnekf_bank_update(const mnekf_filter *f, int m, double *x, double *P, const double *y,
                       double *innovation, double *S, mnekf_loads *loads);
void mnekf_bank_predict(const mnekf_filter *f, int m, double *x, double *P, const double *u, mnekf_loads *loads);
/* The first filter whose state or covariance is not finite, or whose covariance is not
 * positive definite (Cholesky), or -1; *reason says which. */
int mnekf_bank_check(const mnekf_filter *f, int m, const double *x, const double *P, int *reason);
/* The identified parameters (1/T2, and psi) of the filters with mask[i] != 0 back to
 * their initial states x0 (m, s), their P back to P0. */
void mnekf_bank_reset(const mnekf_filter *f, int m, double *x, double *P, const double *x0,
                      const unsigned char *mask, mnekf_loads *loads);

/* One MNEKF sample for runs x n members (filters flat, run-major): reset (a mask of the n
 * members, the same for every run, or NULL), update with y (one per run), weights, record, prediction with u
 * (one per run), check. Returns MNEKF_OK or the reason of a divergence, with the flat
 * index of the filter in *failed. */
int mnekf_step(const mnekf_filter *f, const mnekf_layer *l, int runs, int n, double *x, double *P,
               double *scores, double *innovation, double *S, const double *x0,
               const unsigned char *reset, const double *u, const double *y, const mnekf_record *out,
               mnekf_loads *loads, int *failed);

/* Change detection (estimators/changes.py): for each member and each hypothesised onset (one
 * every `spacing` samples, `hypotheses` followed at once), the signatures D (2 x s) of a jump
 * of 1/T2 and of mL through the filter's error dynamics, D <- F (I - K C) D, and the GLR of a
 * jump of 1/T2 with mL's free, from a = sum rho eps/S and J = sum rho rho^T/S (rho = C D).
 * Armed once some member's P[1/T2] is below armed_level. A change when, for a hypothesis at
 * least `settle` samples old, every member's GLR exceeds threshold: each member then takes
 * the estimate of the jumps, x += D J^-1 a, P += 4 D J^-1 D^T, P[1/T2] += (D[1/T2] nu / 4)^2.
 * A chain of more than `repeats` detections, each within `confirm` samples of the one before,
 * is no change of the load but a model that does not fit: the run's detection stops
 * (detected = MNEKF_STOPPED at that sample). Below threshold, a best hypothesis at least
 * reopen_after samples old whose GLR exceeds reopen and whose every jump of 1/T2 nu D[1/T2] is
 * within reopen_within of the member's 1/T2, at every sample for reopen_hold samples, is a
 * small change: P[1/T2] += (nu D[1/T2])^2, nothing else is corrected (detected =
 * MNEKF_REOPENED, T2_before the fused T2 at the hypothesis' onset). */
#define MNEKF_STOPPED (-1.0)
#define MNEKF_REOPENED (-2.0)
/* The .change column (and the estimator FMU's change output) of a decision: 1 a detected
 * change, -1 a re-opening for a small change, 0 otherwise (a stopped detection included). */
#define mnekf_change_flag(detected) ((detected) > 0.0 ? 1.0 : (detected) == MNEKF_REOPENED ? -1.0 : 0.0)
typedef struct {
    double threshold, armed_level;
    int spacing;            /* a hypothesis begins at every sample that is a multiple of this */
    int hypotheses;         /* followed at once; hypothesis h begins at samples with (k / spacing) % hypotheses == h */
    int settle;             /* a hypothesis detects once it is this many samples old */
    int confirm, repeats;   /* a chain of more than `repeats` detections `confirm` apart or less: a misfit */
    double reopen, reopen_within; /* a small change: lambda above reopen, every jump within reopen_within of 1/T2 */
    int reopen_after;       /* ... of a best hypothesis at least this many samples old */
    int reopen_hold;        /* ... seen so at every sample for this many samples */
} mnekf_detection;

/* The detector's state for runs x n members of s states; arrays the caller owns, indexed
 * [run][hypothesis][member][...]. */
typedef struct {
    double *D;              /* runs * hypotheses * n * 2 * s: the signatures of a 1/T2 and an mL jump */
    double *a, *J;          /* runs * hypotheses * n * 2 and * 3 (J_tt, J_tm, J_mm) */
    double *start;          /* runs * hypotheses: each hypothesis' onset sample, -1 none (doubles: exact to 2^53) */
    double *start_T2;       /* runs * hypotheses: the fused T2 at it */
    double *stepped;        /* runs * hypotheses: 1 where a load step was found since the onset (no re-opening) */
    double *T2_last;        /* runs: the fused T2 of the last sample */
    double *last;           /* runs: the sample of the last detection, -1 none */
    double *chain;          /* runs: detections in a row, each within `confirm` samples of the one before */
    double *detected;       /* runs: at the last sample, the samples since the detecting onset + 1; 0 none;
                               MNEKF_STOPPED, MNEKF_REOPENED */
    double *stopped;        /* runs: 1 once the detection stopped (no more tests) */
    double *T2_before;      /* runs: the fused T2 at the onset of the last detected change or re-opening */
    double *seen;           /* runs: since when a small change is seen at every sample, -1 none */
} mnekf_detector;

/* Before sample `sample`'s update: the test on the prior (x, P), and the correction of the
 * runs that detect a change (their x, P changed). */
void mnekf_detect(const mnekf_filter *f, const mnekf_detection *d, mnekf_detector *det, int runs, int n,
                  long sample, double *x, double *P, const double *y);
/* After the sample: its fused T2, and the signatures through the prediction with u (one per
 * run) at the members' posterior (out). */
void mnekf_detect_keep(const mnekf_filter *f, const mnekf_detection *d, mnekf_detector *det, int runs, int n,
                       const double *u, const mnekf_record *out);
/* A run's announced reset (or a detection): every hypothesis starts again. */
void mnekf_detect_clear(const mnekf_detection *d, const mnekf_detector *det, int n, int ns, int run);
/* A load step found in run `run`: its hypotheses followed now hold the step's innovations, which
 * a small jump of 1/T2 would explain as well; they may still detect, no longer re-open. */
void mnekf_detect_stepped(const mnekf_detection *d, const mnekf_detector *det, int run);
/* After a sample's update: mnekf_detect_stepped for every run one of whose members found a load
 * step (ChangeDetector.load_step_found). */
void mnekf_detect_after_steps(const mnekf_detection *d, const mnekf_detector *det, const mnekf_loads *loads,
                              int runs, int n);

/* N samples: u, y (N, runs); resets: n_resets samples (ascending) with masks (n_resets, n)
 * applied to every run; out holds the first sample's record, advanced by one sample per
 * step; with d (and det) not NULL, change detection, its decisions in changes (N, runs).
 * Returns the number of samples done (N, or the failing sample) and the reason in *status. */
int mnekf_run(const mnekf_filter *f, const mnekf_layer *l, int runs, int n, int N, double *x, double *P,
              double *scores, double *innovation, double *S, const double *x0, int n_resets,
              const int *reset_samples, const unsigned char *reset_masks, const double *u, const double *y,
              const mnekf_record *out, const mnekf_detection *d, mnekf_detector *det, double *changes,
              mnekf_loads *loads, int *status, int *failed);

/* The window of the innovation test (estimators/consistency.py) filled in place by an
 * online MNEKF: after each successful sample, row `filled` of nu and S (window x n,
 * row-major) gets the members' innovations and their variances; when that was the last
 * row, filled goes back to 0 and the step returns MNEKF_WINDOW_FULL, for the caller to
 * close the window before the next sample overwrites it. */
typedef struct {
    double *nu, *S;
    int window, filled;
} mnekf_window;

/* An online MNEKF of n members: its settings, its state and its reset schedule in one
 * place, stepped by mnekf_online_step (what the estimator FMU and the Python binding
 * call once per sample). All pointers are the caller's. */
typedef struct {
    const mnekf_filter *filter;
    const mnekf_layer *layer;
    int n;
    double *x, *P, *scores, *innovation, *S;
    const double *x0;                   /* initial state of each member, for resets */
    mnekf_record record;                /* the estimate of the last sample */
    int n_resets;                       /* resets at reset_samples[i] of the members with */
    const int *reset_samples;           /* reset_masks[n i + j] != 0; samples ascending */
    const unsigned char *reset_masks;
    long sample;                        /* the next sample's index */
    int next_reset;
    int failed;                         /* the member that diverged, after a failed step */
    const mnekf_detection *detection;   /* change detection, or NULL */
    mnekf_detector *detector;
    mnekf_window *innovations;          /* the innovation test's window, or NULL */
    mnekf_loads *loads;                 /* the load-step test, or NULL */
} mnekf_online;

/* One sample: the resets due, mnekf_step with u and y, then sample + 1 on success.
 * Returns MNEKF_OK, MNEKF_WINDOW_FULL (a success that filled the innovation window) or
 * the reason of a divergence (member in s->failed). */
int mnekf_online_step(mnekf_online *s, double u, double y);

/* One sample's record (runs = 1) in the column layout of the estimators' reports
 * (estimators/reporting.py): fused w1 w2 ms mL T2 [Tc], then per member w1 w2 ms mL T2
 * [Tc] weight score (a member's T2 is 1/x[4], its Tc (1/T1 + x[4])/x[5]; Tc with 6 states). */
void mnekf_columns(const mnekf_filter *f, int n, const mnekf_record *record, double *out);

/* mnekf_online_step, then (when it succeeded) the sample's columns into out: those of
 * mnekf_columns and, with change detection, one more: mnekf_change_flag of the sample's
 * decision. Returns what mnekf_online_step returned. */
int mnekf_online_row(mnekf_online *s, double u, double y, double *out);

#endif
