"""A measurement delay and a current loop found from the data: one estimator per candidate,
side by side, the likeliest one published.

``delay: auto`` and ``torque_lag: auto`` (:class:`~estimators.FilterConfig`'s ``delay`` and
``torque_lag``, :mod:`estimators.inputs`) leave to the data what a drive's logger and current
loop do to the torque the filters take. :class:`InputSearch` runs the estimator once per
candidate ``c = (d, Tq)`` -- the delays :data:`DELAYS` and the lags :data:`LAGS`, or the
declared value of either -- on the same samples, and scores each by the log-likelihood of its
innovations under its own model, weighted by its second layer (Eq. 11-13),

    L_c(k) = L_c(k-1) + sum_j w_j(k) (-1/2) (log(2 pi S_j(k)) + nu_j(k)^2 / S_j(k)).

A wrong delay or lag misfits every transient of the speed, so its ``L_c`` falls behind the
right one's at each of them. What the estimator publishes at sample ``k`` (its estimates,
columns, change detections, innovation test, band) is the leader's: the candidate with the
largest ``L_c``, which hands the lead on only when another's ``L_c`` exceeds its own by
:data:`LEAD` (so that the published estimates do not flicker between two candidates the data
cannot yet tell apart). A candidate whose filters diverge (a wrong delay may) is dropped and
the others go on.

At the end (:meth:`InputSearch.input_search`): the leader's delay, and the lag refined between the
grid's points by the parabola of ``L`` over ``log Tq`` through the best lag and its two
neighbours (at the leader's delay); and whether the data told the delays apart:
``delay_margin``, how far the best candidate of another delay is behind the leader (below
:data:`LEAD`: the delay is not determined). The refined lag carries no band: the curvature of
``L`` would give one as if the lag's mean over the sample were the drive's current loop, and on
the bench plant its error exceeds such a band (the findings' input-search table measures it).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .changes import REOPENED
from .errors import EstimatorConfigError
from .provenance import Constant, Constants
from .results import ESTIMATE_PARTS, Trajectory
from .side_by_side import CONSTANTS as SIDE_BY_SIDE, SideBySide

CONSTANTS = Constants(
    SIDE_BY_SIDE["LEAD"],  # the lead changes hands, and a delay counts as determined, only beyond it
    Constant("LAG_RATIO", math.sqrt(2.0), "1", "derived", "the lag grid's ratio: every lag in 0.5-8 ms is within "
             "19 % of a candidate (sqrt of the ratio), which moves T2 by well under 1 % on the bench (the lag "
             "undeclared moves it by 1-5 %); the parabola refines the reported value"),
)
LEAD = CONSTANTS.value("LEAD")
DELAYS = (0, 1, 2, 3)  # whole samples: a logger's, a fieldbus's or a speed computed a sample late
# 0, then 0.5 ms to 8 ms by the ratio sqrt 2: current loops of 20 Hz to 320 Hz bandwidth
LAGS = (0.0,) + tuple(0.5e-3 * CONSTANTS.value("LAG_RATIO") ** i for i in range(9))


class InputSearch(SideBySide):
    """The estimator ``make(delay, torque_lag)`` once per candidate of ``delays`` x ``lags``,
    stepped on the same samples; everything read of it is the leader's (the module docstring).

    ``make`` builds one candidate (an :class:`~estimators.MNEKF`, :class:`~estimators.NEKF`
    ...); ``delays`` and ``lags`` are the candidates' values, one value where that one is
    declared.
    """

    def __init__(self, make: Callable[[int, float], object], delays, lags, *, name: str):
        self.delays, self.lags = tuple(int(d) for d in delays), tuple(float(q) for q in lags)
        if not self.delays or not self.lags:
            raise EstimatorConfigError("delays, lags", "at least one candidate of each", (delays, lags))
        self.candidates = [(d, q) for d in self.delays for q in self.lags]
        self._make = make
        self.leader = 0
        self.name = name
        # a candidate whose filters diverge (a wrong delay may) is dropped and never leads
        super().__init__([make(d, q) for d, q in self.candidates])

    _OWN = ("estimators", "leader", "_make")

    @property
    def published(self):
        """The candidate estimator that leads."""
        return self.estimators[self.leader]

    chosen = published

    def _scored(self) -> None:
        """Hand the lead on after a sample (the module docstring)."""
        best = int(np.argmax(self.scores))
        if self.leader in self.diverged or self.scores[best] > self.scores[self.leader] + LEAD:
            self.leader = best

    def step(self, u: float, y: float):
        """One sample of every candidate; the leader's estimate."""
        estimates = self._each(lambda i: self.estimators[i].step(u, y))
        self._scored()
        return estimates[self.leader]

    def step_into(self, u: float, y: float, out: np.ndarray) -> None:
        self.chosen.write_row(self.step(u, y), out)

    def row_writer(self, out: np.ndarray):
        """A function ``(u, y)`` that steps every candidate and writes the leader's row into ``out``."""
        buffers = [np.zeros_like(out) for _ in self.estimators]
        writers = [e.row_writer(b) for e, b in zip(self.estimators, buffers)]

        def write(u: float, y: float) -> None:
            self._each(lambda i: writers[i](u, y))
            self._scored()
            out[:] = buffers[self.leader]

        return write

    def run(self, u, y) -> Trajectory:
        """Replay ``u``, ``y`` ``(N,)`` or ``(N, R)``: each run the online search sample by
        sample, on fresh candidates (the leader of a sample is known only then), its leader's
        estimate and change decision recorded at every sample; this estimator's own online
        state is left as it was."""
        u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
        if u.shape != y.shape or u.ndim not in (1, 2) or u.shape[0] < 1:
            raise EstimatorConfigError("u, y", "two arrays of the same shape (N,) or (N, R)", (u.shape, y.shape))
        single = u.ndim == 1
        u2, y2 = (u[:, None], y[:, None]) if single else (u, y)
        runs = [InputSearch(self._make, self.delays, self.lags, name=self.name)._replay(u2[:, r], y2[:, r])
                for r in range(u2.shape[1])]
        parts = {part: np.stack([getattr(t, part) for t in runs], axis=1) for part in ESTIMATE_PARTS}
        changes = None if runs[0].changes is None else np.stack([t.changes for t in runs], axis=1)
        if single:
            parts = {part: a[:, 0] for part, a in parts.items()}
            changes = None if changes is None else changes[:, 0]
        return Trajectory(**parts, changes=changes)

    def _replay(self, u: np.ndarray, y: np.ndarray) -> Trajectory:
        detecting = self.chosen.detects_changes
        estimates, decisions = [], np.zeros(len(y), dtype=int)
        for k in range(len(y)):
            seen = [(len(e.changes), len(e.reopenings)) if detecting else None for e in self.estimators]
            estimates.append(self.step(u[k], y[k]))
            if detecting:
                changes, reopenings = seen[self.leader]
                if len(self.chosen.changes) > changes:
                    decisions[k] = 1  # a detection (its look-back is not kept online: the flag is what is reported)
                elif len(self.chosen.reopenings) > reopenings:
                    decisions[k] = REOPENED
        parts = {part: np.stack([getattr(e, part) for e in estimates]) for part in ESTIMATE_PARTS}
        return Trajectory(**parts, changes=decisions if detecting else None)

    def input_search(self) -> dict:
        """What the data said: the ``delay`` and ``torque_lag`` (s) of the leader, the lag
        refined between the candidates (``torque_lag_refined``) where lags were searched, the
        candidates, ``delay_margin`` (None where one delay was tried) and the candidates that
        ``diverged`` (``[delay, lag]`` each)."""
        delay, lag = self.candidates[self.leader]
        out = {"delay": delay, "torque_lag": lag, "delays": list(self.delays), "torque_lags": list(self.lags),
               "delay_margin": None, "diverged": [list(self.candidates[i]) for i in self.diverged]}
        others = [s for (d, _), s in zip(self.candidates, self.scores) if d != delay]
        if others:
            out["delay_margin"] = float(self.scores[self.leader] - max(others))
        if len(self.lags) > 1:
            out["torque_lag_refined"] = self._refined_lag(delay)
        return out

    def _refined_lag(self, delay: int) -> float | None:
        """The lag at the vertex of the parabola of L over log Tq through the best positive lag
        and its neighbours (None where the best lag is 0, or L is not concave there); the best
        lag itself where it has no positive neighbour on both sides."""
        scores = np.array([s for (d, _), s in zip(self.candidates, self.scores) if d == delay])
        lags = np.array(self.lags)
        i = int(np.argmax(scores))
        if lags[i] == 0:
            return None
        if i == 0 or i == len(lags) - 1 or lags[i - 1] == 0:
            return float(lags[i])
        x = np.log(lags[i - 1:i + 2])
        a, b, _ = np.polyfit(x - x[1], scores[i - 1:i + 2], 2)
        return float(math.exp(x[1] - b / (2 * a))) if a < 0 else None
