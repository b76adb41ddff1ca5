"""Detecting a change of the load nobody announces, and restarting the identification at it.

The paper resets members at a known instant (``resets``). On a running machine the load's
T2 may change at any time; once the members have converged, their covariance of ``1/T2``
is small and they follow a change only slowly (tens of percent off for seconds). The
innovations say when: a filter whose model fits has normalised innovations

    e(k) = (y(k) - w1(k|k-1)) / sqrt(S(k)),    S(k) = P11(k|k-1) + R

of unit variance; a changed T2 leaves a deterministic part in them while the drive
accelerates.

**The test: a CUSUM of clipped exceedances** per member ``i``::

    g_i(k) = max(0, g_i(k-1) + min(e_i(k)^2, cap) - drift)

with ``drift = 2`` and ``cap = 9``. For a filter whose model fits, ``e^2`` is chi-squared
with one degree of freedom: ``min(e^2, 9) - 2`` has mean -1.0, so ``g`` returns to 0 within a
few samples of any excursion. A change is detected when every member's ``g`` exceeds
``threshold = 100``: at least 15 samples at 3 sigma or beyond, more of smaller misfits, since
the last sample at which some member fitted. Every member, because the MNEKF is a change of
model only when no member explains the data. The cap is what tells a load *step* from a
changed T2: the load torque is a random walk in the model, so a step gives a burst of a few
samples of huge innovations until the estimate of ``mL`` has caught up, while a changed T2
leaves a moderate misfit over the whole transient. Clipped, a sample adds at most 7: the
sum grows with the duration of the misfit, not its size, and so does not depend on the noise
level or on the step's height. On the identification tables' 32 constant-T2 recordings (load
steps of 0.2-0.7 pu) the largest ``min_i g_i`` is 45; a Gaussian CUSUM for a variance
increase (drift ``ln(v) v/(v - 1)`` for a factor ``v``, no cap) cannot separate the two.

What the innovations cannot show, the test cannot detect: a change of T2 by less than about
a third moves them little (the filters' estimate of the load torque absorbs most of it while
the drive accelerates), and such changes are followed only through the random walk of
``1/T2`` (``Q[4, 4]``), within several percent seconds later.

The test runs only once the identification has settled (*armed*: some member's variance
of ``1/T2`` has fallen below ``armed_below`` of ``P0``): during the first convergence the
innovations are large by design.

**The restart**: the onset ``k0`` is the first sample of the run of ``min_i g_i > 0`` that
crossed the threshold (the standard CUSUM estimate of the change time). The members are
put back to their state before ``k0`` (kept when the run began), re-seeded around the
fused T2 before the change -- ``T2_i = T2 * 2^(-1 + 2 i/(n - 1))``, so ``x0.5, x1, x2`` for
three members: a decrease is caught as well as an increase -- with ``P = P0`` (the
announced reset's covariance) and equal weights, and re-run over the samples
``k0 .. k-1`` (kept, at most ``lookback`` seconds of them), before sample ``k`` is
processed. Without the re-run the re-seeded members would see only what is left of the
transient that revealed the change, and end up to 40 % off until the next one; with it
they see all of it. With the shaft identified, each member keeps its Tc.

Measured on independently simulated drives (``tests/findings/changes.py``): detection
0.07-1.4 s after the change (the first transient after it), T2 back within 2.5 % from
2.5 s after it, no detection on the identification tables' 32 constant-T2 recordings.
Turn it off (``changes: off``) to reproduce the paper's set-ups, or where a change must
only ever be announced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import positive
from .errors import EstimatorConfigError
from .two_mass_model import INV_T2, PSI, W1


@dataclass(frozen=True)
class ChangeDetection:
    """The settings of the change test and restart (see the module docstring).

    threshold
        the CUSUM level every member must exceed.
    drift, cap
        a sample adds ``min(e^2, cap) - drift``; ``0 < drift < cap``.
    armed_below
        the test runs once some member's variance of ``1/T2`` is below this fraction of P0.
    lookback
        the longest span (s) re-run from the onset; an older onset restarts at the sample.
    confirm
        a detection within this time (s) of a restart is no change of the load: the restart
        did not make the model fit, the model does not fit; the run's detection stops.
    """

    threshold: float = 100.0
    drift: float = 2.0
    cap: float = 9.0
    armed_below: float = 0.05
    lookback: float = 1.0
    confirm: float = 4.0

    def __post_init__(self):
        for name in ("threshold", "drift", "cap", "armed_below", "lookback", "confirm"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        if self.drift >= self.cap:
            raise EstimatorConfigError("drift", f"a number below cap ({self.cap:g})", self.drift)
        if self.armed_below >= 1:
            raise EstimatorConfigError("armed_below", "a fraction of P0 below 1", self.armed_below)

    def lookback_samples(self, Ts: float) -> int:
        return max(1, int(round(self.lookback / Ts)))

    def confirm_samples(self, Ts: float) -> int:
        return max(1, int(round(self.confirm / Ts)))


def seed_factors(n: int) -> np.ndarray:
    """The factors on the fused T2 the ``n`` members restart at: ``2^linspace(-1, 1, n)``
    (``[1]`` for one member)."""
    return np.ones(1) if n == 1 else 2.0 ** np.linspace(-1.0, 1.0, n)


def reseed(x: np.ndarray, T2: float, factors: np.ndarray, config) -> np.ndarray:
    """Members' states ``x`` ``(n, s)`` with 1/T2 at ``1/(T2 * factors)`` (clipped into its
    bounds) and, with the shaft identified, psi keeping each member's Tc."""
    x = x.copy()
    lo, hi = config.inv_T2_bounds
    inv_T1 = 1.0 / config.T1
    Tc = (inv_T1 + x[:, INV_T2]) / x[:, PSI] if config.joint else None
    x[:, INV_T2] = np.minimum(np.maximum(1.0 / (T2 * factors), lo), hi)
    if config.joint:
        psi_lo, psi_hi = config.psi_bounds
        x[:, PSI] = np.minimum(np.maximum((inv_T1 + x[:, INV_T2]) / Tc, psi_lo), psi_hi)
    return x


