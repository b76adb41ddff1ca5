"""A load torque that holds still between its steps: the steps found in each filter's innovations.

The filters' default model lets the load torque wander, a random walk of 1e-3 pu^2 per sample
(0.45 pu per sqrt(s)), so that a load step is followed within about 0.1 s. The price: a load
that wanders explains part of what only 1/T2 and the shaft could explain otherwise. Along the
simulated drives' true trajectories a load constant between its steps would let 4 s of data
determine T2 to 0.3 % or better, the wandering load to 1.4-2.2 % (their Cramer-Rao bounds,
``tests/findings/information.py``), and in a closed loop whose controller sees the measured
speed the wrong noise model also biases T2 (the documentation's "Identifying your drive").

Here each filter takes the load as nearly constant, a random walk of ``walk`` (1e-5 pu^2 per
sample), and finds its steps. Let the load torque step by ``mu`` between samples ``k0 - 1``
and ``k0``. The filter's prior error then carries ``d(k) mu`` with the signature

    d(k0) = e_mL,   d(k+1) = F(k) (I - K(k) C) d(k)

(Willsky and Jones' generalised likelihood ratio, as for a change of T2 in
:mod:`estimators.changes`), and its innovation ``eps(k)`` (variance ``S(k)``) carries
``rho(k) mu``, ``rho = C d``. With ``a = sum rho eps / S`` and ``J = sum rho^2 / S`` from
``k0`` on, the log-likelihood ratio of "the load stepped at k0" is ``lambda = a^2 / J``, its
estimate ``mu = a / J`` with variance ``1 / J``. A hypothesis starts at every sample and is
followed for ``window`` samples; once one at least ``settle`` samples old exceeds
``threshold`` (the largest, if several), the filter re-opens its covariance along the
signature by what the step and its uncertainty were,

    P += d d^T (mu^2 + 1/J)

and its hypotheses start again. Nothing in the state moves: the data after the step decide,
as they would have after a known step with that prior.

Two guards keep a filter whose model does not fit from taking its misfit for load steps
(measured on a prototype over the joint identification's drives: without them the PI drive
with a shaft 40 % stiffer than assumed found 50-150 "steps" while Tc was still 15-20 % off, and
ended with T2 15-150 % off):

- the test is *armed* once the filter's variance of 1/T2 (and of psi, with the shaft
  identified) is below ``armed_below`` of P0; until then the load keeps the default walk;
- a hypothesis may only detect where the filter fitted the data before its onset: the mean
  normalised innovation squared over the ``fit_window`` samples before it at most
  ``fit_max`` (1 where the model fits; a filter still converging, or with a wrong shaft, rings
  at every speed transient and is far above).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import positive
from .errors import EstimatorConfigError
from .two_mass_model import INV_T2, ML, PSI, W1


@dataclass(frozen=True)
class LoadSteps:
    """The settings of the load-step test (see the module docstring).

    walk
        the load torque's random walk once the test is armed (pu^2 per sample).
    threshold
        the GLR level ``a^2 / J`` a hypothesis must exceed.
    window, settle
        a hypothesis is followed for ``window`` samples and may detect once it is ``settle``
        samples old.
    armed_below
        the test arms once the variance of 1/T2 (and psi) is below this fraction of P0.
    fit_window, fit_max
        a hypothesis may detect only if the mean NIS over the ``fit_window`` samples before its
        onset was at most ``fit_max``.
    """

    walk: float = 1e-5
    threshold: float = 20.0
    window: int = 10
    settle: int = 4
    armed_below: float = 0.05
    fit_window: int = 100
    fit_max: float = 1.5

    def __post_init__(self):
        for name in ("walk", "threshold", "armed_below", "fit_max"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("window", "settle", "fit_window"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise EstimatorConfigError(f"load_steps.{name}", "an integer >= 1 (samples)", value)
        if self.settle >= self.window:
            raise EstimatorConfigError("load_steps.settle", f"fewer samples than window ({self.window})", self.settle)


class LoadStepTest:
    """The test's state for ``n`` filters of ``s`` states: ``window`` hypotheses each (a ring,
    slot ``onset % window``), their signatures ``D`` ``(n, window, s)``, sums ``a``, ``J``,
    onsets (-1: none) and whether the filter fitted before each onset; the filters' last
    ``fit_window`` NIS and their sum; whether each filter's test is armed."""

    def __init__(self, settings: LoadSteps, n: int, states: int, P0: np.ndarray, joint: bool):
        self.settings = settings
        W = settings.window
        self.D = np.zeros((n, W, states))
        self.a = np.zeros((n, W))
        self.J = np.zeros((n, W))
        self.onset = np.full((n, W), -1, dtype=np.int64)
        self.fitted = np.zeros((n, W), dtype=bool)
        self.nis = np.zeros((n, settings.fit_window))
        self.total = np.zeros(n)  # the ring's sum, kept as it changes (as the kernel keeps it)
        self.seen = np.zeros(n, dtype=np.int64)  # samples of NIS kept, up to fit_window
        self.armed = np.zeros(n, dtype=bool)
        parameters = [INV_T2, PSI] if joint else [INV_T2]
        self._arming = settings.armed_below * np.diag(P0)[parameters]
        self._parameters = parameters
        self.found = np.zeros(n, dtype=bool)  # filters that found a step at the last update

    def update(self, sample: int, innovation: np.ndarray, S: np.ndarray, K: np.ndarray, P: np.ndarray) -> None:
        """Sample ``sample``'s test on the prior innovations (``S`` their variances, ``K`` the
        update's gains), then each signature through ``(I - K C)``; a filter that finds a step
        re-opens its posterior ``P`` (changed in place)."""
        s = self.settings
        rho = self.D[:, :, W1]
        active = self.onset >= 0
        self.a += np.where(active, rho * (innovation / S)[:, None], 0.0)
        self.J += np.where(active, rho * rho / S[:, None], 0.0)
        self.D -= K[:, None, :] * rho[:, :, None]
        slot = sample % s.fit_window
        nis = innovation * innovation / S
        self.total += nis - self.nis[:, slot]
        self.nis[:, slot] = nis
        self.seen = np.minimum(self.seen + 1, s.fit_window)
        eligible = active & self.fitted & (sample - self.onset >= s.settle) & (self.J > 0) & self.armed[:, None]
        glr = np.where(eligible, self.a * self.a / np.where(self.J > 0, self.J, 1.0), 0.0)
        best = np.argmax(glr, axis=1)
        rows = np.arange(len(best))
        self.found = glr[rows, best] > s.threshold
        for i in np.flatnonzero(self.found):
            h = best[i]
            d = self.D[i, h]
            mu = self.a[i, h] / self.J[i, h]
            P[i] += np.outer(d, d) * (mu * mu + 1.0 / self.J[i, h])
            self.clear(i)

    def arm(self, P: np.ndarray) -> None:
        """Arm the filters whose variances of 1/T2 (and psi) fell below ``armed_below`` of P0."""
        variances = P[:, self._parameters, self._parameters]
        self.armed |= np.all(variances < self._arming, axis=1)

    def predict(self, sample: int, F: np.ndarray) -> None:
        """The signatures through the prediction from ``sample`` with ``F`` ``(n, s, s)``, and a
        new hypothesis of a step at ``sample + 1``."""
        s = self.settings
        D = F[:, None, :, 0] * self.D[:, :, 0, None]  # D <- F D, summed in the kernel's order
        for j in range(1, D.shape[-1]):
            D += F[:, None, :, j] * self.D[:, :, j, None]
        self.D = D
        slot = (sample + 1) % s.window
        self.D[:, slot] = 0.0
        self.D[:, slot, ML] = 1.0
        self.a[:, slot] = 0.0
        self.J[:, slot] = 0.0
        self.onset[:, slot] = sample + 1
        self.fitted[:, slot] = (self.seen >= s.fit_window) & (self.total / s.fit_window <= s.fit_max)

    def walk(self, Q_load: float) -> np.ndarray:
        """Each filter's random walk of the load torque for the next prediction."""
        return np.where(self.armed, self.settings.walk, Q_load)

    def clear(self, i) -> None:
        """Filter(s) ``i``'s hypotheses start again."""
        self.onset[i] = -1
        self.D[i] = 0.0
        self.a[i] = 0.0
        self.J[i] = 0.0

    def reset(self, i) -> None:
        """Filter(s) ``i`` back to their start (an announced reset): unarmed, no NIS kept."""
        self.clear(i)
        self.armed[i] = False
        self.seen[i] = 0
        self.nis[i] = 0.0
        self.total[i] = 0.0


def leave_out_step(monitor, sample: int, window: int) -> None:
    """A filter found a load step at ``sample``: the innovation test (``monitor``, an
    :class:`~estimators.consistency.InnovationMonitor`) leaves out the samples from the oldest
    onset the step can have (``window`` samples before) to it. Between a step and its finding
    the innovations carry it, one-signed and large (the filter did not expect it); after it
    the model fits again, as after a detected change of T2."""
    monitor.exclude(-(sample + 1), sample - window, sample + 1)  # negative keys: the change test's are samples
