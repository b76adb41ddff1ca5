"""Whether an identification is to be trusted: the checks at the end of a run.

A filter always returns a number; whether it is the load time constant is another matter.
At the end of a run each estimator's fused T2 is checked for five signs that it is not:

- **the model does not fit**: the innovations of the member that carries the fused estimate
  (the largest final weight) fail the innovation test of :mod:`estimators.consistency` (their
  windowed NIS above its chi-squared bound, or a positive lag-one correlation beyond its
  bound) over the second half of the run. A filter whose model of the drive is wrong (a Tc
  30 % off, a torque signal in the wrong unit) still returns a T2 with a small covariance,
  but it is the T2 that best excuses the wrong model: it can be off by half;

- **not settled**: over the last ``SETTLING_WINDOW`` seconds (at most the last fifth of the
  run) the fused T2 still spans more than ``SETTLED_SPAN`` of its final value;
- **members disagree**: a member's final T2 differs from the fused one by more than
  ``MEMBER_SPREAD``. Members that all saw the same data and still disagree have not
  converged, whatever their fusion says;
- **no information in the data**: no member's variance of 1/T2 fell below ``DETERMINED``
  of its prior P0 (:meth:`estimators.Reporting.information_left`): a run without speed
  changes under torque leaves every filter at its prior, and a fused estimate that looks
  precise (the members' spread is small when they all keep their start) is a guess;
- **not determined by the data**: two standard deviations of the fused T2 exceed
  ``UNCERTAIN`` of its value. The standard deviation is the filters' own: each member's
  posterior covariance of 1/T2 taken to T2 by the delta method, combined for the fused
  estimate (:func:`estimators.fused_T2_std`). Gentle speed changes with a light load leave it
  wide, and an estimate off by more than this is then no surprise (the documentation's
  "Identifying your drive").

These are statements about the estimates alone, so they hold for recordings without a
known truth as well. Each finding is a sentence for the run's summary and ``run.json``; the
final T2 and its standard deviation go to ``run.json`` too.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from estimators import fused_T2_std

SETTLING_WINDOW = 2.0  # s
SETTLED_SPAN = 0.03  # (max - min) / final of the fused T2 over the window
MEMBER_SPREAD = 0.10  # |member / fused - 1| at the end
UNCERTAIN = 0.10  # 2 sigma / T2 at the end
# the variance of 1/T2 at the end below this fraction of its P0 in at least one member: the
# data said something (a tenth of the variance is a third of the prior's standard deviation);
# brisk speed changes bring it to 1e-4 of P0 and less (the default P0: 25 1/s^2)
DETERMINED = 0.1


@dataclass
class Identification:
    """The end-of-run verdict: ``warnings`` (sentences) and, per estimator, its final
    ``T2`` (s) with ``T2_std`` (s; None when the estimator publishes no covariance) and the
    figures of its innovation test (``innovations``; absent when it was not made)."""

    warnings: list[str] = field(default_factory=list)
    estimates: dict[str, dict] = field(default_factory=dict)
    innovations: dict[str, dict] = field(default_factory=dict)

    def with_inertia(self, base: dict | None) -> "Identification":
        """Each estimate's T2 also as the load inertia ``J = T2 M_N / w_N`` (kg·m²) on a drive
        with a base (``plant.base``)."""
        if base:
            for estimate in self.estimates.values():
                estimate["J_load_kg_m2"] = estimate["T2"] * base["torque"] / base["speed"]
                std = estimate["T2_std"]
                estimate["J_load_std_kg_m2"] = None if std is None else std * base["torque"] / base["speed"]
        return self

    def with_truth(self, true_T2: float | None) -> "Identification":
        """Each estimate's error against the true T2 at the end, where the scenario knows it
        (a simulated plant, or a recording with a truth): ``true_T2`` (s), ``error_percent``."""
        if true_T2 is not None and np.isfinite(true_T2) and true_T2 > 0:
            for estimate in self.estimates.values():
                estimate["true_T2"] = float(true_T2)
                estimate["error_percent"] = 100 * (estimate["T2"] / true_T2 - 1)
        return self

    def as_json(self) -> dict:
        tested = [figures["consistent"] for figures in self.innovations.values()]
        innovations = {"consistent": all(tested) if tested else None, "estimators": self.innovations}
        return {"trusted": not self.warnings, "warnings": self.warnings, "T2": self.estimates,
                "innovations": innovations}

    def lines(self) -> list[str]:
        """``NAME: T2 = 0.6090 s ± 0.5 % (2σ); true 0.609 s: +0.0 %``, one per estimator, for
        the summary (four significant digits, trailing zeros kept)."""
        out = []
        for name, estimate in self.estimates.items():
            std = estimate["T2_std"]
            band = "" if std is None else f" ± {200 * std / estimate['T2']:.1f} % (2σ)"
            inertia = f", load inertia {estimate['J_load_kg_m2']:#.4g} kg·m²" if "J_load_kg_m2" in estimate else ""
            truth = (f"; true {estimate['true_T2']:.4g} s: {estimate['error_percent']:+.1f} %"
                     if "true_T2" in estimate else "")
            test = self.innovations.get(name)
            fit = ("" if test is None else "; the model fits the data (innovation test)" if test["consistent"]
                   else "; the model does NOT fit the data (innovation test)")
            out.append(f"{name}: T2 = {estimate['T2']:#.4g} s{band}{inertia}{truth}{fit}")
        return out


def identify(time: np.ndarray, T2: dict[str, np.ndarray], weights: dict[str, float], estimators) -> Identification:
    """The checks for each estimator.

    ``T2`` maps ``label -> T2 trajectory`` on ``time`` (the fused and the members'),
    ``weights`` maps a member's label to its final weight.
    """
    result = Identification()
    if len(time) < 2:
        return result
    window = min(SETTLING_WINDOW, 0.2 * (time[-1] - time[0]))
    tail = time >= time[-1] - window
    for estimator in estimators:
        fused = T2.get(estimator.name)
        if fused is None or not np.all(np.isfinite(fused[tail])):
            continue
        final = float(fused[-1])
        std = _final_std(estimator, weights)
        result.estimates[estimator.name] = {"T2": final, "T2_std": std}
        found = result.warnings
        span = (fused[tail].max() - fused[tail].min()) / final
        if span > SETTLED_SPAN:
            found.append(f"{estimator.name}: T2 has not settled, it still moved by {100 * span:.1f} % of its final value "
                         f"over the last {window:g} s: the identification is not to be trusted yet")
        members = [label for label in estimator.labels if label != estimator.name and label in T2]
        spread = {label: T2[label][-1] / final - 1 for label in members}
        worst = max(spread, key=lambda label: abs(spread[label]), default=None)
        if worst is not None and abs(spread[worst]) > MEMBER_SPREAD:
            found.append(f"{estimator.name}: its members disagree, {worst} ends {100 * spread[worst]:+.0f} % from the "
                         f"fused T2: the identification is not to be trusted")
        _innovation_check(estimator, weights, result)
        left = estimator.information_left()
        if left is not None and np.all(np.isfinite(left)) and left.min() > DETERMINED:
            found.append(f"{estimator.name}: the data did not determine T2: the variance of 1/T2 is still "
                         f"{100 * left.min():.0f} % of its prior (P0) at the end, so T2 is the initial guess, "
                         "not an identification; excite the drive with speed changes under torque")
        if std is not None and 2 * std > UNCERTAIN * final:
            found.append(f"{estimator.name}: the data determine T2 only to ± {200 * std / final:.0f} % (2σ of the "
                         "filters' covariances): the identification is not to be trusted; "
                         "excite the drive with brisker or more speed changes")
    return result


def _leading_member(estimator, weights: dict[str, float]) -> int:
    """The member with the largest final weight (a single NEKF: itself)."""
    members = estimator.member_labels
    if not members or not all(m in weights for m in members):
        return 0
    return int(np.argmax([weights[m] for m in members]))


def _innovation_check(estimator, weights: dict[str, float], result: Identification) -> None:
    test = estimator.innovation_test()
    if test is None:
        return
    member = _leading_member(estimator, weights)
    figures = test.figures(member)
    label = estimator.member_names[member] if estimator.member_labels else estimator.name
    figures["member"] = label
    result.innovations[estimator.name] = figures
    if figures["consistent"]:
        return
    found = []
    if figures["nis_worst_window"] > figures["nis_bound"]:
        found.append(f"{figures['nis_worst_window']:.2g} times the variance the model predicts in the worst "
                     f"{figures['window_s']:g} s window (limit {figures['nis_bound']:.2f})")
    if figures["lag1_correlation"] > figures["correlation_bound"]:
        found.append(f"correlated from sample to sample ({figures['lag1_correlation']:+.2f}, limit "
                     f"{figures['correlation_bound']:+.2f})")
    result.warnings.append(
        f"{estimator.name}: the filters' model does not fit the data: the innovations of {label} are "
        f"{' and '.join(found)} over the second half of the run, so T2 is the value that best excuses a wrong model "
        "(or one that changed during the run), not to be trusted; check the filter's T1 and Tc against the drive, "
        "R against the speed noise, and the torque signal's unit, sign and delay")


def _final_std(estimator, weights: dict[str, float]) -> float | None:
    member_std = estimator.member_T2_std()
    if member_std is None or not np.all(np.isfinite(member_std)):
        return None
    members = estimator.member_labels
    if not members:  # a single NEKF: its own standard deviation
        return float(member_std[0])
    return fused_T2_std(member_std, [weights[m] for m in members])
