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

- **windowed NIS**: over the ``m`` samples a window of ``W`` keeps, ``sum e^2`` is
  chi-squared with ``m`` degrees of freedom when the model fits; its mean
  ``NIS_w = sum e^2 / m`` is compared with the upper ``1 - alpha / J`` quantile of
  ``chi2(m) / m`` for ``J`` windows (Bonferroni: ``alpha`` is the chance that any window of a
  fitting run exceeds it);
- **lag-one correlation** ``rho = sum e(k) e(k-1) / sum e(k)^2`` over the same samples, the
  products over the ``N`` pairs of consecutive samples kept, about ``N(0, 1/N)`` for white
  innovations; compared with ``z(1 - alpha) / sqrt(N)``.

A window keeps its samples outside the spans the estimator names (a load step found, a change
of the load corrected: their innovations carry what the filters did not yet know); one left
with fewer than :data:`MIN_SAMPLES` is not tested.

Both tests are one-sided. Filters set for robustness (the defaults: a process noise on the
shaft torque that the plant does not have) predict innovations a little larger than they
are and slightly negatively correlated (NIS below 1, rho below 0); that is caution, not
misfit. A wrong shaft leaves a deterministic part at every transient:
windows of NIS well above 1 and a positive rho (the documentation's "Identifying your drive"
has the tables).

Everything here works on streams: :class:`InnovationMonitor` keeps the normalised innovations
of the windows a span can still reach, and the sums of the older ones, a few numbers per
window, so an hour's run costs kilobytes.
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
    Constant("MIN_SAMPLES", 50, "samples", "derived", "from the windowed bound: chi2_mean_quantile's cube-root "
             "approximation lies within 0.5 % above the exact quantile from 50 degrees of freedom on"),
)
ALPHA = CONSTANTS.value("ALPHA")  # the chance that a fitting run fails the test (each of the two)
WINDOW = CONSTANTS.value("WINDOW")  # s
MIN_SAMPLES = int(CONSTANTS.value("MIN_SAMPLES"))  # a window with fewer left in is not tested


def chi2_mean_quantile(p: float, dof):
    """The ``p`` quantile of ``chi2(dof) / dof`` by Wilson and Hilferty's cube-root
    approximation: for dof >= 50 and p from 0.999 to 1 - 1e-7 it lies above the exact
    quantile by at most 0.5 % (0.1 % at 200 degrees of freedom), a bound a little on the safe
    side, without importing scipy.stats into the estimators. ``dof`` may be an array."""
    z = NormalDist().inv_cdf(p)
    a = 2.0 / (9.0 * dof)
    return (1.0 - a + z * np.sqrt(a)) ** 3


@dataclass(frozen=True)
class InnovationTest:
    """The figures of the test for each of ``n`` members, over the second half of a run.

    ``nis_worst`` the windowed mean NIS nearest its limit (the largest ratio of the two), and
    ``nis_bound`` that window's limit, per member (a window's limit depends on the samples it
    kept); ``nis_mean`` the mean NIS of the samples tested; ``correlation`` the lag-one
    correlation, ``correlation_bound`` its limit; ``windows`` and ``samples`` what was tested;
    ``consistent`` per member: both below their limits.
    """

    nis_worst: np.ndarray
    nis_mean: np.ndarray
    nis_bound: np.ndarray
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
                "nis_bound": float(self.nis_bound[member]), "nis_mean": float(self.nis_mean[member]),
                "lag1_correlation": float(self.correlation[member]),
                "correlation_bound": float(self.correlation_bound), "windows": self.windows,
                "window_s": self.window_s, "samples": self.samples}