@dataclass(frozen=True)
class Change:
    """A detected change: ``time`` (s) of the detection, ``onset`` (s) where its CUSUM began,
    ``T2_before`` the fused T2 before the onset (s); ``confirmed`` False when the innovations
    rejected the model again within ``confirm`` of its restart (then it was a misfit, not a
    change, and the detection stopped)."""

    time: float
    onset: float
    T2_before: float
    confirmed: bool = True


class ChangeDetector:
    """The test and restart for ``runs`` runs of ``n`` members (numpy; the native kernel's
    ``mnekf_detect`` is the same arithmetic).

    Per sample, :meth:`before_update` on the members' prior, and :meth:`after_sample` with
    the sample's input, measurement and fused T2. ``rerun(run, x, P, scores, u, y)`` steps one run's members over
    arrays of samples and returns their ``(x, P, scores)``: the estimator's own stepping.
    """

    def __init__(self, settings: ChangeDetection, config, n: int, runs: int):
        self.settings, self.config, self.n, self.runs = settings, config, n, runs
        self.L = settings.lookback_samples(config.Ts)
        self.armed_level = settings.armed_below * config.P0[INV_T2, INV_T2]
        self.factors = seed_factors(n)
        self.g = np.zeros((runs, n))
        self.onset = np.full(runs, -1)  # the sample a positive run began, -1 none
        self.saved: list = [None] * runs  # the members' states at it and the fused T2 before it
        self.T2_before = np.zeros(runs)  # of each run's last detected change
        self.T2_last = np.zeros(runs)
        self.confirm = settings.confirm_samples(config.Ts)
        self.last = np.full(runs, -1)  # the sample of each run's last restart
        self.stopped = np.zeros(runs, dtype=bool)  # a detection came within `confirm` of a restart
        self.u = np.zeros((self.L, runs))  # the last L samples, sample j at j % L
        self.y = np.zeros((self.L, runs))

    def clear(self, run: int) -> None:
        """An announced reset of the run: the test starts again."""
        self.g[run] = 0.0
        self.onset[run] = -1
        self.saved[run] = None

    def before_update(self, sample: int, x: np.ndarray, P: np.ndarray, scores: np.ndarray, y: np.ndarray,
                      rerun) -> np.ndarray:
        """The test on the prior ``x`` ``(runs, n, s)``, ``P`` ``(runs, n, s, s)`` with the
        measurements ``y`` ``(runs,)``; restarts the runs that detect a change (``x``, ``P``,
        ``scores`` changed in place). Returns the look-back of each run (samples re-run + 1;
        0 where nothing was detected; -1 where the detection stopped: a misfit)."""
        s = self.settings
        S = P[:, :, W1, W1] + self.config.R
        e = y[:, None] - x[:, :, W1]
        e2 = e * e / S
        armed = (P[:, :, INV_T2, INV_T2].min(axis=1) < self.armed_level) & ~self.stopped
        was_zero = self.g.min(axis=1) == 0.0
        g = np.maximum(0.0, self.g + np.minimum(e2, s.cap) - s.drift)
        g[~armed] = 0.0
        self.g = g
        detected = np.zeros(self.runs, dtype=int)
        for r in np.flatnonzero(was_zero & (g.min(axis=1) > 0.0)):
            self.onset[r] = sample
            self.saved[r] = (x[r].copy(), self.T2_last[r])
        for r in np.flatnonzero(g.min(axis=1) > s.threshold):
            if self.last[r] >= 0 and sample - self.last[r] < self.confirm:
                self.stopped[r] = True  # the restart did not make the model fit: a misfit, no change
                detected[r] = -1
            else:
                detected[r] = self._restart(r, sample, x, P, scores, rerun)
                self.last[r] = sample
        return detected

    def _restart(self, r: int, sample: int, x, P, scores, rerun) -> int:
        k0 = self.onset[r]
        if k0 < 0 or sample - k0 > self.L:  # no onset kept, or too old: restart here
            k0, (x_r, T2_before) = sample, (x[r], self.T2_last[r])
        else:
            x_r, T2_before = self.saved[r]
        x_r = reseed(x_r, T2_before, self.factors, self.config)
        P_r = np.broadcast_to(self.config.P0, P[r].shape).copy()
        scores_r = np.zeros(self.n)
        if sample > k0:
            span = np.arange(k0, sample) % self.L
            x_r, P_r, scores_r = rerun(r, x_r, P_r, scores_r, self.u[span, r], self.y[span, r])
        x[r], P[r], scores[r] = x_r, P_r, scores_r
        self.clear(r)
        self.T2_before[r] = T2_before
        return sample - k0 + 1

    def after_sample(self, sample: int, u: np.ndarray, y: np.ndarray, T2: np.ndarray) -> None:
        """Keep the sample's input, measurement and fused T2 (each ``(runs,)``)."""
        self.u[sample % self.L] = u
        self.y[sample % self.L] = y
        self.T2_last[:] = T2
