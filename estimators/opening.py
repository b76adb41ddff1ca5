"""The random walk of 1/T2, opened while the filters converge.

A filter that identifies the shaft (Tc) or the motor (T1) besides T2 tells them apart only
over several transients. With the walk of ``Q`` alone (1e-7 (1/s)^2 a sample for 1/T2, small
so that the band at the end of a run is calibrated) its covariance of 1/T2 closes after the
first few transients, and an error of a few percent left there decays over seconds. The
opening widens that walk while the member is young::

    Q_k = D_k Q D_k,   D_k = diag(1, ..., sqrt(g_k), ..., 1)    (sqrt(g_k) at 1/T2)

    g_k = factor                                    while a_k < N
    g_k = factor - (factor - 1) (a_k - N) / N       for N <= a_k < 2 N
    g_k = 1                                         after,

where the member's age ``a_k`` is -1 until the first prediction whose posterior variance of
1/T2 lies below ``informed`` times its P0 (the data have begun to determine T2: a drive that
waits at rest before it moves loses none of the opening), 0 there, and one more at every
prediction after; ``N = ceil(seconds / Ts)``. A reset (a member back to its initial parameters
and P0) starts the age again. With ``factor = 10`` the walk is the 1e-6 of 1/T2 the filters had
before the band was calibrated for ``seconds`` of data, then narrows back to Q over as long
again, so that the first convergence is that walk's and a run longer than ``2 seconds`` plus the
covariance's relaxation reports the band Q gives. ``D Q D`` keeps ``Q`` positive semidefinite
whatever its off-diagonal entries; with the diagonal Q of the defaults it scales 1/T2's
variance by ``g``. The walks of psi and 1/T1 stay Q's.

The band is not this walk's. Were T2 to walk as the opened Q says, P would be its error's
covariance; but the walk is opened to converge, not because T2 moves faster while a member is
young, so the band is the covariance of the same estimate's errors under Q's walk: the filter's
gains ``K`` applied to that model, ``B = P - E`` with the opening's part of P::

    prediction:  E <- F E F^T + (D Q D - Q)
    update:      E <- (I - K C) E (I - K C)^T              (the K R K^T of both cancel)

zero at the start and after a reset. What the change and load-step tests add to P they add to
the band too (E is left as it is). Once the walk is Q's again ``E`` decays with the filter's own
error dynamics, and the band becomes P. Every reported standard deviation (the record's
``P_diag``, the members' T2, Tc and T1 std) is the band's; the filters' own decisions (the tests'
arming, a member converged) use P.

Default where T1 or Tc is identified (:class:`~estimators.config.FilterConfig`
``opening="default"``); with T2 alone the walk of Q converges as fast as 1e-6 did (the
identification table's first convergence cell for cell) and the opening would only widen the
band of short runs. The numpy reference is :func:`advance_age`, :func:`walk_scale` and
:func:`opened_Q`, :func:`excess_update` and :func:`excess_predict`; the kernel's ``open_walk``,
``predict_n`` and ``excess_*_n`` do the same arithmetic in the same order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import EstimatorConfigError
from .provenance import Constant, Constants
from .two_mass_model import INV_T2, W1

CONSTANTS = Constants(
    Constant("opening_factor", 10.0, "1", "derived", "the walk of 1/T2 before the band calibration (1e-6 a sample, "
             "ten times the 1e-7 of Q): the first convergence the opening must match"),
    Constant("opening_seconds", 2.0, "s", "checked", "chosen on the bench's joint runs and the independent "
             "simulator's recordings with the noise seeds 5-8 (tests/findings/identification.py --opening-search: the "
             "shortest opening that leaves no run's first convergence worse than the walk at 1e-6 did), checked on "
             "the seeds 9-12 (--opening-check) and the band calibration study (docs)"),
    Constant("opening_informed", 0.5, "1", "derived", "half of P0: the data have begun to determine 1/T2 (at rest "
             "its variance only grows)"),
)


@dataclass(frozen=True)
class WalkOpening:
    """1/T2's random walk widened by ``factor`` for the first ``seconds`` after the data first
    informed it (its variance below ``informed`` of P0), then narrowed linearly back to ``Q``'s
    over as long again; see the module docstring. Validated on construction."""

    factor: float = CONSTANTS.value("opening_factor")
    seconds: float = CONSTANTS.value("opening_seconds")
    informed: float = CONSTANTS.value("opening_informed")

    def __post_init__(self):
        factor, seconds, informed = (_number(f"opening.{name}", getattr(self, name))
                                     for name in ("factor", "seconds", "informed"))
        if factor <= 1:  # 1 would be the walk of Q: say opening None
            raise EstimatorConfigError("opening.factor", "a factor > 1 on the walk of 1/T2 (none: no opening)",
                                       self.factor)
        if seconds <= 0:
            raise EstimatorConfigError("opening.seconds", "a time > 0 (s)", self.seconds)
        if not 0 < informed < 1:
            raise EstimatorConfigError("opening.informed", "a fraction of P0 in (0, 1)", self.informed)
        for name, value in (("factor", factor), ("seconds", seconds), ("informed", informed)):
            object.__setattr__(self, name, value)

    def samples(self, Ts: float) -> int:
        """``N``: the samples the walk is held open, and then narrows back to Q over."""
        return max(1, int(math.ceil(self.seconds / Ts - 1e-9)))


def _number(name: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise EstimatorConfigError(name, "a finite number", value) from None
    if isinstance(value, bool) or not math.isfinite(number):
        raise EstimatorConfigError(name, "a finite number", value)
    return number


def walk_scale(opening: WalkOpening, samples: int, age: np.ndarray) -> np.ndarray:
    """``g`` of each member from its age (the module docstring), ``(n,)``."""
    factor = opening.factor
    ramp = factor - (factor - 1.0) * (age - samples) / samples
    return np.where(age < samples, factor, np.where(age < 2 * samples, ramp, 1.0))


def advance_age(opening: WalkOpening, age: np.ndarray, P_theta: np.ndarray, P0_theta: float) -> None:
    """Before a prediction: start the age of the members whose posterior variance of 1/T2
    ``P_theta`` ``(n,)`` first fell below ``informed`` of ``P0_theta`` (in place)."""
    age[(age < 0) & (P_theta < opening.informed * P0_theta)] = 0.0


def opened_Q(Q: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``D Q D`` for each member, ``(n, s, s)``, from ``Q`` ``(n, s, s)`` and ``g`` ``(n,)``: 1/T2's
    row and column times ``sqrt(g)``, each entry multiplied by its row's factor, then by its
    column's (the kernel's order)."""
    s = np.ones(Q.shape[:2])
    s[:, INV_T2] = np.sqrt(scale)
    return Q * s[:, :, None] * s[:, None, :]


def excess_update(E: np.ndarray, K: np.ndarray) -> np.ndarray:
    """``(I - K C) E (I - K C)^T`` for each member, symmetrised, as :meth:`FilterBank.update`
    forms the Joseph update without its products by 0 and 1 (here with R = 0)."""
    A = E - K[:, :, None] * E[:, W1, None, :]
    E = A - A[:, :, W1, None] * K[:, None, :]
    E = E + E.transpose(0, 2, 1)
    E *= 0.5
    return E


def excess_predict(E: np.ndarray, F: np.ndarray, Q: np.ndarray, opened: np.ndarray) -> np.ndarray:
    """``F E F^T`` symmetrised, plus ``D Q D - Q`` (``opened`` the first), for each member."""
    E = F @ E @ F.transpose(0, 2, 1)
    E += E.transpose(0, 2, 1)
    E *= 0.5
    E += opened - Q
    return E
