"""Whether a filter's innovations are those its model predicts: the innovation test.

When the model fits the drive (Eq. 1-3 with the filter's T1 and Tc, a held torque, the
measurement noise R), the innovation of the update (Eq. 10's measurement step)

    nu(k) = y(k) - w1(k|k-1),    S(k) = C P(k|k-1) C^T + R

is zero-mean white noise of variance S(k). A model that does not fit (a wrong Tc or T1, a
torque signal that is not the torque, a unit or a sign wrong) leaves a deterministic part in
nu that the filter cannot remove: the normalised innovations ``e = nu / sqrt(S)`` become
larger than one on average and run in the same sign over several samples. Two statistics
over the second half of a run (after the filters have converged; after a reset, the second
half of the span since the last one, as a reset restarts the convergence) say so:

- **windowed NIS**: over each window of ``W`` samples, ``sum e^2`` is chi-squared with
  ``W`` degrees of freedom when the model fits; its mean ``NIS_w = sum e^2 / W`` is
  compared with the upper ``1 - alpha / J`` quantile of ``chi2(W) / W`` for ``J`` windows
  (Bonferroni: ``alpha`` is the chance that any window of a fitting run exceeds it);
- **lag-one correlation** ``rho = sum e(k) e(k-1) / sum e(k)^2`` over the same ``N``
  samples, about ``N(0, 1/N)`` for white innovations; compared with ``z(1 - alpha) / sqrt(N)``.

Both tests are one-sided. Filters set for robustness (the defaults: a process noise on the
shaft torque that the plant does not have) predict innovations a little larger than they
are and slightly negatively correlated (NIS below 1, rho below 0); that is caution, not
misfit. A wrong shaft leaves a deterministic part at every transient:
windows of NIS well above 1 and a positive rho (the documentation's "Identifying your drive"
has the tables).

Everything here works on streams: :class:`InnovationMonitor` keeps the sums of finished
windows, a few numbers per window, so an hour's run costs kilobytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from .layout import allocate
from .provenance import Constant, Constants

CONSTANTS = Constants(
    Constant("ALPHA", 1e-3, "1", "derived", "from the chance asked of each test that a run whose model is the "
             "filters' own fails it (a choice; how often runs whose model is right are refused is measured in "
             "the docs)"),
    Constant("WINDOW", 1.0, "s", "tuned", "with the first design on tests/test_innovation_test.py's drives: long "
             "enough for a chi-squared bound near its mean, short enough to localise"),
    Constant("MAX_WINDOW_SAMPLES", 100_000, "samples", "derived", "from memory: a window's buffers are allocated "
             "at once, 1.6 MB a filter at most"),
)
ALPHA = CONSTANTS.value("ALPHA")  # the chance that a fitting run fails the test (each of the two)
WINDOW = CONSTANTS.value("WINDOW")  # s


def chi2_mean_quantile(p: float, dof: int) -> float:
    """The ``p`` quantile of ``chi2(dof) / dof`` by Wilson and Hilferty's cube-root
    approximation: for dof >= 50 and p from 0.999 to 1 - 1e-7 it lies above the exact
    quantile by at most 0.5 % (0.1 % at 200 degrees of freedom), a bound a little on the safe
    side, without importing scipy.stats into the estimators."""
    z = NormalDist().inv_cdf(p)
    a = 2.0 / (9.0 * dof)
    return (1.0 - a + z * np.sqrt(a)) ** 3


@dataclass(frozen=True)
class InnovationTest:
    """The figures of the test for each of ``n`` members, over the second half of a run.

    ``nis_worst`` the largest windowed mean NIS, ``nis_bound`` its limit; ``nis_mean`` the
    mean NIS of the span; ``correlation`` the lag-one correlation, ``correlation_bound`` its
    limit; ``windows`` and ``samples`` the span tested; ``consistent`` per member: both below
    their limits.
    """

    nis_worst: np.ndarray
    nis_mean: np.ndarray
    nis_bound: float
    correlation: np.ndarray
    correlation_bound: float
    windows: int
    samples: int
    window_s: float

    @property
    def consistent(self) -> np.ndarray:
        return (self.nis_worst <= self.nis_bound) & (self.correlation <= self.correlation_bound)

    def figures(self, member: int) -> dict:
        """One member's figures, for ``run.json``."""
        return {"consistent": bool(self.consistent[member]), "nis_worst_window": float(self.nis_worst[member]),
                "nis_bound": float(self.nis_bound), "nis_mean": float(self.nis_mean[member]),
                "lag1_correlation": float(self.correlation[member]),
                "correlation_bound": float(self.correlation_bound), "windows": self.windows,
                "window_s": self.window_s, "samples": self.samples}


