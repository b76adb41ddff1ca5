"""Whether the data could tell a wrong shaft: the estimator on the given Tc, and copies of it
on a shaft softer and stiffer, side by side.

Identifying T2 alone, the filters take the shaft's ``Tc`` as given, and the data then fix the
resonance ``(1/T1 + 1/T2)/Tc``: a Tc off by a fraction ``e`` moves ``1/T2`` by about
``(1 + T2/T1) e``, far beyond the band the filters report, which holds for the Tc given. Brisk
speed changes and load steps make the shaft ring, and a wrong Tc then misfits every transient;
gentle ones leave it unseen, and a filter on a wrong shaft explains them as well as one on the
right shaft, with another T2.

:class:`ShaftCheck` steps the estimator ``make(Tc)`` on the given shaft and two copies on
``Tc (1 - tolerance)`` and ``Tc (1 + tolerance)`` on the same samples, and scores each as
:mod:`estimators.input_search` scores its candidates (:mod:`estimators.side_by_side`), by the
log-likelihood of its innovations under its own model, weighted by its second layer (Eq. 11-13),

    L_s(k) = L_s(k-1) + sum_j w_j(k) (-1/2) (log(2 pi S_j(k)) + nu_j(k)^2 / S_j(k)).

A copy whose ``L`` ends within :data:`~estimators.side_by_side.LEAD` of the given shaft's
(or ahead of it) is a shaft the data do not rule out (a likelihood ratio below 100); where its
T2 lies outside the given shaft's band, the band does not describe what the data say about
T2 (:meth:`ShaftCheck.shaft_check` gives the figures, ``cosim.run.trust`` the verdict).
Everything else read of the estimator (its estimates, columns, tests, bands) is the given
shaft's: the copies change nothing of what is published. A copy whose filters diverge is
dropped, and counts as ruled out.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .errors import EstimatorConfigError
from .provenance import Constant, Constants
from .side_by_side import LEAD, SideBySide

CONSTANTS = Constants(
    Constant("TOLERANCE", 0.25, "1", "derived", "from how well a drive's shaft is known without identifying it: "
             "a coupling's torsional stiffness from its datasheet, the load's inertia from drawings, each to some "
             "10-20 %, Tc their ratio; the misfits of the verdict study are 25-30 % (filter.Tc_tolerance)"),
)
TOLERANCE = CONSTANTS.value("TOLERANCE")


class ShaftCheck(SideBySide):
    """The estimator ``make(Tc)`` on the given shaft ``Tc`` (s), stepped with copies on
    ``Tc (1 -+ tolerance)``; everything read of it is the given shaft's (the module docstring).

    ``make`` builds one estimator on a shaft (an :class:`~estimators.MNEKF`, an
    :class:`~estimators.InputSearch` ...); ``tolerance`` is how far off the given Tc may be,
    relative, in ``(0, 1)``.
    """

    def __init__(self, make: Callable[[float], object], Tc: float, tolerance: float = TOLERANCE):
        if not 0 < tolerance < 1:
            raise EstimatorConfigError("Tc_tolerance", "a fraction in (0, 1)", tolerance)
        self.Tc, self.tolerance = float(Tc), float(tolerance)
        self.shafts = (self.Tc, self.Tc * (1 - self.tolerance), self.Tc * (1 + self.tolerance))
        self.T2 = np.full(len(self.shafts), np.nan)  # each one's fused T2 after the last sample
        super().__init__([make(Tc) for Tc in self.shafts])

    @property
    def published(self):
        """The estimator on the given shaft."""
        return self.estimators[0]

    given = published

    def _dropped(self, i: int) -> bool:
        return i != 0  # a copy that diverges is ruled out; the given shaft's error is the run's

    def _T2(self, T2: list) -> None:
        """Keep each stepped estimator's fused T2 (None: not stepped, it diverged)."""
        for i, value in enumerate(T2):
            if value is not None:
                self.T2[i] = value

    def step(self, u: float, y: float):
        """One sample of the given shaft's estimator and of the copies; the given shaft's estimate."""
        estimates = self._each(lambda i: self.estimators[i].step(u, y))
        self._T2([None if e is None else e.T2 for e in estimates])
        return estimates[0]

    def step_into(self, u: float, y: float, out: np.ndarray) -> None:
        self.given.write_row(self.step(u, y), out)

    def row_writer(self, out: np.ndarray):
        """A function ``(u, y)`` that steps the given shaft's estimator into ``out`` and the
        copies into buffers of their own."""
        buffers = [out] + [np.zeros_like(out) for _ in self.estimators[1:]]
        writers = [e.row_writer(b) for e, b in zip(self.estimators, buffers)]
        T2 = list(self.given.columns).index(f"{self.given.name}.T2")

        def write(u: float, y: float) -> None:
            def one(i: int) -> float:
                writers[i](u, y)
                return buffers[i][T2]

            self._T2(self._each(one))

        return write

    def shaft_check(self) -> dict:
        """What the data said of the shaft after the last sample: ``Tc`` (s) given, its
        ``tolerance``, and per copy (``Tc (1 - tolerance)``, a stiffer shaft, first) its ``Tc``, its fused ``T2`` (s; None where it
        diverged) and ``behind``, how far its log-likelihood ends behind the given shaft's
        (negative: ahead; ``inf`` where it diverged); ``ruled_out`` where that exceeds
        :data:`~estimators.side_by_side.LEAD`."""
        copies = []
        for i in (1, 2):
            behind = float(self.scores[0] - self.scores[i])
            copies.append({"Tc": self.shafts[i], "T2": None if i in self.diverged else float(self.T2[i]),
                           "behind": behind, "ruled_out": bool(behind > LEAD)})
        return {"Tc": self.Tc, "tolerance": self.tolerance, "lead": LEAD, "copies": copies}
