"""Detecting a change of the load nobody announces, and correcting the identification at it.

The paper resets members at a known instant (``resets``). On a running machine the load's
T2 may change at any time; once the members have converged, their covariance of ``1/T2``
is small and they follow a change only through its random walk (tens of percent off for
seconds). Each member's innovations say when, and by how much.

**The signature of a jump.** Let ``theta = 1/T2`` jump by ``nu`` between samples ``k0 - 1``
and ``k0``. The filter's prior error ``x - x(k|k-1)`` then carries, on top of what it had,
``D(k) [nu, mu]`` where the columns of ``D`` (the *signatures*) evolve with the filter's own
error dynamics (Willsky and Jones' generalised likelihood ratio, GLR)::

    D(k0) = [e_theta, e_mL]            (with the shaft identified, e_theta + e_psi psi/(1/T1 + theta))
    D(k+1) = F(k) (I - K(k) C) D(k)    (F of Eq. 8-10 at x(k|k), K the update's gain)

and its innovation ``eps(k) = y - w1(k|k-1)`` (variance ``S(k)``) carries ``rho(k) [nu, mu]``
with ``rho(k) = C D(k)``. The load torque's jump ``mu`` is a nuisance: load steps happen, and
the model lets ``mL`` wander anyway. With ``a = sum rho^T eps / S`` and ``J = sum rho^T rho / S``
from ``k0`` to ``k``, the log-likelihood ratio of "theta jumped at k0", maximised over ``nu``
with ``mu`` free, is

    lambda(k0, k) = (a_t - J_tm a_m / J_mm)^2 / (J_tt - J_tm^2 / J_mm)

chi-squared with one degree of freedom where nothing changed and the model fits. A
hypothesis starts every ``spacing`` (0.1 s) and is followed for ``window`` (2 s); a change
is detected when, for some hypothesis at least ``settle`` (0.4 s) old, the smallest
``lambda`` over the members exceeds ``threshold`` (every member, because the MNEKF's model
changed only when no member explains the data). The test runs once some member's variance
of ``1/T2`` is below ``armed_below`` of ``P0``: during the first convergence the innovations
are large by design.

Why a GLR on the signature rather than a test of the innovations' size: a CUSUM of clipped
normalised innovations squared (the first design, measured on the same data) saw a change
of T2 by less than about a half as little more than a load step, and detected 25 of 49
changes between x0.6 and x0.85 or x1.2 and x1.7. The signature separates them: it is the
pattern a changed ``1/T2`` leaves in the innovations over the transients that follow, which
the filter's own gain would take seconds to absorb. Measured (``tests/findings/changes.py``):
on the 120 constant-T2 recordings the settings were chosen on, the largest ``lambda`` was about
51 (a chi-squared variable of one degree of freedom would stay below 30: the model is not
exact across load steps), so the threshold is 80; over 240 seeded changes every change by
x0.6 or less and by x1.2 or more, and 40 of 41 between x0.6 and x0.85, was detected, 0.3-0.65 s after it
(median; at most 1.5 s), with no false alarm in 1.07 h without a change. A hypothesis every
0.1 s detects what one every 0.05 s did, at the same delays (the worst error from 2.5 s after
a change of x0.6-x0.85 4.7 % instead of 3.9 %), at half the cost: the test's work is
``window / spacing`` hypotheses x members x two signatures through ``F`` per sample.

**The correction**: at a detection, each member ``i`` takes the hypothesis' estimate of the
jumps, ``[nu, mu] = J^-1 a``, into its state and the uncertainty of it into its covariance
(``D`` the member's signatures now, before the update)::

    x += D [nu, mu]
    P += 4 D J^-1 D^T,   P[theta, theta] += (D[theta, 0] nu / 4)^2

the estimate's covariance ``J^-1`` widened to its 2-sigma band, and ``1/T2`` left free to move
by a quarter of its correction again: the estimate is linearised about the old ``1/T2`` and
for a large change is itself a fraction of it off. The members keep their place and their
weights; what the data after the change say is in the estimate. Measured on the findings'
240 changes and the adaptive drive: with no such freedom changes of x0.6-x0.85 ended up to
6.5 % off; with the whole correction again the fused T2 overshot to 16 T2N for a few samples
after the adaptive drive's increase (to 3.5 T2N); with a quarter, within 5.6 % and 6.2 T2N.
(Re-seeding the members at x0.5, x1, x2 of the old T2 with ``P0`` and re-running them from the
onset, the first design's restart, ended 11-12 % off on 2 of 30 changes by x0.4-x0.6 when the
detection came early: the members converged together on the short stretch after the change.)

**A small change, seen but not called** (``reopen``): a change of T2 by 10-20 % reaches the
threshold late or never, and the random walk of ``1/T2`` alone takes 4-5 s to follow it (the
drive shows T2 only in its speed transients, here one every 1.5 s). Where, at every sample
for ``reopen_hold`` (0.1 s), the best hypothesis is at least ``reopen_after`` (1 s) old, its
``lambda`` above ``reopen`` (12) but not above the threshold, and every member's estimate of
the jump of ``1/T2`` (``nu D[theta]``) within ``reopen_within`` (15 %) of its ``1/T2``, each
member's variance of ``1/T2`` grows by the square of that estimate::

    P[theta, theta] += (D[theta, 0] nu)^2

and the run's hypotheses start again. Nothing else moves (the decision is :data:`REOPENED`,
the run's ``followed`` changes where T2 then moved: ``cosim.run.trust``): the data after it
decide, and where nothing changed they put ``1/T2`` back where it was. The bound
keeps large changes for the test to call, the age gives the estimate a transient, and the
hold lets a fresh hypothesis take over: a large change shows first in the old hypotheses, as
a small jump diluted over their span (without the hold 16 of 200 called changes, some by
x2.3, were re-opened for instead and not reported). Measured on 240 seeded changes and, to
check the choice, 240 others (``tests/findings/changes.py`` and the same with other seeds):
without re-opening, changes of x0.85-x1.2 left 3 and 4 runs more than 5 % off from 2.5 s
after the change (up to 7.7 and 9.9 %); with it none. The level was chosen before the hold
was added: with 15 one run re-opened during a transient and overshot to 10 %; with 10, two
more of the 240 runs without a change were off by more than 2 % from 0.7 s. With 12 and the
hold the 480 runs without a change give the errors they gave without re-opening. The price:
8 changes of x0.83-x0.86 and x1.16-x1.23 that the test called 0.6-1.7 s after them are now
followed without being called.

**A misfit is no change**: a chain of more than ``repeats`` (2) detections, each within
``confirm`` (4 s) of the one before, means the corrections did not make the model fit (a wrong
shaft, a wrong unit: the innovations then show a jump at every transient): the run's
detection stops and the chain's changes are marked unconfirmed. Two are allowed because a
large change may take more than one correction: the estimate is linearised about the old T2,
and the filters, corrected part of the way, become confident again within a transient. The
first detection waits for ``settle`` (0.4 s) of the hypothesis' data. (With 0.25 s, 2 of 57
changes by x0.4-x0.6 ended 7-23 % off, the first estimate of the jump being poorer; with
0.4 s the worst is 5.6 % from 2.5 s after the change, and allowing three corrections changes
nothing on the findings' runs.)

**A load step found is no reason to start again** (``filter.load: steps``,
:mod:`estimators.load_steps`): a step the filters find re-opens their covariance along its
signature, they absorb it within a few samples, and the change test's hypotheses keep what
they hold; those that span the step may still detect a change but no longer re-open for a
small one, whose jump of ``1/T2`` the step's leftover in the innovations mimics. Started
again at every found step (the first design), they lost a change of T2 that came within
about 0.5 s of a load step, or whose own first samples the load-step test took for steps;
the detection then came from a later hypothesis fed by a step's innovations and its
correction sent ``1/T2`` towards its bound. Kept and allowed to re-open, they re-opened on
constant-T2 recordings a second after a load step (the joint identification table's stiff
shafts at 1 T2N, T2 then up to 3.9 % off). Measured over the findings' 240 changes
(``tests/findings/changes.py --load steps``, T2 alone): 235 within 5 % from 2.5 s after the
change (209 started again; 239 with the load's random walk, the templates' default), 223
trusted, all inside their band, no false alarm on the 240 without a change; identifying the
shaft too (``--joint``) 211 (197), the median delays 0.29-0.55 s (0.70-1.04 s).

The innovation test (:mod:`estimators.consistency`) leaves out the span from a change's onset
to ``SETTLED`` (1 s) after its detection: corrected, not restarted, the filters fit before it
and after it, and a model that does not fit shows outside such spans (a misfit taken for
changes of the load at a few transients is still found by the test; a stopped chain's spans
are tested again).

Turn it off (``changes: off``) to reproduce the paper's set-ups, or where a change must only
ever be announced.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .config import positive
from .errors import EstimatorConfigError
from .two_mass_model import INV_T2, ML, PSI, W1

WIDEN = 4.0  # the correction's covariance: (2 sigma)^2 times the jump estimate's
STOPPED, REOPENED = -1, -2  # the detector's decisions besides a detection's lookback (> 0) and nothing (0)
SETTLED = 1.0  # s after a detection the innovation test leaves out with the span since the onset
FREE = 0.25  # 1/T2 free to move by this fraction of its correction again (see the module docstring)


@dataclass(frozen=True)
class ChangeDetection:
    """The settings of the change test and correction (see the module docstring).

    threshold
        the GLR level every member's ``lambda`` must exceed.
    spacing, window
        a hypothesised onset every ``spacing`` s, each followed for ``window`` s.
    settle
        a hypothesis detects once it is at least this old (s): the estimate of the jump
        needs some of the transient that shows it.
    armed_below
        the test runs once some member's variance of ``1/T2`` is below this fraction of P0.
    confirm, repeats
        more than ``repeats`` detections in a row, each within ``confirm`` s of the one
        before: the corrections did not make the model fit, the model does not fit; the
        run's detection stops.
    reopen, reopen_after, reopen_within, reopen_hold
        a small change, seen but not called: where, at every sample for ``reopen_hold`` s,
        the best hypothesis is at least ``reopen_after`` s old, its ``lambda`` above ``reopen``
        (and not above ``threshold``) and every member's estimate of the jump of ``1/T2``
        within ``reopen_within`` of it, each member's variance of ``1/T2`` grows by the square
        of that estimate; nothing else moves (decision :data:`REOPENED`). ``reopen`` equal to
        ``threshold``: never.
    """

    threshold: float = 80.0
    spacing: float = 0.1
    window: float = 2.0
    settle: float = 0.4
    armed_below: float = 0.05
    confirm: float = 4.0
    repeats: int = 2
    reopen: float = 12.0
    reopen_after: float = 1.0
    reopen_within: float = 0.15
    reopen_hold: float = 0.1

    def __post_init__(self):
        for name in ("threshold", "spacing", "window", "settle", "armed_below", "confirm", "reopen",
                     "reopen_after", "reopen_within"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        object.__setattr__(self, "reopen_hold", positive("reopen_hold", self.reopen_hold, allow_zero=True))
        if self.reopen > self.threshold:
            raise EstimatorConfigError("reopen", f"at most the threshold ({self.threshold:g}; equal: never)",
                                       self.reopen)
        if self.armed_below >= 1:
            raise EstimatorConfigError("armed_below", "a fraction of P0 below 1", self.armed_below)
        if self.spacing > self.window:
            raise EstimatorConfigError("spacing", f"at most the window ({self.window:g} s)", self.spacing)
        if self.settle >= self.window:
            raise EstimatorConfigError("settle", f"less than the window ({self.window:g} s)", self.settle)
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, (int, np.integer)) or self.repeats < 1:
            raise EstimatorConfigError("repeats", "a whole number >= 1", self.repeats)

    def samples(self, Ts: float) -> dict:
        """The durations in samples: ``spacing``, ``hypotheses`` (how many are followed at
        once), ``settle``, ``confirm``, ``reopen_after``, ``reopen_hold``."""
        spacing = max(1, int(round(self.spacing / Ts)))
        return {"spacing": spacing, "hypotheses": max(1, int(round(self.window / Ts)) // spacing),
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


def glr(a: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``lambda`` of the module docstring from ``a`` ``(..., 2)`` and ``J`` ``(..., 3)``
    (``J_tt, J_tm, J_mm``); 0 where the information is not positive."""
    ratio = np.divide(J[..., 1], J[..., 2], out=np.zeros(J.shape[:-1]), where=J[..., 2] > 0.0)
    a_c = a[..., 0] - ratio * a[..., 1]
    J_c = J[..., 0] - ratio * J[..., 1]
    return np.divide(a_c * a_c, J_c, out=np.zeros(J_c.shape), where=J_c > 0.0)


