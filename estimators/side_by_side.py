"""Estimators stepped side by side on the same samples, each scored by how likely its
innovations are under its own model, one of them published.

Both the search for the torque the filters take (:mod:`estimators.input_search`) and the
shaft check (:mod:`estimators.shaft_check`) ask the data to choose between estimators that
differ in one assumption. Each estimator ``s`` is scored by the log-likelihood of its
innovations, weighted by its second layer (Eq. 11-13),

    L_s(k) = L_s(k-1) + sum_j w_j(k) (-1/2) (log(2 pi S_j(k)) + nu_j(k)^2 / S_j(k)),

and a lead of :data:`LEAD` decides between two of them.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .errors import FilterDivergedError
from .provenance import Constant, Constants

CONSTANTS = Constants(
    Constant("LEAD", math.log(100.0), "1", "derived", "a likelihood ratio of 100, decisive evidence on Jeffreys' "
             "scale: the data tell two estimators apart only beyond it"),
)
LEAD = CONSTANTS.value("LEAD")


class SideBySide:
    """``estimators`` stepped on the same samples, ``scores`` their log-likelihoods so far
    (``-inf`` for one whose filters diverged: no longer stepped); what is read of it
    (its columns, config, tests, bands) is :attr:`published`'s."""

    # never delegated to the published estimator: read before it is set, one raises
    # AttributeError instead of recursing through __getattr__
    _OWN = ("estimators",)

    def __init__(self, estimators: list):
        self.estimators = estimators
        self.scores = np.zeros(len(estimators))
        self.diverged: list[int] = []

    @property
    def published(self):
        """The estimator whose estimates are published."""
        raise NotImplementedError

    def __getattr__(self, attribute: str):
        if attribute in self._OWN:
            raise AttributeError(attribute)
        return getattr(self.published, attribute)

    def _dropped(self, i: int) -> bool:
        """Whether the others go on without estimator ``i``, whose filters diverged (else its
        error is raised): while any is left."""
        return len(self.diverged) < len(self.estimators)

    def _each(self, step: Callable[[int], object]) -> list:
        """``step(i)`` for every estimator still stepped, then each one's score; one whose
        filters diverge is dropped where :meth:`_dropped` allows."""
        out = [None] * len(self.estimators)
        for i in range(len(self.estimators)):
            if i in self.diverged:
                continue
            try:
                out[i] = step(i)
            except FilterDivergedError:
                self.diverged.append(i)
                self.scores[i] = -np.inf
                if not self._dropped(i):
                    raise
        for i, estimator in enumerate(self.estimators):
            if i not in self.diverged:
                self.scores[i] += estimator.sample_log_likelihood()
        return out

    def reset(self, filters) -> None:
        for estimator in self.estimators:
            estimator.reset(filters)

    def close(self) -> None:
        for estimator in self.estimators:
            estimator.close()
