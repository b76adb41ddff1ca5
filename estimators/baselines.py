"""Two multiple-model estimators of the literature, with the MNEKF's interface.

Both use the same first layer as the MNEKF (a bank of NEKFs differing in their initial
``1/T2``) and differ in the second layer, so a study can put them side by side.

MMAE (multiple-model adaptive estimation, Magill 1965)
    Assumes that one of the members is the true model and that its innovations are
    Gaussian with the variance ``S_n`` the filter computes. The weights are the
    posterior probabilities of the members::

        log w_n(k) = log w_n(k-1) + log N(nu_n(k); 0, S_n(k)) - log sum_i (...)

    computed in the log domain (no underflow). A floor ``w_min`` is applied after each
    normalisation, and the floored weights are fed back, so that no member's weight
    collapses to zero for good: a member that becomes right later (after a change of
    T2) can win again.

IMM (interacting multiple models, Blom and Bar-Shalom 1988)
    Assumes that the system jumps between the members' models as a Markov chain with
    the transition matrix ``Pi`` (``Pi[i, j]`` = probability of moving from model i to
    model j in one sample). Each cycle mixes the members' estimates with the mixing
    probabilities ``mu_i|j = Pi[i, j] mu_i / c_j`` before the prediction, then weights
    them by their innovation likelihoods: ``mu_j ∝ N(nu_j; 0, S_j) c_j``. Here the
    members share one model and differ only in their state, so mixing pulls their
    estimates of T2 towards each other; the diagonal of ``Pi`` sets how much diversity
    the bank keeps.
"""

from __future__ import annotations

import numpy as np

from .base import MultipleModelEstimator, Reset, RunState
from .changes import ChangeDetection
from .config import FilterConfig
from .errors import EstimatorConfigError


def _log_likelihood(innovation: np.ndarray, variance: np.ndarray) -> np.ndarray:
    return -0.5 * (np.log(2.0 * np.pi * variance) + innovation**2 / variance)


class MMAE(MultipleModelEstimator):
    """Likelihood-weighted bank; ``weight_floor`` is the least weight of a member. The other
    arguments (``resets``, ``changes`` ...) are those of :class:`MultipleModelEstimator`."""

    kind = "MMAE"

    def __init__(
        self,
        config: FilterConfig,
        initial_T2,
        *,
        weight_floor: float = 1e-3,
        resets: tuple[Reset, ...] = (),
        name: str = "MMAE",
        backend: str = "auto",
        initial_Tc=None,
        changes: ChangeDetection | None = None,
    ):
        n = np.size(initial_T2)
        try:
            floor = float(weight_floor)
        except (TypeError, ValueError):
            raise EstimatorConfigError("weight_floor", "a number in [0, 1/n)", weight_floor) from None
        if not (0 <= floor < 1.0 / max(n, 1)):
            raise EstimatorConfigError("weight_floor", f"a number in [0, 1/n) = [0, {1 / max(n, 1):g})", weight_floor)
        self.weight_floor = floor
        super().__init__(config, initial_T2, name=name, resets=resets, backend=backend, initial_Tc=initial_Tc,
                         changes=changes)

    def _initial_scores(self, runs: int) -> np.ndarray:
        return np.full((runs, self.n), -np.log(self.n))

    def _weigh(self, state: RunState, y: np.ndarray) -> np.ndarray:
        bank = state.bank
        shape = (state.runs, self.n)
        log_w = state.scores + _log_likelihood(bank.innovation, bank.innovation_variance).reshape(shape)
        log_w -= log_w.max(axis=1, keepdims=True)
        w = np.exp(log_w)
        w /= w.sum(axis=1, keepdims=True)
        w = np.maximum(w, self.weight_floor)
        w /= w.sum(axis=1, keepdims=True)
        state.scores = np.log(w)
        return w


class IMM(MultipleModelEstimator):
    """Interacting multiple models with the Markov transition matrix ``transition``.

    ``transition`` is ``(n, n)`` with rows summing to 1, or a number ``p``: stay with
    probability ``p``, move to each other member with ``(1 - p)/(n - 1)``. The other
    arguments (``resets``, ``changes`` ...) are those of :class:`MultipleModelEstimator`;
    with change detection, the signatures follow each member's own filter and leave the
    mixing out (the members, mixed towards each other, are corrected alike).
    """

    kind = "IMM"

    def __init__(
        self,
        config: FilterConfig,
        initial_T2,
        *,
        transition=0.98,
        resets: tuple[Reset, ...] = (),
        name: str = "IMM",
        backend: str = "auto",
        initial_Tc=None,
        changes: ChangeDetection | None = None,
    ):
        n = int(np.size(initial_T2))
        self.transition = _transition_matrix(transition, n)
        super().__init__(config, initial_T2, name=name, resets=resets, backend=backend, initial_Tc=initial_Tc,
                         changes=changes)

    def _initial_scores(self, runs: int) -> np.ndarray:
        return np.full((runs, self.n), 1.0 / self.n)

    def _weigh(self, state: RunState, y: np.ndarray) -> np.ndarray:
        bank = state.bank
        shape = (state.runs, self.n)
        predicted = state.scores @ self.transition  # c_j = sum_i Pi[i, j] mu_i
        log_mu = np.log(np.maximum(predicted, 1e-300)) + _log_likelihood(
            bank.innovation, bank.innovation_variance
        ).reshape(shape)
        log_mu -= log_mu.max(axis=1, keepdims=True)
        mu = np.exp(log_mu)
        mu /= mu.sum(axis=1, keepdims=True)
        state.scores = mu
        return mu

    def _before_predict(self, state: RunState, weights: np.ndarray) -> None:
        bank, runs, n = state.bank, state.runs, self.n
        c = weights @ self.transition  # (runs, n)
        mixing = self.transition[None, :, :] * weights[:, :, None] / np.maximum(c[:, None, :], 1e-300)
        x = bank.x.reshape(runs, n, -1)
        P = bank.P.reshape(runs, n, x.shape[-1], x.shape[-1])
        mixed_x = np.einsum("rij,rik->rjk", mixing, x)
        spread = x[:, :, None, :] - mixed_x[:, None, :, :]  # (runs, i, j, 5)
        mixed_P = np.einsum("rij,rikl->rjkl", mixing, P) + np.einsum(
            "rij,rijk,rijl->rjkl", mixing, spread, spread
        )
        bank.x = mixed_x.reshape(runs * n, -1)
        bank.P = mixed_P.reshape(runs * n, x.shape[-1], x.shape[-1])


def _transition_matrix(value, n: int) -> np.ndarray:
    expected = f"a probability of staying in (0, 1] or a {n}x{n} matrix of probabilities with rows summing to 1"
    if np.ndim(value) == 0:
        try:
            stay = float(value)
        except (TypeError, ValueError):
            raise EstimatorConfigError("transition", expected, value) from None
        if not (0 < stay <= 1):
            raise EstimatorConfigError("transition", expected, value)
        if n == 1:
            return np.ones((1, 1))
        matrix = np.full((n, n), (1.0 - stay) / (n - 1))
        np.fill_diagonal(matrix, stay)
        return matrix
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise EstimatorConfigError("transition", expected, value) from None
    if matrix.shape != (n, n) or not np.all(np.isfinite(matrix)) or np.any(matrix < 0):
        raise EstimatorConfigError("transition", expected, value)
    if not np.allclose(matrix.sum(axis=1), 1.0, rtol=0, atol=1e-9):
        raise EstimatorConfigError("transition", expected, value)
    return matrix
