"""Errors of the estimators: a bad argument, or a filter that diverged."""

from __future__ import annotations


class EstimatorConfigError(ValueError):
    """An estimator argument is invalid; the message names it and what was expected."""

    def __init__(self, argument: str, expected: str, got: object):
        self.argument = argument
        self.expected = expected
        self.got = got
        super().__init__(f"{argument}: expected {expected}, got {_short(got)}")

    def __reduce__(self):  # pickled with its arguments: it crosses process and Dask worker boundaries
        return type(self), (self.argument, self.expected, self.got), self.__dict__


class FilterDivergedError(RuntimeError):
    """A filter's state or covariance stopped being finite or positive definite.

    ``filter`` names the filter (e.g. ``NEKF2``), ``sample`` the index of the
    sample at which it was detected (time = sample * Ts).
    """

    def __init__(self, filter: str, sample: int, time: float, reason: str):
        self.filter = filter
        self.sample = sample
        self.time = time
        self.reason = reason
        super().__init__(f"{filter} diverged at sample {sample} (t = {time:.6g} s): {reason}")

    def __reduce__(self):  # pickled with its arguments and what was kept (partial): it crosses process boundaries
        return type(self), (self.filter, self.sample, self.time, self.reason), self.__dict__


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
