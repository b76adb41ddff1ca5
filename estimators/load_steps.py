"""A load torque that holds still between its steps: the steps found in each filter's innovations.

The filters' default model lets the load torque wander, a random walk of 1e-3 pu^2 per sample
(0.45 pu per sqrt(s)), so that a load step is followed within about 0.1 s. The price: a load
that wanders explains part of what only 1/T2 and the shaft could explain otherwise (the data's
Cramer-Rao bound of T2 is several times wider for it: ``tests/findings/information.py``).

Here each filter takes the load as nearly constant, a random walk of ``walk`` per sample, and
finds its steps: a generalised likelihood ratio on the signature of a step of the load torque
(:mod:`estimators.glr`, one column ``D(k0) = e_mL``), ``lambda = a^2 / J``. A hypothesis
begins at every sample and is followed for ``window`` samples; once one at least ``settle``
samples old exceeds ``threshold`` (the largest, if several), the filter is corrected by the
step's estimate as Willsky and Jones correct at a detected jump,

    x += d mu,    P += d d^T / J,      mu = a / J,

``d`` the hypothesis' signature now (the step's part of the filter's error): the state takes
the step, the covariance its uncertainty. The filter's hypotheses then start again; a change
test running beside it (:mod:`estimators.changes`) takes the step as a nuisance of its own
hypotheses, with the correction added back.

**A step the window cannot tell from a change of T2.** During a speed transient a step of
the load and a jump of 1/T2 at the same onset leave nearly the same signature over the
``window``: each hypothesis also carries the signature ``e_theta`` of that rival (not tested,
``theta`` column), and the squared correlation of the two over the window,
``r^2 = J_st^2 / (J_ss J_tt)``, says how well the data told them apart. Where ``r^2`` exceeds
``AMBIGUOUS_R2`` the step is *ambiguous*: a correction by its estimate would commit to it, and
where the change of T2 was the cause, move the state the wrong way. An ambiguous step is
hedged instead: nothing in the state moves and the covariance opens along the signature by
what the step and its uncertainty were, ``P += d d^T (mu^2 + 1/J)``, for the data after it to
decide; the change test takes it as a nuisance only of hypotheses already settled before it.

Two guards keep a filter whose model does not fit from taking its misfit for load steps:

- the test is *armed* once the filter's variances of 1/T2 (and of psi and 1/T1, where
  identified) are below ``armed_below`` of P0; until then the load keeps the default walk;
- a hypothesis may only detect where the filter fitted the data before its onset: the mean
  normalised innovation squared over the ``fit_window`` samples before it at most
  ``fit_max`` (1 where the model fits; a filter still converging, or with a wrong shaft, rings
  at every speed transient and is far above).

Every default and what it was chosen on is in :data:`CONSTANTS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import positive
from .errors import EstimatorConfigError
from .glr import SignatureBank
from .layout import allocate
from .provenance import Constant, Constants
from .two_mass_model import INV_T2, ML

CONSTANTS = Constants(
    Constant("walk", 1e-5, "pu^2 per sample", "tuned", "on the joint identification's search of "
             "tests/findings/identification.py --joint-search (42 recordings): T2 within 2 % from 4 s on all"),
    Constant("threshold", 20.0, "1", "tuned", "on a prototype over the joint identification's drives"),
    Constant("window", 10, "samples", "tuned", "on a prototype over the joint identification's drives: a step shows "
             "in w1 only through the shaft, within a few samples"),
    Constant("settle", 4, "samples", "tuned", "on a prototype over the joint identification's drives"),
    Constant("armed_below", 0.05, "1", "tuned", "on a prototype: without arming, the PI drive with a shaft 40 % "
             "stiffer found 50-150 steps while Tc was 15-20 % off"),
    Constant("fit_window", 100, "samples", "tuned", "on a prototype over the joint identification's drives"),
    Constant("fit_max", 1.5, "1", "tuned", "on a prototype: the mean NIS of a fitting filter is about 1, of one still "
             "converging or with a wrong shaft far above"),
    Constant("AMBIGUOUS_R2", 0.5, "1", "derived", "from the variance of the step's estimate: with a jump of 1/T2 "
             "at the same onset left free it grows by 1/(1 - r^2), more than twice above r^2 = 1/2"),
)
AMBIGUOUS_R2 = CONSTANTS.value("AMBIGUOUS_R2")  # a found step no better determined than a jump of 1/T2: hedged
STEP, THETA = 0, 1  # the columns of a hypothesis: the step of the load (tested), a jump of 1/T2 (its rival)


@dataclass(frozen=True)
class LoadSteps:
    """The settings of the load-step test (see the module docstring; every default with its
    provenance in :data:`CONSTANTS`).

    Parameters
    ----------
    walk
        the load torque's random walk once the test is armed (pu^2 per sample).
    threshold
        the GLR level ``a^2 / J`` a hypothesis must exceed.
    window, settle
        a hypothesis is followed for ``window`` samples and may detect once it is ``settle``
        samples old.
    armed_below
        the test arms once the variances of 1/T2 (and psi, 1/T1) are below this fraction of P0.
    fit_window, fit_max
        a hypothesis may detect only if the mean NIS over the ``fit_window`` samples before its
        onset was at most ``fit_max``.
    """

    walk: float = CONSTANTS.value("walk")
    threshold: float = CONSTANTS.value("threshold")
    window: int = CONSTANTS.value("window")
    settle: int = CONSTANTS.value("settle")
    armed_below: float = CONSTANTS.value("armed_below")
    fit_window: int = CONSTANTS.value("fit_window")
    fit_max: float = CONSTANTS.value("fit_max")

    def __post_init__(self):
        for name in ("walk", "threshold", "armed_below", "fit_max"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("window", "settle", "fit_window"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise EstimatorConfigError(f"load_steps.{name}", "an integer >= 1 (samples)", value)
        if self.settle >= self.window:
            raise EstimatorConfigError("load_steps.settle", f"fewer samples than window ({self.window})", self.settle)


def loads_dims(settings: LoadSteps, filters: int, states: int, detecting: bool) -> dict:
    """The dimensions of the test's state (:mod:`estimators.layout`): one step hypothesis per
    sample of the window, its columns the step and its rival; with a change test beside it, the
    projections of the window kept (the change test's nuisance columns reach back to a found
    step's onset)."""
    return {"filters": filters, "states": states, "slots": settings.window, "columns": 2,
            "ring": settings.window if detecting else 0, "fit_window": settings.fit_window}


class LoadStepTest:
    """The test for ``filters`` filters of ``states`` states (the numpy reference; the kernel's
    ``load_*`` is the same arithmetic on the same arrays, ``mnekf_loads``): per filter a ring
    of ``window`` hypotheses (slot ``onset % window``), whether the filter fitted before each
    onset, the last ``fit_window`` NIS and their sum, whether the test is armed.

    Per sample: :meth:`after_update` (the test; a step found corrects ``x``, ``P``),
    :meth:`walk` before the prediction, :meth:`through_prediction` after it.
    """

    def __init__(self, settings: LoadSteps, filters: int, config, detecting: bool = False):
        self.settings = settings
        self.dims = loads_dims(settings, filters, config.states, detecting)
        self.arrays = allocate("mnekf_loads", self.dims)
        self.bank = SignatureBank(**{k: self.dims[k] for k in ("filters", "slots", "columns", "states", "ring")},
                                  arrays={k[4:]: v for k, v in self.arrays.items() if k.startswith("glr.")})
        for name, array in self.arrays.items():
            if not name.startswith("glr."):
                setattr(self, name, array)
        parameters = list(range(INV_T2, config.states))  # 1/T2, and psi and 1/T1 where identified
        self._arming = settings.armed_below * np.diag(config.P0)[parameters]
        self._parameters = parameters
        self._model = config.model

    def after_update(self, sample: int, eps: np.ndarray, S: np.ndarray, K: np.ndarray, x: np.ndarray,
                     P: np.ndarray, clip, on_found=None) -> None:
        """Sample ``sample``'s test on the prior innovations ``eps`` (variances ``S``; ``K`` the
        update's gains), the signatures through ``(I - K C)``; a filter that finds a step is
        corrected or hedged (its posterior ``x``, ``P`` in place, ``clip`` keeping its parameters
        in their bounds), ``on_found(f)`` is told before its hypotheses start again."""
        s, bank = self.settings, self.bank
        bank.accumulate(sample, eps, S)
        bank.through_update(K)
        slot = sample % s.fit_window
        nis = eps * eps / S
        self.total += nis - self.nis[:, slot]
        self.nis[:, slot] = nis
        self.seen[:] = np.minimum(self.seen + 1, s.fit_window)
        a, J = bank.a[..., STEP], bank.J[..., STEP, STEP]
        eligible = (bank.active & (self.fitted != 0) & (sample - bank.onset >= s.settle) & (J > 0)
                    & (self.armed != 0)[:, None])
        glr = np.where(eligible, a * a / np.where(J > 0, J, 1.0), 0.0)
        best = np.argmax(glr, axis=1)
        found = glr[np.arange(len(best)), best] > s.threshold
        self.found[:] = found
        self.found_slot[:] = np.where(found, best, -1)
        for f in np.flatnonzero(found):
            h = best[f]
            d = bank.D[f, h, STEP].copy()
            mu = a[f, h] / J[f, h]
            Jh = bank.J[f, h]
            r2 = (Jh[STEP, THETA] * Jh[STEP, THETA] / (Jh[STEP, STEP] * Jh[THETA, THETA]) if Jh[THETA, THETA] > 0
                  else 0.0)
            self.ambiguous[f] = float(r2 > AMBIGUOUS_R2)
            if self.ambiguous[f]:  # hedged: the data after it decide
                self.step[f] = 0.0
                P[f] += np.outer(d, d) * (mu * mu + 1.0 / J[f, h])
            else:  # Willsky and Jones: the state takes the step, the covariance its uncertainty
                self.step[f] = mu
                x[f] += d * mu
                P[f] += np.outer(d, d) / J[f, h]
                x[f] = clip(x[f])
            if on_found is not None:
                on_found(f)
            bank.clear(f)

    def found_step(self, f: int) -> tuple[np.ndarray, float, int, np.ndarray, bool]:
        """The step filter ``f`` found at the last update, before its hypotheses clear: its
        signature now, the correction it took, its onset, its projections kept (the ring) and
        whether it was ambiguous."""
        h = int(self.found_slot[f])
        return (self.bank.D[f, h, STEP].copy(), float(self.step[f]), int(self.bank.onset[f, h]),
                self.bank.rho[f, :, h, STEP].copy(), bool(self.ambiguous[f]))

    def walk(self, P: np.ndarray, Q_load: float) -> np.ndarray:
        """Each filter's random walk of the load torque for the next prediction, the filters
        whose variances of 1/T2 (and psi, 1/T1) fell below ``armed_below`` of P0 armed first."""
        variances = P[:, self._parameters, self._parameters]
        self.armed[np.all(variances < self._arming, axis=1)] = 1.0
        return np.where(self.armed != 0, self.settings.walk, Q_load)

    def through_prediction(self, sample: int, F: np.ndarray, x: np.ndarray) -> None:
        """The signatures through the prediction from ``sample`` with ``F`` ``(filters, s, s)``,
        and a new hypothesis of a step at ``sample + 1`` (its rival's direction from the
        predicted ``x``)."""
        s, bank = self.settings, self.bank
        bank.through_prediction(F)
        direction = np.zeros((bank.dims["filters"], 2, bank.dims["states"]))
        direction[:, STEP, ML] = 1.0
        direction[:, THETA] = self._model.theta_jump(x)
        slot = (sample + 1) % s.window
        bank.begin(slice(None), slot, direction, sample + 1)
        self.fitted[:, slot] = (self.seen >= s.fit_window) & (self.total / s.fit_window <= s.fit_max)

    def clear(self, filters) -> None:
        """Filter(s) ``filters``' hypotheses start again."""
        self.bank.clear(filters)

    def reset(self, filters) -> None:
        """Filter(s) back to their start (an announced reset): unarmed, no NIS kept."""
        self.clear(filters)
        for name in ("armed", "seen", "nis", "total"):
            self.arrays[name][filters] = 0.0


def leave_out_step(monitor, sample: int, window: int) -> None:
    """A filter found a load step at ``sample``: the innovation test (``monitor``, an
    :class:`~estimators.consistency.InnovationMonitor`) leaves out the samples from the oldest
    onset the step can have (``window`` samples before) to it. Between a step and its finding
    the innovations carry it, one-signed and large (the filter did not expect it); after it
    the model fits again, as after a detected change of T2."""
    monitor.exclude(-(sample + 1), sample - window, sample + 1)  # negative keys: the change test's are samples