class InnovationMonitor:
    """Collects ``(nu, S)`` of ``n`` filters sample by sample, in windows of ``window``
    samples; :meth:`result` tests the second half of the finished windows since the last
    restart (``restarts``: the samples of the scheduled resets; :meth:`restart` for one made
    online), leaving out, sample by sample, the spans :meth:`exclude` names (a detected change
    of the load or a load step found: the filters corrected, not restarted, fit before and
    after it). A window keeps what is left of it; one left with fewer than
    :data:`MIN_SAMPLES` samples is not tested.

    A span is named when it is found, up to ``reach`` samples after its first sample (a load
    step's oldest onset, a chain of changes found to be a misfit and tested again), so a
    window's normalised innovations ``e`` are kept until ``reach`` samples have passed its end;
    then only its sums are: ``sum e^2`` and ``sum e(k) e(k-1)`` over the samples (and pairs of
    samples) left in, and how many, a few numbers a window, so an hour's run costs kilobytes.
    """

    def __init__(self, n: int, window: int, Ts: float, restarts=(), reach: int = 0):
        self.n, self.window, self.Ts, self.reach = n, int(window), Ts, int(reach)
        self.restarts = sorted(int(k) for k in restarts)
        self.samples = 0
        arrays = allocate("mnekf_window", {"window": self.window, "members": n})  # the kernel's mnekf_window
        self._nu, self._S = arrays["nu"], arrays["S"]
        self._filled = 0
        self._recent: list[np.ndarray] = []  # the finished windows still within reach: e, (window, n) each
        self._rows = _WindowRows(n)  # the windows before them: their sums
        self._tail = (np.zeros(n), False)  # the last sample summed: e, and whether it was left in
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
        self._recent.append(self._nu / np.sqrt(self._S))
        self._filled = 0
        W = self.window
        while self._recent and (len(self._rows) + 1) * W + self.reach <= self.samples:
            row, self._tail = self._sums(len(self._rows), self._recent.pop(0), self._tail)
            self._rows.append(row)
        summed = len(self._rows) * W  # no span found from here on can reach before it
        self.excluded = {key: (a, b) for key, (a, b) in self.excluded.items() if b > summed}

    def _sums(self, j: int, e: np.ndarray, tail: tuple[np.ndarray, bool]) -> tuple[np.ndarray, tuple]:
        """Window ``j``'s row ``[sum e^2 (n), sum e(k) e(k-1) (n), samples, pairs]`` over the
        samples left in, and the new tail (its last sample); ``tail`` is the one before it."""
        W = self.window
        kept = np.ones(W, dtype=bool)
        for a, b in self.excluded.values():
            kept[max(a - j * W, 0):max(min(b - j * W, W), 0)] = False
        before = np.vstack([tail[0][None, :], e[:-1]])
        paired = kept & np.concatenate([[tail[1] and j > 0], kept[:-1]])
        row = np.concatenate([(e[kept] ** 2).sum(axis=0), (e[paired] * before[paired]).sum(axis=0),
                              [kept.sum(), paired.sum()]])
        return row, (e[-1].copy(), bool(kept[-1]))

    def _windows(self, first: int) -> np.ndarray:
        """The rows of the finished windows from ``first`` on, ``(windows, 2 n + 2)``: those out
        of reach as summed, the recent ones with the spans known now."""
        rows, tail = [self._rows.since(first)], self._tail
        for j, e in enumerate(self._recent, start=len(self._rows)):
            row, tail = self._sums(j, e, tail)
            if j >= first:
                rows.append(row[None, :])
        return np.concatenate(rows)

    def _tested(self) -> tuple[np.ndarray, int]:
        """The rows of the second half of the windows since the last restart that kept at
        least :data:`MIN_SAMPLES` samples, and how many windows that half had."""
        last = max((k for k in self.restarts if k < self.samples), default=0)
        first = -(-last // self.window)  # the first window that starts at or after it (ceil)
        windows = self._windows(first) if first < len(self._rows) + len(self._recent) else np.empty((0, 2 * self.n + 2))
        half = windows[len(windows) // 2:] if len(windows) >= 2 else windows[:0]
        return half[half[:, -2] >= MIN_SAMPLES], len(half)

    def untested(self) -> str | None:
        """Why :meth:`result` is None, in a phrase, or None where it is not."""
        tested, half = self._tested()
        if len(tested):
            return None
        if not half:
            return (f"fewer than two {self.window * self.Ts:g} s windows since the start or the last reset, so the "
                    "model could not be tested")
        return (f"every {self.window * self.Ts:g} s window of the second half of the run since the start or the "
                "last reset lies in spans the changes or load steps found leave out of the test, so the model "
                "could not be tested")

    def result(self) -> InnovationTest | None:
        """The test over the second half of the finished windows since the last restart;
        ``None`` before two such windows, or where none of that half kept enough samples."""
        tested, _ = self._tested()
        if not len(tested):
            return None
        n = self.n
        squares, products, kept, pairs = tested[:, :n], tested[:, n:2 * n], tested[:, -2], tested[:, -1]
        J = len(tested)
        nis = squares / kept[:, None]
        bounds = chi2_mean_quantile(1.0 - ALPHA / J, kept)  # each window's, with the samples it kept
        worst = np.argmax(nis / bounds[:, None], axis=0)  # per member: the window nearest its limit
        members = np.arange(n)
        return InnovationTest(
            nis_worst=nis[worst, members],
            nis_mean=squares.sum(axis=0) / kept.sum(),
            nis_bound=bounds[worst],
            correlation=products.sum(axis=0) / squares.sum(axis=0),
            correlation_bound=NormalDist().inv_cdf(1.0 - ALPHA) / np.sqrt(pairs.sum()),
            windows=J,
            samples=int(kept.sum()),
            window_s=self.window * self.Ts,
        )


class _WindowRows:
    """The rows of the summed windows, ``(windows, 2 n + 2)``, in blocks of
    :data:`ROWS_PER_BLOCK` (an hour of 1 s windows is four blocks; appending never copies what
    is summed)."""

    def __init__(self, n: int):
        self._width, self._blocks, self._count = 2 * n + 2, [], 0

    def __len__(self) -> int:
        return self._count

    def append(self, row: np.ndarray) -> None:
        if self._count % ROWS_PER_BLOCK == 0:
            self._blocks.append(np.empty((ROWS_PER_BLOCK, self._width)))
        self._blocks[-1][self._count % ROWS_PER_BLOCK] = row
        self._count += 1

    def since(self, first: int) -> np.ndarray:
        """The rows from ``first`` on (a copy)."""
        if first >= self._count:
            return np.empty((0, self._width))
        parts = [block for b, block in enumerate(self._blocks) if (b + 1) * ROWS_PER_BLOCK > first]
        rows = np.concatenate(parts)
        offset = (len(self._blocks) - len(parts)) * ROWS_PER_BLOCK
        return rows[first - offset:self._count - offset]


ROWS_PER_BLOCK = 1024


MAX_WINDOW_SAMPLES = int(CONSTANTS.value("MAX_WINDOW_SAMPLES"))


def monitor_for(n: int, Ts: float, restarts=(), reach: int = 0) -> InnovationMonitor:
    """A monitor with windows of :data:`WINDOW` seconds (at least :data:`MIN_SAMPLES`
    samples, at most :data:`MAX_WINDOW_SAMPLES`: a sample time of microseconds would otherwise
    ask for windows no memory holds); ``reach`` as :class:`InnovationMonitor`'s."""
    samples = int(max(MIN_SAMPLES, round(min(WINDOW / Ts, MAX_WINDOW_SAMPLES))))
    return InnovationMonitor(n, samples, Ts, restarts, reach)