class ChangeDetector:
    """The test and correction for ``runs`` runs of ``n`` members (numpy; the native
    kernel's ``mnekf_detect`` is the same arithmetic).

    Per sample, :meth:`before_update` on the members' prior, and :meth:`after_sample` with
    the sample's input, the members' posterior and the fused T2.
    """

    def __init__(self, settings: ChangeDetection, config, n: int, runs: int):
        self.settings, self.config, self.n, self.runs = settings, config, n, runs
        counts = settings.samples(config.Ts)
        self.spacing, self.m = counts["spacing"], counts["hypotheses"]
        self.settle, self.confirm = counts["settle"], counts["confirm"]
        self.reopen_after, self.reopen_hold = counts["reopen_after"], counts["reopen_hold"]
        self.armed_level = settings.armed_below * config.P0[INV_T2, INV_T2]
        s = config.states
        self.D = np.zeros((runs, self.m, n, 2, s))  # signatures of a theta and an mL jump, per hypothesis
        self.a = np.zeros((runs, self.m, n, 2))
        self.J = np.zeros((runs, self.m, n, 3))  # J_tt, J_tm, J_mm
        self.start = np.full((runs, self.m), -1)  # each hypothesis' onset, -1 none
        self.start_T2 = np.zeros((runs, self.m))  # the fused T2 at it
        self.stepped = np.zeros((runs, self.m), dtype=bool)  # a load step found since the onset: no re-opening
        self.T2_last = np.zeros(runs)
        self.T2_before = np.zeros(runs)  # at the onset of each run's last detected change or re-opening
        self.last = np.full(runs, -1)  # the sample of each run's last detection, -1 none
        self.chain = np.zeros(runs, dtype=int)  # detections in a row, each within `confirm` of the one before
        self.stopped = np.zeros(runs, dtype=bool)  # a chain grew longer than `repeats`: a misfit
        self.seen = np.full(runs, -1)  # since when a small change is seen at every sample, -1 none

    def load_step_found(self, run: int) -> None:
        """A member of run ``run`` found a load step: the hypotheses followed now hold its
        innovations, which a small jump of ``1/T2`` would explain as well; they may still detect
        a change, no longer re-open for a small one (the module docstring)."""
        self.stepped[run, self.start[run] >= 0] = True

    def clear(self, run: int) -> None:
        """An announced reset of the run (or a correction): every hypothesis starts again."""
        self.start[run] = -1
        self.seen[run] = -1
        self.D[run] = 0.0
        self.a[run] = 0.0
        self.J[run] = 0.0

    def before_update(self, sample: int, x: np.ndarray, P: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The test on the prior ``x`` ``(runs, n, s)``, ``P`` ``(runs, n, s, s)`` with the
        measurements ``y`` ``(runs,)``; corrects the runs that detect a change (``x``, ``P``
        changed in place). Returns per run the samples since the detecting hypothesis' onset
        + 1 (0 where nothing was detected; :data:`STOPPED` where the detection stopped: a
        misfit; :data:`REOPENED` where a small change re-opened the covariance of 1/T2)."""
        S = P[:, :, W1, W1] + self.config.R
        w = (y[:, None] - x[:, :, W1]) / S
        K = P[:, :, :, W1] / S[..., None]
        armed = (P[:, :, INV_T2, INV_T2].min(axis=1) < self.armed_level) & ~self.stopped
        for r in np.flatnonzero(~armed & (self.start >= 0).any(axis=1)):
            self.clear(r)
        if sample % self.spacing == 0:
            self._begin(sample, (sample // self.spacing) % self.m, x, armed)
        rho = self.D[..., W1]  # (runs, m, n, 2); 0 for the hypotheses not followed
        self.a += rho * w[:, None, :, None]
        self.J[..., 0] += rho[..., 0] * rho[..., 0] / S[:, None, :]
        self.J[..., 1] += rho[..., 0] * rho[..., 1] / S[:, None, :]
        self.J[..., 2] += rho[..., 1] * rho[..., 1] / S[:, None, :]
        detected = np.zeros(self.runs, dtype=int)
        level = glr(self.a, self.J).min(axis=2)  # (runs, m): every member
        level[(self.start < 0) | (sample - self.start < self.settle)] = 0.0
        best = np.argmax(level, axis=1)
        top = level[np.arange(self.runs), best]
        small = np.array([self.settings.reopen < top[r] <= self.settings.threshold and self._small(r, best[r], sample, x)
                          for r in range(self.runs)], dtype=bool)
        self.seen[~small] = -1
        self.seen[small & (self.seen < 0)] = sample
        for r in np.flatnonzero(small & (sample - self.seen >= self.reopen_hold)):
            self._reopen(r, best[r], P)
            detected[r] = REOPENED
        for r in np.flatnonzero(top > self.settings.threshold):
            near = self.last[r] >= 0 and sample - self.last[r] < self.confirm
            self.chain[r] = self.chain[r] + 1 if near else 1
            self.last[r] = sample
            if self.chain[r] > self.settings.repeats:
                self.stopped[r] = True  # the corrections did not make the model fit: a misfit, no change
                detected[r] = STOPPED
            else:
                detected[r] = self._correct(r, best[r], sample, x, P)
            self.clear(r)
        # the posterior's signatures: (I - K C) D
        self.D -= K[:, None, :, None, :] * self.D[..., W1][..., None]
        return detected

    def _begin(self, sample: int, j: int, x: np.ndarray, armed: np.ndarray) -> None:
        """Hypothesis ``j`` of the armed runs: a jump between the previous sample and this one."""
        self.D[armed, j] = 0.0
        self.D[armed, j, :, 0, INV_T2] = 1.0
        if self.config.joint:  # psi = (1/T1 + theta)/Tc moves with theta
            xa = x[armed]
            self.D[armed, j, :, 0, PSI] = xa[:, :, PSI] / (1.0 / self.config.T1 + xa[:, :, INV_T2])
        self.D[armed, j, :, 1, ML] = 1.0
        self.a[armed, j] = 0.0
        self.J[armed, j] = 0.0
        self.start[armed, j] = sample
        self.stepped[armed, j] = False
        self.start_T2[armed, j] = self.T2_last[armed]

    def _jumps(self, r: int, j: int) -> tuple:
        """Hypothesis ``j`` of run ``r``, per member: the estimated jumps ``nu``, ``mu`` and
        their covariance ``J^-1`` (``C00, C01, C11``)."""
        a, J = self.a[r, j], self.J[r, j]  # (n, 2), (n, 3)
        det = J[:, 0] * J[:, 2] - J[:, 1] * J[:, 1]
        C00, C01, C11 = J[:, 2] / det, -J[:, 1] / det, J[:, 0] / det
        return C00 * a[:, 0] + C01 * a[:, 1], C01 * a[:, 0] + C11 * a[:, 1], C00, C01, C11

    def _small(self, r: int, j: int, sample: int, x: np.ndarray) -> bool:
        """Whether hypothesis ``j`` of run ``r`` is old enough and its every jump of ``1/T2``
        small enough to re-open for (a large change is for the test to call)."""
        if sample - self.start[r, j] < self.reopen_after or self.stepped[r, j]:
            return False
        step = self.D[r, j, :, 0, INV_T2] * self._jumps(r, j)[0]
        return not np.any(np.abs(step) > self.settings.reopen_within * x[r, :, INV_T2])

    def _reopen(self, r: int, j: int, P: np.ndarray) -> None:
        """A small change seen by hypothesis ``j`` of run ``r`` but not called (the module
        docstring): each member's variance of ``1/T2`` grows by its jump's square; the fused T2
        at the hypothesis' onset is kept as :attr:`T2_before`."""
        step = self.D[r, j, :, 0, INV_T2] * self._jumps(r, j)[0]
        P[r, :, INV_T2, INV_T2] += step * step
        self.T2_before[r] = self.start_T2[r, j]
        self.clear(r)

    def _correct(self, r: int, j: int, sample: int, x: np.ndarray, P: np.ndarray) -> int:
        """Each member of run ``r`` takes hypothesis ``j``'s estimate of the jumps."""
        D = self.D[r, j]  # (n, 2, s)
        nu, mu, C00, C01, C11 = self._jumps(r, j)
        x[r] += D[:, 0, :] * nu[:, None] + D[:, 1, :] * mu[:, None]
        G0 = D[:, 0, :] * C00[:, None] + D[:, 1, :] * C01[:, None]  # (D J^-1) columns
        G1 = D[:, 0, :] * C01[:, None] + D[:, 1, :] * C11[:, None]
        A = WIDEN * (G0[:, :, None] * D[:, 0, None, :] + G1[:, :, None] * D[:, 1, None, :])
        P[r] += 0.5 * (A + A.transpose(0, 2, 1))
        moved = FREE * D[:, 0, INV_T2] * nu
        P[r, :, INV_T2, INV_T2] += moved * moved
        lo, hi = self.config.inv_T2_bounds
        x[r, :, INV_T2] = np.minimum(np.maximum(x[r, :, INV_T2], lo), hi)
        if self.config.joint:
            psi_lo, psi_hi = self.config.psi_bounds
            x[r, :, PSI] = np.minimum(np.maximum(x[r, :, PSI], psi_lo), psi_hi)
        self.T2_before[r] = self.start_T2[r, j]
        return sample - self.start[r, j] + 1

    def after_sample(self, u: np.ndarray, members: np.ndarray, T2: np.ndarray) -> None:
        """The sample's input ``u`` ``(runs,)``, the members' posterior ``(runs, n, s)`` and the
        fused T2 ``(runs,)``: the signatures through the prediction, ``D <- F D``."""
        self.T2_last[:] = T2
        if not (self.start >= 0).any():
            return
        s = self.config.states
        _, F = self.config.model.transition(members.reshape(-1, s), np.repeat(u, self.n))
        F = F.reshape(self.runs, self.n, s, s)
        self.D = np.einsum("rnij,rmnqj->rmnqi", F, self.D)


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


class SingleFilterDetector:
    """The test and correction for one filter (an NEKF): a :class:`ChangeDetector` of one
    member and one run, on the filter's ``x`` ``(s,)`` and ``P`` ``(s, s)`` in place (the
    native kernel's counterpart: :class:`estimators.native.mnekf.NativeSingleDetector`)."""

    def __init__(self, settings: ChangeDetection, config):
        self._detector = ChangeDetector(settings, config, 1, 1)

    @property
    def T2_before(self) -> float:
        """T2 at the onset of the last detected change (s)."""
        return float(self._detector.T2_before[0])

    def before_update(self, sample: int, x: np.ndarray, P: np.ndarray, y: float) -> int:
        """:meth:`ChangeDetector.before_update` of the prior ``x``, ``P``; returns its decision."""
        return int(self._detector.before_update(sample, x[None, None], P[None, None], np.array([y], float))[0])

    def after_sample(self, u: float, x: np.ndarray, T2: float) -> None:
        """:meth:`ChangeDetector.after_sample` with the posterior ``x`` and its T2."""
        self._detector.after_sample(np.array([u], float), x[None, None], np.array([T2], float))

    def clear(self) -> None:
        """Every hypothesis starts again (:meth:`ChangeDetector.clear`)."""
        self._detector.clear(0)

    def load_step_found(self) -> None:
        """:meth:`ChangeDetector.load_step_found`."""
        self._detector.load_step_found(0)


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
