"""Detecting a change of the load nobody announces, and correcting the identification at it.

The paper resets members at a known instant (``resets``). On a running machine the load's
T2 may change at any time; once the members have converged, their covariance of ``1/T2`` is
small and they follow a change only through its random walk. Each member's innovations say
when, and by how much.

**The test.** A generalised likelihood ratio on the signature of a jump (:mod:`estimators.glr`):
a hypothesised onset ``k0`` begins every ``spacing`` seconds and is followed for ``window``
seconds; each member carries its signatures of a jump of ``theta = 1/T2`` and of a jump of the
load torque at ``k0``::

    D(k0) = [e_theta, e_mL]      (with the shaft identified e_theta + e_psi psi / (1/T1 + theta):
                                  psi = (1/T1 + theta)/Tc moves with theta)

The load torque's jump is a nuisance: load steps happen. So is every load step the filter
found since ``k0`` (:mod:`estimators.load_steps`, ``filter.load: steps``): each enters the
hypothesis as a nuisance column with its own onset and its correction added back, so that the
statistic of the jump of ``theta``,

    lambda = (a_t - J_tN J_NN^-1 a_N)^2 / (J_tt - J_tN J_NN^-1 J_Nt),

is the Schur complement of everything that is not a change of T2. A step the load-step test
could not tell from a jump of 1/T2 (*ambiguous*: mid-transient the two signatures are nearly
collinear over its window) is such a nuisance only for the hypotheses that had settled before
its onset, whose jump of ``theta`` the data before it already pin; a younger hypothesis would
hand it the change's own evidence (a change of T2 is then taken for a series of load steps),
so it keeps the step's innovations unmodelled. Either way a hypothesis that spans an ambiguous
step may still detect a change but no longer re-opens for a small one: the step's leftover,
modelled or not, mimics a small jump of ``theta`` (re-opened for, the filters report small
changes followed where nothing changed: the documentation's findings). Where the model fits and
nothing changed, one hypothesis' ``lambda`` is chi-squared with one degree of freedom; a
hypothesis of a 2 s window is one of 20 followed at once, every member must exceed the
``threshold`` (the MNEKF's model changed only if no member explains the data), and the
maximum over an hour of samples is far beyond a single quantile: its null distribution is
measured (``tests/findings/changes.py --null``) and stands beside the threshold in
:data:`CONSTANTS`. A change is detected when, for some hypothesis at least ``settle`` old, the
smallest ``lambda`` over the members exceeds the threshold. The test runs once the first
convergence is over: some member's variance of ``1/T2`` below ``armed_below`` of ``P0``, and
the fused T2 settled, having moved by less than ``settled_within`` of itself over each of the
last ``settled_for`` seconds (checked at every whole second from the start). During the first
convergence the innovations are large by design, and with the shaft identified the members'
variances are small long before their estimates are right: a jump of ``1/T2`` then explains
what is only the filters still converging.

**The correction.** Each member takes the hypothesis' estimate of the jumps, ``beta = J^-1 a``
(less what the filter was already corrected by, ``c``), into its state and the estimate's
uncertainty into its covariance::

    x += D (beta - c),    P += WIDEN D J^-1 D^T,    P[theta, theta] += (FREE D[theta, 0] nu)^2

``J^-1`` widened to its 2-sigma band (``WIDEN`` = 4), and ``1/T2`` free to move by a fraction
``FREE`` of its correction again: the estimate is linearised about the old ``1/T2`` and for a
large change is itself a fraction of it off. The members keep their place and their weights.

**A small change, seen but not called.** Where, at every sample for ``reopen_hold``, the best
hypothesis is at least ``reopen_after`` old (and spans no ambiguous load step), its
``lambda`` above ``reopen`` but not above the
threshold, and every member's estimate of the jump of ``1/T2`` (``nu D[theta]``) within
``reopen_within`` of its ``1/T2``, each member's variance of ``1/T2`` grows by the square of
that estimate, ``P[theta, theta] += (D[theta, 0] nu)^2``, and the run's hypotheses start again
(decision :data:`REOPENED`). Nothing else moves: the data after it decide, and where nothing
changed they put ``1/T2`` back where it was.

**A misfit is no change.** A chain of more than ``repeats`` detections, each within
``confirm`` of the one before, means the corrections did not make the model fit (a wrong
shaft, a wrong unit: the innovations then show a jump at every transient): the run's detection
stops (:data:`STOPPED`) and the chain's changes are marked unconfirmed. The innovation test
(:mod:`estimators.consistency`) leaves out each change's span, from its onset to ``SETTLED``
after its detection; a stopped chain's spans are tested again.

Every value, and what it was chosen on, is in :data:`CONSTANTS` (the documentation's estimator
page shows the table; its findings pages the measurements). Turn the test off (``changes:
off``) to reproduce the paper's set-ups, or where a change must only ever be announced.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .config import positive
from .errors import EstimatorConfigError
from .glr import SignatureBank
from .layout import allocate
from .provenance import Constant, Constants
from .two_mass_model import INV_T2, ML

CONSTANTS = Constants(
    Constant("threshold", 80.0, "1", "tuned",
             "on the first 120 constant-T2 recordings of tests/findings/changes.py (their largest statistic about "
             "51 then). Where nothing changed (changes.py --null, 240 runs of 16 s) 99.9 % of the samples stay below "
             "14.9 / 18.4 / 40.4 / 19.0 and the runs' largest reach 48.8 / 62.5 / 113 / 80.2 for T2 alone with the "
             "load's walk / steps found and T2 with Tc with the steps found / the walk (0 / 0 / 4.7 / 0.9 false "
             "alarms per hour): far above a single chi-squared(1), a maximum over 20 hypotheses and an hour"),
    Constant("spacing", 0.1, "s", "tuned",
             "on the findings' 240 changes: an onset every 0.05 s detects the same at the same delays at twice the "
             "cost"),
    Constant("window", 2.0, "s", "tuned", "with the first design on the findings' changes (not varied since)"),
    Constant("settle", 0.4, "s", "tuned",
             "on the findings' 240 changes: with 0.25 s, 2 of 57 changes by x0.4-x0.6 ended 7-23 % off"),
    Constant("armed_below", 0.05, "1", "tuned", "with the first design on the findings' changes (not varied since)"),
    Constant("settled_within", 0.05, "1", "checked",
             "2,000 runs of 16 s without a change, T2 and Tc identified with the load's steps found "
             "(changes.py --null-halves): chosen on seeds 0-999, where 21 runs detected a change without the wait "
             "and none with it, in a replay of those runs with the test's threshold off, among spans of 1, 2 and 5 % "
             "checked every 0.5 or 1 s over 1-2 s (the shortest wait, then the widest span, that left none), and "
             "reported on seeds 1000-1999 (the documentation's findings)"),
    Constant("settled_for", 2.0, "s", "checked", "with settled_within, on the same halves and replay"),
    Constant("SETTLED_CHECK", 1.0, "s", "checked", "with settled_within, on the same halves and replay"),
    Constant("confirm", 4.0, "s", "tuned", "on the findings' profiles (reversals every 1.5 s): a chain of "
             "detections each within 4 s is a misfit there"),
    Constant("repeats", 2, "1", "tuned", "on the findings' 240 changes: a large change may take two corrections; "
             "three change nothing there"),
    Constant("reopen", 12.0, "1", "checked", "chosen on the findings' 240 changes and 240 without, checked on 240 "
             "changes of other seeds (no small change more than 5 % off from 2.5 s after it, 4 without re-opening)"),
    Constant("reopen_after", 1.0, "s", "tuned", "on the findings' 240 changes: the estimate of the jump needs a "
             "transient"),
    Constant("reopen_within", 0.15, "1", "tuned",
             "on the findings' 240 changes: larger jumps are for the test to call"),
    Constant("reopen_hold", 0.1, "s", "tuned", "on the findings' 240 changes: without it 16 of 200 called changes "
             "were re-opened for instead"),
    Constant("WIDEN", 4.0, "1", "derived", "from the estimate's covariance J^-1: its 2-sigma band, 2^2"),
    Constant("FREE", 0.25, "1", "tuned", "on the findings' 240 changes and the adaptive drive: 0 left changes of "
             "x0.6-x0.85 up to 6.5 % off, 1 overshot to 16 T2N"),
    Constant("SETTLED", 1.0, "s", "tuned", "with the first design: the corrected filters fit again within it"),
    Constant("NUISANCE_COLUMNS", 3, "1", "derived", "from the window (2 s) and the load-step test: the findings' "
             "loads step at most every second, so a hypothesis spans at most two found steps; one spare"),
)

WIDEN = CONSTANTS.value("WIDEN")  # the correction's covariance: (2 sigma)^2 times the jump estimate's
FREE = CONSTANTS.value("FREE")  # 1/T2 free to move by this fraction of its correction again
SETTLED = CONSTANTS.value("SETTLED")  # s after a detection the innovation test leaves out with the span since the onset
SETTLED_CHECK = CONSTANTS.value("SETTLED_CHECK")  # s between the checks that the fused T2 has settled
NUISANCE_COLUMNS = int(CONSTANTS.value("NUISANCE_COLUMNS"))  # found load steps a hypothesis can hold
STOPPED, REOPENED = -1, -2  # the detector's decisions besides a detection's lookback (> 0) and nothing (0)
THETA_COLUMN = 0  # the tested column of every hypothesis (the mL jump at the onset is column 1)


@dataclass(frozen=True)
class ChangeDetection:
    """The settings of the change test and correction (see the module docstring; every default
    with its provenance in :data:`CONSTANTS`).

    Parameters
    ----------
    threshold
        the GLR level every member's ``lambda`` must exceed.
    spacing, window
        a hypothesised onset every ``spacing`` s, each followed for ``window`` s.
    settle
        a hypothesis detects once it is at least this old (s).
    armed_below
        the test runs once some member's variance of ``1/T2`` is below this fraction of P0,
    settled_within, settled_for
        and once the fused T2 has moved by less than this fraction of itself over each of the
        last ``settled_for`` seconds (a whole number; checked every second).
    confirm, repeats
        more than ``repeats`` detections in a row, each within ``confirm`` s of the one
        before: the model does not fit; the run's detection stops.
    reopen, reopen_after, reopen_within, reopen_hold
        a small change, seen but not called (the module docstring); ``reopen`` equal to
        ``threshold``: never.
    """

    threshold: float = CONSTANTS.value("threshold")
    spacing: float = CONSTANTS.value("spacing")
    window: float = CONSTANTS.value("window")
    settle: float = CONSTANTS.value("settle")
    armed_below: float = CONSTANTS.value("armed_below")
    settled_within: float = CONSTANTS.value("settled_within")
    settled_for: float = CONSTANTS.value("settled_for")
    confirm: float = CONSTANTS.value("confirm")
    repeats: int = CONSTANTS.value("repeats")
    reopen: float = CONSTANTS.value("reopen")
    reopen_after: float = CONSTANTS.value("reopen_after")
    reopen_within: float = CONSTANTS.value("reopen_within")
    reopen_hold: float = CONSTANTS.value("reopen_hold")

    def __post_init__(self):
        for name in ("threshold", "spacing", "window", "settle", "armed_below", "settled_within", "confirm",
                     "reopen", "reopen_after", "reopen_within"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        object.__setattr__(self, "reopen_hold", positive("reopen_hold", self.reopen_hold, allow_zero=True))
        if self.reopen > self.threshold:
            raise EstimatorConfigError("reopen", f"at most the threshold ({self.threshold:g}; equal: never)",
                                       self.reopen)
        if self.armed_below >= 1:
            raise EstimatorConfigError("armed_below", "a fraction of P0 below 1", self.armed_below)
        object.__setattr__(self, "settled_for", positive("settled_for", self.settled_for, allow_zero=True))
        if self.settled_for != round(self.settled_for / SETTLED_CHECK) * SETTLED_CHECK:
            raise EstimatorConfigError("settled_for", f"a whole number of seconds (checked every {SETTLED_CHECK:g} s)",
                                       self.settled_for)
        if self.spacing > self.window:
            raise EstimatorConfigError("spacing", f"at most the window ({self.window:g} s)", self.spacing)
        if self.settle >= self.window:
            raise EstimatorConfigError("settle", f"less than the window ({self.window:g} s)", self.settle)
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, (int, np.integer)) or self.repeats < 1:
            raise EstimatorConfigError("repeats", "a whole number >= 1", self.repeats)

    def samples(self, Ts: float) -> dict:
        """The durations in samples: ``spacing``, ``hypotheses`` (how many are followed at
        once), ``settled_check`` (samples between the checks that T2 settled) and
        ``settled_checks`` (how many in a row arm the test), ``settle``, ``confirm``,
        ``reopen_after``, ``reopen_hold``."""
        spacing = max(1, int(round(self.spacing / Ts)))
        return {"spacing": spacing, "hypotheses": max(1, int(round(self.window / Ts)) // spacing),
                "settled_check": max(1, int(round(SETTLED_CHECK / Ts))),
                "settled_checks": int(round(self.settled_for / SETTLED_CHECK)),
                "settle": max(1, int(round(self.settle / Ts))), "confirm": max(1, int(round(self.confirm / Ts))),
                "reopen_after": max(1, int(round(self.reopen_after / Ts))),
                "reopen_hold": int(round(self.reopen_hold / Ts))}


@dataclass(frozen=True)
class Change:
    """A detected change: ``time`` (s) of the detection, ``onset`` (s) of the hypothesis that
    detected it, ``T2_before`` the fused T2 at the onset (s); ``confirmed`` False when the
    innovations rejected the model again soon after (then it was a misfit, not a change, and
    the detection stopped)."""

    time: float
    onset: float
    T2_before: float
    confirmed: bool = True


@dataclass(frozen=True)
class Reopening:
    """A small change seen but not called (``reopen``): ``time`` (s) at which the covariance of
    1/T2 was re-opened, ``T2_before`` the fused T2 at the onset of the hypothesis that saw it (s)."""

    time: float
    T2_before: float


def detector_dims(settings: ChangeDetection, config, n: int, runs: int) -> dict:
    """The dimensions of a detector's state (:mod:`estimators.layout`): the jump of 1/T2 and of
    the load at the onset, and with the load-step test room for the steps found since (their
    projections kept over the test's window)."""
    steps = config.load_steps
    return {"runs": runs, "members": n, "filters": runs * n, "states": config.states,
            "slots": settings.samples(config.Ts)["hypotheses"],
            "columns": 2 + (0 if steps is None else NUISANCE_COLUMNS), "ring": 0 if steps is None else steps.window}


class ChangeDetector:
    """The test and correction for ``runs`` runs of ``n`` members (the numpy reference; the
    kernel's ``detect_*`` in ``kernel.c`` is the same arithmetic on the same arrays).

    Per sample: :meth:`before_update` on the members' prior (it may correct them),
    :meth:`through_update` with the update's gains, :meth:`load_step_found` for a step a
    member found, :meth:`through_prediction` with the prediction's Jacobians and the fused T2.
    """

    def __init__(self, settings: ChangeDetection, config, n: int, runs: int):
        self.settings, self.config, self.n, self.runs = settings, config, n, runs
        counts = settings.samples(config.Ts)
        self.spacing, self.m = counts["spacing"], counts["hypotheses"]
        self.settled_check, self.settled_checks = counts["settled_check"], counts["settled_checks"]
        self.settle, self.confirm = counts["settle"], counts["confirm"]
        self.reopen_after, self.reopen_hold = counts["reopen_after"], counts["reopen_hold"]
        self.armed_level = settings.armed_below * config.P0[INV_T2, INV_T2]
        self.dims = detector_dims(settings, config, n, runs)
        self.arrays = allocate("mnekf_detector", self.dims)
        self.bank = SignatureBank(**{k: self.dims[k] for k in ("filters", "slots", "columns", "states", "ring")},
                                  arrays={k[4:]: v for k, v in self.arrays.items() if k.startswith("glr.")})
        for name, array in self.arrays.items():
            if not name.startswith("glr."):
                setattr(self, name, array)

    def _filters(self, run: int) -> slice:
        return slice(run * self.n, (run + 1) * self.n)

    def _starts(self) -> np.ndarray:
        """``(runs, slots)``: each hypothesis' onset, -1 where no member follows it."""
        return self.bank.onset.reshape(self.runs, self.n, self.m).max(axis=1)

    def clear(self, run: int) -> None:
        """A correction (or a reset): every hypothesis of the run starts again."""
        self.bank.clear(self._filters(run))
        self.seen[run] = -1.0

    def restart(self, run: int) -> None:
        """An announced reset of the run: its hypotheses start again, and the test waits for T2
        to settle again before it arms."""
        self.clear(run)
        self.T2_checked[run] = 0.0
        self.calm[run] = 0.0
        self.settled[run] = 0.0

    def _check_settled(self, sample: int) -> None:
        """Every ``settled_check`` samples: whether the fused T2 moved by less than
        ``settled_within`` of itself since the last check; ``settled_checks`` such checks in a
        row and the run's test may arm, until a reset."""
        if sample % self.settled_check != 0:
            return
        T2, before = self.T2_last, self.T2_checked
        calm = (before > 0.0) & (np.abs(T2 - before) < self.settings.settled_within * T2)
        self.calm[:] = np.where(calm, self.calm + 1.0, 0.0)
        self.T2_checked[:] = T2
        self.settled[self.calm >= self.settled_checks] = 1.0

    def before_update(self, sample: int, eps: np.ndarray, S: np.ndarray, x: np.ndarray, P: np.ndarray) -> np.ndarray:
        """The test on the prior innovations ``eps`` ``(filters,)`` (variances ``S``) of the
        members' prior ``x`` ``(filters, s)``, ``P`` ``(filters, s, s)``; corrects the runs that
        detect a change (``x``, ``P`` changed in place). Returns per run the samples since the
        detecting hypothesis' onset + 1 (0 where nothing was detected; :data:`STOPPED` where
        the detection stopped; :data:`REOPENED` where a small change re-opened the covariance
        of 1/T2); :attr:`level` holds each run's largest settled statistic."""
        runs, n, m = self.runs, self.n, self.m
        bank = self.bank
        self.detected[:] = 0.0
        self.level[:] = 0.0
        self._check_settled(sample)
        armed = ((P[:, INV_T2, INV_T2].reshape(runs, n).min(axis=1) < self.armed_level) & (self.stopped == 0)
                 & (self.settled != 0))
        following = (self._starts() >= 0).any(axis=1)
        for r in np.flatnonzero(~armed & following):
            self.clear(r)
        if sample % self.spacing == 0 and armed.any():
            self._begin(sample, (sample // self.spacing) % m, x, armed)
        bank.accumulate(sample, eps, S)
        starts = self._starts()
        level = bank.statistic(THETA_COLUMN).reshape(runs, n, m).min(axis=1)
        level[(starts < 0) | (sample - starts < self.settle) | ~armed[:, None]] = 0.0
        best = np.argmax(level, axis=1)
        top = level[np.arange(runs), best]
        self.level[:] = top
        for r in range(runs):
            if top[r] > self.settings.threshold:
                near = self.last[r] >= 0 and sample - self.last[r] < self.confirm
                self.chain[r] = self.chain[r] + 1 if near else 1
                self.last[r] = sample
                if self.chain[r] > self.settings.repeats:
                    self.stopped[r] = 1.0  # the corrections did not make the model fit: a misfit, no change
                    self.detected[r] = STOPPED
                else:
                    self._correct(r, best[r], sample, starts[r, best[r]], x, P)
                self.clear(r)
            elif top[r] > self.settings.reopen and self._small(r, best[r], sample, starts[r, best[r]], x):
                if self.seen[r] < 0:
                    self.seen[r] = sample
                if sample - self.seen[r] >= self.reopen_hold:
                    self._reopen(r, best[r], P)
                    self.T2_before[r] = self.start_T2[r, best[r]]
                    self.detected[r] = REOPENED
                    self.clear(r)
            else:
                self.seen[r] = -1.0
        return self.detected.astype(int)

    def _begin(self, sample: int, j: int, x: np.ndarray, armed: np.ndarray) -> None:
        """Hypothesis ``j`` of the armed runs: a jump between the previous sample and this one."""
        filters = np.repeat(armed, self.n)
        s = self.config.states
        directions = np.zeros((int(filters.sum()), 2, s))
        directions[:, THETA_COLUMN] = self.config.model.theta_jump(x[filters])
        directions[:, 1, ML] = 1.0
        self.bank.begin(filters, j, directions, sample)
        self.start_T2[armed, j] = self.T2_last[armed]
        self.confounded[armed, j] = 0.0

    def _jumps_of_theta(self, r: int, j: int) -> np.ndarray:
        """Hypothesis ``j`` of run ``r``: each member's estimated jump of ``1/T2``, ``nu D[theta]``."""
        return np.array([self.bank.D[f, j, THETA_COLUMN, INV_T2] * self.bank.estimate(f, j)[0][THETA_COLUMN]
                         for f in range(r * self.n, (r + 1) * self.n)])

    def _small(self, r: int, j: int, sample: int, start: float, x: np.ndarray) -> bool:
        """Whether hypothesis ``j`` of run ``r`` is old enough, not confounded with an ambiguous
        load step, and its every jump of ``1/T2`` small enough to re-open for (a large change is
        for the test to call)."""
        if sample - start < self.reopen_after or self.confounded[r, j]:
            return False
        step = self._jumps_of_theta(r, j)
        return not np.any(np.abs(step) > self.settings.reopen_within * x[self._filters(r), INV_T2])

    def _reopen(self, r: int, j: int, P: np.ndarray) -> None:
        """Each member's variance of ``1/T2`` grows by its jump's square."""
        step = self._jumps_of_theta(r, j)
        P[self._filters(r), INV_T2, INV_T2] += step * step

    def _correct(self, r: int, j: int, sample: int, start: float, x: np.ndarray, P: np.ndarray) -> None:
        """Each member of run ``r`` takes hypothesis ``j``'s estimate of the jumps (the module
        docstring), in the kernel's order of operations."""
        bank, s = self.bank, self.config.states
        for f in range(r * self.n, (r + 1) * self.n):
            q = int(bank.used[f, j])
            if q == 0:
                continue
            beta, cov = bank.estimate(f, j)
            D = bank.D[f, j, :q]
            step = np.zeros(s)
            for c in range(q):
                step = step + D[c] * (beta[c] - bank.applied[f, j, c])
            x[f] += step
            G = np.zeros((q, s))  # J^-1 D, row by row
            for c in range(q):
                for d in range(q):
                    G[c] = G[c] + cov[c, d] * D[d]
            A = np.zeros((s, s))
            for c in range(q):
                A = A + G[c][:, None] * D[c][None, :]
            A = WIDEN * A
            P[f] += 0.5 * (A + A.T)
            moved = FREE * D[THETA_COLUMN, INV_T2] * beta[THETA_COLUMN]
            P[f, INV_T2, INV_T2] += moved * moved
            x[f] = self.config.clip(x[f])
        self.T2_before[r] = self.start_T2[r, j]
        self.detected[r] = sample - start + 1

    def through_update(self, K: np.ndarray) -> None:
        """The posterior's signatures, ``D <- (I - K C) D``, with the update's gains."""
        self.bank.through_update(K)

    def load_step_found(self, f: int, steps, sample: int) -> None:
        """Member ``f`` found a load step (``steps``, its :class:`~estimators.load_steps.LoadStepTest`,
        before it clears): the step enters the member's hypotheses as a nuisance; an ambiguous one
        (which the window could not tell from a jump of 1/T2) only those settled before its onset,
        and none that span it re-opens any more (the module docstring)."""
        column, applied, onset, history, ambiguous = steps.found_step(f)
        if ambiguous:
            self.confounded[f // self.n, self.bank.active[f]] = 1.0
        self.bank.add_column(f, column, applied, onset, sample, history, self.settle if ambiguous else 0)

    def through_prediction(self, F: np.ndarray, T2: np.ndarray) -> None:
        """The prediction's Jacobians ``F`` ``(filters, s, s)`` and the fused T2 ``(runs,)``:
        the signatures through the prediction, ``D <- F D``."""
        self.T2_last[:] = T2
        if self.bank.active.any():
            self.bank.through_prediction(F)


def change_flags(decisions: np.ndarray) -> np.ndarray:
    """The ``.change`` column of the detector's decisions (:meth:`ChangeDetector.before_update`):
    1 a detected change, -1 a re-opening for a small change, 0 otherwise (a stopped detection
    included); the native kernel's ``mnekf_change_flag``."""
    return np.where(decisions > 0, 1.0, np.where(decisions == REOPENED, -1.0, 0.0))


def last_sample_flag(changes: list[Change], reopenings: list[Reopening], last: float, Ts: float) -> float:
    """:func:`change_flags` of the sample at ``last`` (s) from the online records."""
    if changes and round(changes[-1].time / Ts) == round(last / Ts):
        return 1.0
    if reopenings and round(reopenings[-1].time / Ts) == round(last / Ts):
        return -1.0
    return 0.0


def chains(changes: list[Change], confirm: int, Ts: float) -> list[list[Change]]:
    """The detections grouped as the detector chains them: each less than ``confirm`` samples
    (of ``Ts`` s) after the one before. A large change of the load may take two corrections
    (``repeats``); a chain is reported as one change with its corrections (a chain longer than
    ``repeats`` stopped the detection: its changes are unconfirmed)."""
    grouped: list[list[Change]] = []
    for change in changes:
        if grouped and round((change.time - grouped[-1][-1].time) / Ts) < confirm:
            grouped[-1].append(change)
        else:
            grouped.append([change])
    return grouped


class ChangeRecord:
    """Mixin of the estimators that can detect changes (``change_detection`` not None): the
    online detections kept in :attr:`changes`, and the innovation test told which spans to
    leave out. Needs ``config``, ``innovation_monitor`` and :attr:`samples_done`."""

    change_detection: ChangeDetection | None = None

    def _use_detection(self, changes) -> None:
        """Set :attr:`change_detection` from the estimator's ``changes`` argument."""
        if changes is not None and not isinstance(changes, ChangeDetection):
            raise EstimatorConfigError("changes", "a ChangeDetection(...) or None", changes)
        self.change_detection = changes

    def _forget_changes(self) -> None:
        self.changes: list[Change] = []  # detected online
        self.reopenings: list[Reopening] = []  # small changes seen, not called, online
        self.detection_stopped: float | None = None  # when a misfit stopped the detection (s)

    @property
    def samples_done(self) -> int:
        """How many samples the online estimator has processed."""
        raise NotImplementedError

    @property
    def detects_changes(self) -> bool:
        return self.change_detection is not None

    def change_chains(self) -> list[list[Change]]:
        """:attr:`changes` grouped into changes of the load, each with its corrections (:func:`chains`)."""
        Ts = self.config.Ts
        return chains(self.changes, self.change_detection.samples(Ts)["confirm"], Ts)

    @property
    def change_flag(self) -> float:
        """1 where the last sample detected a change, -1 where it re-opened for a small one, else 0."""
        last = (self.samples_done - 1) * self.config.Ts
        return last_sample_flag(self.changes, self.reopenings, last, self.config.Ts)

    def _detected(self, sample: int, lookback: int, T2_before: float) -> None:
        """An online change at ``sample``, its onset ``lookback - 1`` samples before: kept in
        :attr:`changes`; the innovation test leaves out the span from the onset to
        :data:`SETTLED` after the detection. ``lookback`` -1: the detection stopped there
        (:attr:`detection_stopped`), the chain of changes before it (each within ``confirm``
        of the next) were none: their spans are tested again, so that the test sees the
        misfit. :data:`REOPENED`: a small change re-opened the covariance of 1/T2 there
        (:attr:`reopenings`); the innovation test is not told, since nothing was corrected."""
        Ts = self.config.Ts
        monitor = self.innovation_monitor
        if lookback == REOPENED:
            self.reopenings.append(Reopening(time=sample * Ts, T2_before=T2_before))
            return
        if lookback == STOPPED:
            self.detection_stopped = sample * Ts
            confirm, later = self.change_detection.samples(Ts)["confirm"], sample
            for i in reversed(range(len(self.changes))):
                at = round(self.changes[i].time / Ts)
                if later - at >= confirm:
                    break
                self.changes[i] = replace(self.changes[i], confirmed=False)
                monitor.include(at)
                later = at
            return
        onset = sample - lookback + 1
        self.changes.append(Change(time=sample * Ts, onset=onset * Ts, T2_before=T2_before))
        monitor.exclude(sample, onset, sample + round(SETTLED / Ts))