class InnovationMonitor:
    """Collects ``(nu, S)`` of ``n`` filters sample by sample, in windows of ``window``
    samples; :meth:`result` tests the second half of the finished windows since the last
    restart (``restarts``: the samples of the scheduled resets; :meth:`restart` for one made
    online), leaving out the windows that overlap a span :meth:`exclude` names (a detected
    change of the load: the filters corrected, not restarted, fit before and after it)."""

    def __init__(self, n: int, window: int, Ts: float, restarts=()):
        self.n, self.window, self.Ts = n, int(window), Ts
        self.restarts = sorted(int(k) for k in restarts)
        self.samples = 0
        arrays = allocate("mnekf_window", {"window": self.window, "members": n})  # the kernel's mnekf_window
        self._nu, self._S = arrays["nu"], arrays["S"]
        self._filled = 0
        self._previous = np.zeros(n)  # the last normalised innovation of the window before
        self._sums: list[np.ndarray] = []  # per finished window: sum e^2, sum e(k) e(k-1)
        self.excluded: dict[int, tuple[int, int]] = {}  # key -> samples [first, last) left out

    def add(self, innovation, S) -> None:
        """One sample's innovations and their variances (one value per filter)."""
        self._nu[self._filled] = innovation
        self._S[self._filled] = S
        self._filled += 1
        self.samples += 1
        if self._filled == self.window:
            self._close_window()

    @property
    def window_buffers(self) -> tuple[np.ndarray, np.ndarray]:
        """The current window's innovations and variances, ``(window, n)`` each, for a
        writer that fills them in place a row a sample (the native kernel's online step,
        ``mnekf_window``), starting at row :attr:`rows_filled`, instead of :meth:`add`. It
        reports with :meth:`written`: at every full window, before its rows are written
        again, and before :meth:`restart` or :meth:`result`."""
        return self._nu, self._S

    @property
    def rows_filled(self) -> int:
        """Rows of the current window filled so far."""
        return self._filled

    def written(self, samples: int) -> None:
        """The writer of :attr:`window_buffers` has filled the rows of every sample up to
        ``samples`` (counted since the start, as :attr:`samples`); a full window is closed."""
        filled = self._filled + samples - self.samples
        if not 0 <= filled <= self.window:
            raise ValueError(f"{samples} samples written: the window of {self.window} has {self._filled} rows "
                             f"of {self.samples} samples filled")
        self._filled, self.samples = filled, samples
        if filled == self.window:
            self._close_window()

    def restart(self) -> None:
        """The filters were reset before the next sample: test only what follows."""
        self.restarts.append(self.samples)

    def exclude(self, key: int, first: int, last: int) -> None:
        """Leave the samples ``first .. last - 1`` out of the test (``key`` names the span for
        :meth:`include`)."""
        self.excluded[key] = (int(first), int(last))

    def include(self, key: int) -> None:
        """The span ``key`` was no change after all (a misfit): test across it."""
        self.excluded.pop(key, None)

    def _close_window(self) -> None:
        e = self._nu / np.sqrt(self._S)
        lagged = np.vstack([self._previous[None, :], e[:-1]]) if self._sums else e[:-1]
        current = e if self._sums else e[1:]
        self._sums.append(np.stack([(e * e).sum(axis=0), (current * lagged).sum(axis=0)]))
        self._previous = e[-1].copy()
        self._filled = 0

    def result(self) -> InnovationTest | None:
        """The test over the second half of the finished windows since the last restart;
        ``None`` before two such windows."""
        last = max((k for k in self.restarts if k < self.samples), default=0)
        first = -(-last // self.window)  # the first window that starts at or after it (ceil)
        since = range(first, len(self._sums))
        if len(since) < 2:
            return None
        W = self.window
        kept = [j for j in since[len(since) // 2:]
                if not any(a < (j + 1) * W and j * W < b for a, b in self.excluded.values())]
        if not kept:
            return None
        tested = np.array([self._sums[j] for j in kept])  # (J, 2, n)
        J = tested.shape[0]
        squares = tested[:, 0, :]
        samples = J * W
        nis = squares / W
        return InnovationTest(
            nis_worst=nis.max(axis=0),
            nis_mean=squares.sum(axis=0) / samples,
            nis_bound=chi2_mean_quantile(1.0 - ALPHA / J, W),
            correlation=tested[:, 1, :].sum(axis=0) / squares.sum(axis=0),
            correlation_bound=NormalDist().inv_cdf(1.0 - ALPHA) / np.sqrt(samples),
            windows=J,
            samples=samples,
            window_s=W * self.Ts,
        )


MAX_WINDOW_SAMPLES = int(CONSTANTS.value("MAX_WINDOW_SAMPLES"))


def monitor_for(n: int, Ts: float, restarts=()) -> InnovationMonitor:
    """A monitor with windows of :data:`WINDOW` seconds (at least 50 samples, at most
    :data:`MAX_WINDOW_SAMPLES`: a sample time of microseconds would otherwise ask for
    windows no memory holds)."""
    return InnovationMonitor(n, int(max(50, round(min(WINDOW / Ts, MAX_WINDOW_SAMPLES)))), Ts, restarts)
