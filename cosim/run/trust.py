"""Whether an identification is to be trusted: the checks at the end of a run.

A filter always returns a number; whether it is the load time constant is another matter.
At the end of a run each estimator's fused T2 is checked for these signs that it is not:

- **the model does not fit**: the innovations of the member that carries the fused estimate
  (the largest final weight) fail the innovation test of :mod:`estimators.consistency` (their
  windowed NIS above its chi-squared bound, or a positive lag-one correlation beyond its
  bound) over the second half of the run. A filter whose model of the drive is wrong (a Tc
  30 % off, a torque signal in the wrong unit) still returns a T2 with a small covariance,
  but it is the T2 that best excuses the wrong model: it can be off by half;

- **not settled**: over the last ``SETTLING_WINDOW`` seconds (at most the last fifth of the
  run) the fused T2 still spans more than ``SETTLED_SPAN`` of its final value, or, identifying
  T2 alone, its trend there (a straight line fitted through it, its rise over the window)
  exceeds ``DRIFT`` standard deviations of it: a converged estimate wanders within its band,
  one still following a change (a change of the load too small to be detected is followed
  through the random walk of 1/T2) drifts, and its band describes where it is, not where it is
  going. Identifying the shaft as well, T2 is settled where it moved by less than its band
  over the window, ``|T2(end) - T2(end - window)| <= MOVE_JOINT sigma`` with ``MOVE_JOINT = 2``
  (the band is 2 sigma): those filters converge under an opened walk (:mod:`estimators.opening`)
  to the end of a short run, and the stricter trend test refused right answers that one second
  more or less of log would have trusted. An identified T1 is judged by the same rule;
- **members disagree**: a member's final T2 differs from the fused one by more than
  ``MEMBER_SPREAD``. Members that all saw the same data and still disagree have not
  converged, whatever their fusion says. A member the data left behind, its weight held at
  zero at the end (``estimators.mnekf.LostMembers``), is said in its own words: the fused T2
  leaves it out, but that the data admitted another explanation is a reason to doubt the
  members that found this one (on the bench's light loads they had not converged either);
- **no information in the data**: no member's variance of 1/T2 fell below ``DETERMINED``
  of its prior P0 (:meth:`estimators.Reporting.information_left`): a run without speed
  changes under torque leaves every filter at its prior, and a fused estimate that looks
  precise (the members' spread is small when they all keep their start) is a guess;
- **at a clipping bound**: the fused T2, or the member it leans on most, was within
  ``AT_BOUND`` of one of the filters' bounds (``inv_T2_bounds``) over the window: the data
  push it beyond, and a clipped estimate is no identification (that its model fits is then not
  said; that it does not fit still is);
- **a wrong shaft not ruled out**: identifying T2 alone, the filters take the shaft's Tc as
  given, and a Tc off by a fraction moves 1/T2 by about ``1 + T2/T1`` times it.
  :class:`estimators.ShaftCheck` runs copies of the estimator on a shaft ``filter.Tc_tolerance``
  softer and stiffer; where one of them explains the data about as well (its log-likelihood
  within ``estimators.side_by_side.LEAD`` of the given shaft's, or ahead) and ends with a T2
  outside the band, the band does not say what the data say about T2: gentle speed changes
  leave the shaft unseen;
- **not determined by the data**: two standard deviations of the fused T2 exceed
  ``UNCERTAIN`` of its value. The standard deviation is the filters' own: each member's
  posterior covariance of 1/T2 taken to T2 by the delta method, combined for the fused
  estimate (:func:`estimators.fused_T2_std`). Gentle speed changes with a light load leave it
  wide, and an estimate off by more than this is then no surprise (the documentation's
  "Identifying your drive").

An estimator that detects changes of the load (:mod:`estimators.changes`) lists them in
``run.json`` (``changes``: one per chain of corrections, a large change may take two) and adds two findings: its detection stopped (a detection soon after
a correction: a model that does not fit, not a change), or its last change came too close to the
end for the innovation test to see what followed it. A small change it saw but did not call
re-opens the covariance of 1/T2 and the data then decide: where T2 then moved by more than
its final band, ``run.json`` lists it too (``followed``), with the T2 before and after.

A run that stopped before its planned end (interrupted, the plant failed) is not trusted: its
checks judged part of the data only, and that its model fits is not said; one whose filter
diverged gets that in the place of its checks (:meth:`Identification.stopped`).

These are statements about the estimates alone, so they hold for recordings without a
known truth as well. Each finding is a sentence for the run's summary and ``run.json``; the
final T2 and its standard deviation go to ``run.json`` too, and for an estimator that
identifies the shaft (``identify: [T2, Tc]``) its final Tc with its standard deviation (each
member's by the delta method on its posterior covariance of ``[1/T2, psi]``, combined for
the fused Tc as for T2). A Tc whose band exceeds ``UNCERTAIN`` is a finding like T2's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from estimators import fused_T2_std
from estimators.consistency import WINDOW
from estimators.input_search import LEAD
from estimators.provenance import Constant, Constants

CONSTANTS = Constants(
    Constant("SETTLING_WINDOW", 2.0, "s", "tuned", "with the first design on tests/findings/identification.py's "
             "runs (at most the last fifth of a run)"),
    Constant("SETTLED_SPAN", 0.03, "1", "tuned", "with the first design on tests/findings/identification.py's runs: "
             "(max - min) / final of the fused T2 over the window"),
    Constant("DRIFT", 1.0, "sigma", "measured", "on the 240 constant-T2 runs of tests/findings/changes.py (largest "
             "trend 0.3 sigma) and the band calibration's 6 s runs (0.8 sigma), with the walk of 1/T2 at 1e-6; two "
             "changes too small to be detected drifted by 1.9 and 0.6 sigma"),
    Constant("MOVE_JOINT", 2.0, "sigma", "measured", "the rule 'moved by less than its band (2 sigma) over the "
             "window', checked on 900 joint runs of tests/calibration.py with seeds 9000 and 9500 (the findings report "
             "seeds 5000, the test 7000): 96.1 % of the trusted runs stay trusted with the log's last 1 s left out (a "
             "trend within 1.5 sigma, the rule before: 83.4 %; a move within 1.5 sigma: 93.4 %), trusted runs outside "
             "their band 6 of 853 (6 of 845 before)"),
    Constant("MEMBER_SPREAD", 0.10, "1", "tuned", "with the first design: |member / fused - 1| at the end"),
    Constant("UNCERTAIN", 0.10, "1", "tuned", "with the first design: 2 sigma / T2 at the end (the gentle "
             "profiles' errors above 5 % all warned)"),
    Constant("DETERMINED", 0.1, "1", "derived", "from the prior: a tenth of P0's variance of 1/T2 is a third of its "
             "standard deviation (brisk speed changes bring it to 1e-4 and less)"),
    Constant("REOPENINGS_APART", 4.0, "s", "derived", "from the change test: a change followed in steps re-opens "
             "again about reopen_after + reopen_hold (1.1 s) later; 4 s groups such steps into one change"),
    Constant("AT_BOUND", 1e-3, "1", "derived", "from the clipping: a prediction clipped onto a bound leaves the "
             "estimate there, the next update moves it off by a fraction of its band (2 sigma of 1-15 % at the end "
             "on the findings' runs): within 0.1 % of a bound is on it"),
)
SETTLING_WINDOW = CONSTANTS.value("SETTLING_WINDOW")  # s
SETTLED_SPAN = CONSTANTS.value("SETTLED_SPAN")  # (max - min) / final of the fused T2 over the window
# the trend of the fused T2 over the window in standard deviations of its band: a straight
# line through it that rises or falls by more than this there is no wandering within the band
DRIFT = CONSTANTS.value("DRIFT")
MOVE_JOINT = CONSTANTS.value("MOVE_JOINT")  # T2 with the shaft, and T1: |end - start| over the window, in sigma
MEMBER_SPREAD = CONSTANTS.value("MEMBER_SPREAD")  # |member / fused - 1| at the end
UNCERTAIN = CONSTANTS.value("UNCERTAIN")  # 2 sigma / T2 at the end
# the variance of 1/T2 at the end below this fraction of its P0 in at least one member: the
# data said something
DETERMINED = CONSTANTS.value("DETERMINED")
# re-openings for small changes less than this apart (s) are one change being followed
REOPENINGS_APART = CONSTANTS.value("REOPENINGS_APART")
AT_BOUND = CONSTANTS.value("AT_BOUND")  # |T2 / bound - 1| at or below which a T2 is on its clipping bound


@dataclass
class Identification:
    """The end-of-run verdict: ``warnings`` (sentences) and, per estimator, its final
    ``T2`` (s) with ``T2_std`` (s; None when the estimator publishes no covariance) and,
    identifying T2 alone, ``given_Tc`` and ``T2_per_Tc`` (what the band rests on), and
    ``speed``, ``delay_samples`` and ``torque_lag_s`` (how the filters took the data,
    ``searched`` where the data chose), ``shaft_check`` (what the copies on another shaft
    said, :meth:`estimators.ShaftCheck.shaft_check`); the
    figures of its innovation test (``innovations``; absent when it was not made); ``shaft``:
    the final ``Tc`` with ``Tc_std`` of the estimators that identify it; ``motor``: the final
    ``T1`` with ``T1_std`` of those that identify T1."""

    warnings: list[str] = field(default_factory=list)
    estimates: dict[str, dict] = field(default_factory=dict)
    innovations: dict[str, dict] = field(default_factory=dict)
    shaft: dict[str, dict] = field(default_factory=dict)  # Tc of the estimators that identify it
    motor: dict[str, dict] = field(default_factory=dict)  # T1 of the estimators that identify it
    changes: dict[str, list[dict]] = field(default_factory=dict)  # of the estimators that detect them
    followed: dict[str, list[dict]] = field(default_factory=dict)  # small changes seen, not called, T2 moved

    def with_inertia(self, base: dict | None) -> "Identification":
        """Each estimate's T2 also as the load inertia ``J = T2 M_N / w_N`` (kg·m²), an
        identified T1 as the motor's, and an identified Tc as the shaft stiffness
        ``c = M_N / (Tc w_N)`` (N·m/rad), on a drive with a base (``plant.base``)."""
        if base:
            scale = base["torque"] / base["speed"]
            for estimates, key, name in ((self.estimates, "T2", "load"), (self.motor, "T1", "motor")):
                for estimate in estimates.values():
                    estimate[f"J_{name}_kg_m2"] = estimate[key] * scale
                    std = estimate[f"{key}_std"]
                    estimate[f"J_{name}_std_kg_m2"] = None if std is None else std * scale
            for estimate in self.shaft.values():
                estimate["stiffness_N_m_per_rad"] = scale / estimate["Tc"]
                std = estimate["Tc_std"]  # the delta method: dc/dTc = -c/Tc
                estimate["stiffness_std_N_m_per_rad"] = None if std is None else scale * std / estimate["Tc"] ** 2
        return self

    def with_truth(self, true_T2: float | None, true_Tc: float | None = None,
                   true_T1: float | None = None) -> "Identification":
        """Each estimate's error against the true T2 (and an identified Tc or T1 against the
        true one) at the end, where the scenario knows it (a simulated plant, or a recording
        with a truth): ``true_T2`` (s), ``error_percent``."""
        for estimates, key, truth in ((self.estimates, "T2", true_T2), (self.shaft, "Tc", true_Tc),
                                      (self.motor, "T1", true_T1)):
            if truth is not None and np.isfinite(truth) and truth > 0:
                for estimate in estimates.values():
                    estimate[f"true_{key}"] = float(truth)
                    estimate["error_percent"] = 100 * (estimate[key] / truth - 1)
        return self

    def stopped(self, time: float, reason: str, planned: float, diverged: str | None = None) -> "Identification":
        """The verdict on a run that stopped at ``time`` (s) before its planned end (``planned``,
        s) for ``reason``: the estimator one of whose filters (``diverged``, a label) diverged
        gets one warning in the place of its checks, which would judge numbers that are no
        estimate, and no innovation test; every other estimator's checks judged only the data
        up to there, so it is not trusted either, and that its model fits is not said (a misfit
        still is: it tells why)."""
        owner = None if diverged is None else next(
            (n for n in self.estimates if diverged == n or diverged.startswith(n + ".")), None)
        for name in self.estimates:
            if name == owner:
                self.warnings = [w for w in self.warnings if not w.startswith(f"{name}:")]
                self.warnings.append(f"{name}: {diverged} diverged at {time:.3f} s, so the run stopped there and its T2 "
                                     "is no identification; look at the measurement just before (a spike, a jump of "
                                     "the logger) and at R and P0")
                self.innovations.pop(name, None)
                continue
            self.warnings.append(f"{name}: the run stopped at {time:.3f} s of {planned:g} s ({reason}), so its T2 is "
                                 "judged on part of the data only and is not to be trusted; run the scenario to its "
                                 "end (or shorten its duration to the data wanted)")
            if self.innovations.get(name, {}).get("consistent"):
                self.innovations.pop(name)
        return self

    def as_json(self) -> dict:
        tested = [figures["consistent"] for figures in self.innovations.values()]
        innovations = {"consistent": all(tested) if tested else None, "estimators": self.innovations}
        out = {"trusted": not self.warnings, "warnings": self.warnings, "T2": self.estimates,
               "innovations": innovations}
        if self.shaft:
            out["Tc"] = self.shaft
        if self.motor:
            out["T1"] = self.motor
        if self.changes:
            out["changes"] = self.changes
        if any(self.followed.values()):
            out["followed"] = {name: found for name, found in self.followed.items() if found}
        return out

    def lines(self) -> list[str]:
        """``NAME: T2 = 0.6090 s ± 0.5 % (2σ, an upper bound); true 0.609 s: +0.0 %``, one per
        estimator, for the summary (four significant digits, trailing zeros kept). T2's band is
        said to be an upper bound: where the model fits it holds every final error or nearly
        (the band calibration study: about 4x the RMS error); Tc's, calibrated, is "(2σ)"."""
        out = []
        for name, estimate in self.estimates.items():
            std = estimate["T2_std"]
            band = "" if std is None else f" ± {percent(200 * std / estimate['T2'])} % (2σ, an upper bound)"
            inertia = f", load inertia {estimate['J_load_kg_m2']:#.4g} kg·m²" if "J_load_kg_m2" in estimate else ""
            truth = (f"; true {estimate['true_T2']:.4g} s: {estimate['error_percent']:+.1f} %"
                     if "true_T2" in estimate else "")
            test = self.innovations.get(name)
            fit = ("" if test is None else "; the model fits the data (innovation test)" if test["consistent"]
                   else "; the model does NOT fit the data (innovation test)")
            given = (f"; given Tc = {estimate['given_Tc']:.4g} s (T2 moves {estimate['T2_per_Tc']:.1f} % per % of "
                     f"error in Tc{self._shaft_check_text(name)})" if "given_Tc" in estimate else "")
            held = ("; left out, the data having left them behind: " + ", ".join(estimate["held"])
                    if estimate.get("held") else "")
            out.append(f"{name}: T2 = {estimate['T2']:#.4g} s{band}{inertia}{truth}{given}{self._inputs_text(name)}"
                       f"{self._shaft_text(name)}{self._motor_text(name)}{held}{fit}")
            out += [f"{name}: a change of the load detected at {c['time']:.3f} s (from {c['onset']:.3f} s): "
                    f"T2 {c['T2_before']:#.4g} s -> {c['T2_after']:#.4g} s"
                    + ("" if len(c["corrections"]) == 1 else
                       f" in {len(c['corrections'])} corrections (at {', '.join(f'{t:.3f}' for t in c['corrections'])} s)")
                    + ("" if c["confirmed"] else " (not confirmed: the model did not fit after the corrections)")
                    for c in self.changes.get(name, [])]
            out += [f"{name}: a small change of the load followed from {c['time']:.3f} s (seen, not called: the "
                    f"covariance of 1/T2 re-opened): T2 {c['T2_before']:#.4g} s -> {c['T2_after']:#.4g} s"
                    for c in self.followed.get(name, [])]
        return out

    def _inputs_text(self, name: str) -> str:
        """``; the speed averaged over each sample (an encoder), 2 samples late (delay: auto,
        found); the torque 1.9 ms behind its command (torque_lag)`` where the filters took an
        encoder's speed, a delay or a current loop, else empty."""
        estimate = self.estimates[name]
        searched = estimate.get("searched", {})
        delay, lag = estimate.get("delay_samples", 0), estimate.get("torque_lag_s", 0.0)
        parts = ["averaged over each sample (an encoder)"] if estimate.get("speed") == "averaged" else []
        late = f"{delay} sample{'s' * (delay != 1)} late"
        if len(searched.get("delays", ())) > 1:
            parts.append(f"{late} (delay: auto, {'found' if searched['delay_margin'] >= LEAD else 'not determined'})")
        elif delay:
            parts.append(f"{late} (delay)")
        text = f"; the speed {', '.join(parts)}" if parts else ""
        searched_lag = len(searched.get("torque_lags", ())) > 1
        if lag:
            text += f"; the torque {1e3 * lag:.2g} ms behind its command (torque_lag{': auto, found' * searched_lag})"
        elif searched_lag:
            text += "; no current loop found (torque_lag: auto)"
        return text

    def _shaft_check_text(self, name: str) -> str:
        """``; a Tc 25 % off ruled out by the data`` (or ``not ruled out``) where the run asked the
        data (:class:`estimators.ShaftCheck`), else empty."""
        check = self.estimates[name].get("shaft_check")
        if check is None:
            return ""
        ruled = all(c["ruled_out"] for c in check["copies"])
        return f"; a Tc {100 * check['tolerance']:.0f} % off {'' if ruled else 'not '}ruled out by the data"

    def _shaft_text(self, name: str) -> str:
        """``; Tc = 0.002600 s ± 0.8 % (2σ), stiffness ... N·m/rad; true ...`` for an estimator
        that identifies the shaft, else empty."""
        estimate = self.shaft.get(name)
        if estimate is None:
            return ""
        std = estimate["Tc_std"]
        band = "" if std is None else f" ± {percent(200 * std / estimate['Tc'])} % (2σ)"
        stiffness = (f", shaft stiffness {estimate['stiffness_N_m_per_rad']:#.4g} N·m/rad"
                     if "stiffness_N_m_per_rad" in estimate else "")
        truth = (f"; true {estimate['true_Tc']:.4g} s: {estimate['error_percent']:+.1f} %"
                 if "true_Tc" in estimate else "")
        return f"; Tc = {estimate['Tc']:#.4g} s{band}{stiffness}{truth}"


    def _motor_text(self, name: str) -> str:
        """``; T1 = 0.2030 s ± 0.8 % (2σ), motor inertia ... kg·m²; true ...`` for an estimator
        that identifies T1, else empty."""
        estimate = self.motor.get(name)
        if estimate is None:
            return ""
        std = estimate["T1_std"]
        band = "" if std is None else f" ± {percent(200 * std / estimate['T1'])} % (2σ)"
        inertia = f", motor inertia {estimate['J_motor_kg_m2']:#.4g} kg·m²" if "J_motor_kg_m2" in estimate else ""
        truth = (f"; true {estimate['true_T1']:.4g} s: {estimate['error_percent']:+.1f} %"
                 if "true_T1" in estimate else "")
        return f"; T1 = {estimate['T1']:#.4g} s{band}{inertia}{truth}"


def percent(value: float, digits: int = 1) -> str:
    """A percentage as the summary prints it: ``2.6``, and beyond 1000 % two significant digits
    (``3.7e+29``), a number nobody reads digit by digit."""
    return f"{value:.{digits}f}" if abs(value) < 1000 else f"{value:.2g}"


def identify(time: np.ndarray, T2: dict[str, np.ndarray], weights: dict[str, float], estimators,
             Tc: dict[str, float] | None = None, T1: dict[str, np.ndarray] | None = None) -> Identification:
    """The checks for each estimator.

    ``T2`` maps ``label -> T2 trajectory`` on ``time`` (the fused and the members'),
    ``weights`` maps a member's label to its final weight, ``Tc`` an estimator's name to its
    final fused Tc (s) where it identifies the shaft, ``T1`` to its fused T1 trajectory on
    ``time`` where it identifies the motor's (which must have settled, as T2).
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
        result.estimates[estimator.name] = {"T2": final, "T2_std": std, **_given_shaft(estimator, final),
                                            **_measurement(estimator)}
        found = result.warnings
        span = (fused[tail].max() - fused[tail].min()) / final
        if span > SETTLED_SPAN:
            found.append(f"{estimator.name}: T2 has not settled, it still moved by {100 * span:.1f} % of its final value "
                         f"over the last {window:g} s: the identification is not to be trusted yet; record longer")
        elif std is not None and estimator.joint and (move := _move(fused[tail]) / final) > MOVE_JOINT * std / final:
            found.append(f"{estimator.name}: T2 has not settled, it moved by {100 * move:.1f} % over the last "
                         f"{window:g} s, more than its band ± {200 * std / final:.1f} % (2σ): it is still converging "
                         "or following a change, and the identification is not to be trusted yet; record longer")
        elif (std is not None and not estimator.joint
              and (drift := _trend(time[tail], fused[tail]) * window / final) > DRIFT * std / final):
            found.append(f"{estimator.name}: T2 has not settled, it still drifts by {100 * drift:.1f} % over the last "
                         f"{window:g} s, more than {DRIFT:g}σ (its band ± {200 * std / final:.1f} % is 2σ): "
                         "it is still following a change (of the load, too small to be detected?), and the "
                         "identification is not to be trusted yet; record longer")
        held = estimator.held_members()  # left behind by the data, weight 0: not part of the fused T2
        if held:
            result.estimates[estimator.name]["held"] = held
            found.append(f"{estimator.name}: {', '.join(held)} ended far from the member the data prefer and was left "
                         "out of the fused T2 (its weight held at zero): the data admitted another explanation, so the "
                         "identification is not to be trusted; record longer, with brisk speed changes and load steps")
        members = [label for label in estimator.labels if label != estimator.name and label in T2 and label not in held]
        # the fused T2 and the member it leans on most (one far from the data may wander to a bound unheeded)
        leading = estimator.member_labels[_leading_member(estimator, weights)] if estimator.member_labels else None
        clipped = _clip_check(estimator, {label: T2[label][tail] for label in (estimator.name, leading)
                                          if label in T2 and label not in held}, window)
        if clipped:
            found.append(clipped)
        spread = {label: T2[label][-1] / final - 1 for label in members}
        worst = max(spread, key=lambda label: abs(spread[label]), default=None)
        if worst is not None and abs(spread[worst]) > MEMBER_SPREAD:
            found.append(f"{estimator.name}: its members disagree, {worst} ends {100 * spread[worst]:+.0f} % from the "
                         f"fused T2: the identification is not to be trusted")
        _innovation_check(estimator, weights, result)
        if clipped and result.innovations.get(estimator.name, {}).get("consistent"):
            # held at a bound, the estimate is no identification: that its model fits is not said
            # (a misfit still is: it tells why)
            result.innovations.pop(estimator.name)
        _search_check(estimator, found)
        left = estimator.information_left()
        if left is not None and np.all(np.isfinite(left)) and left.min() > DETERMINED:
            found.append(f"{estimator.name}: the data did not determine T2: the variance of 1/T2 is still "
                         f"{percent(100 * left.min(), 0)} % of its prior (P0) at the end, so T2 is the initial guess, "
                         "not an identification; excite the drive with speed changes under torque")
        if std is not None and 2 * std > UNCERTAIN * final:
            found.append(f"{estimator.name}: the data determine T2 only to ± {percent(200 * std / final, 0)} % (2σ of the "
                         "filters' covariances): the identification is not to be trusted; "
                         "excite the drive with brisker or more speed changes"
                         + (", or record longer (a change of the load being followed at the end widens it too)"
                            if estimator.detects_changes else ""))
        shaft = estimator.shaft_check()
        if shaft is not None and std is not None:
            result.estimates[estimator.name]["shaft_check"] = shaft
            finding = _shaft_finding(estimator.name, shaft, final, 2 * std / final)
            if finding:
                found.append(finding)
        if Tc and estimator.name in Tc:
            _shaft_check(estimator, float(Tc[estimator.name]), weights, result)
        if T1 and estimator.name in T1:
            _motor_check(estimator, time[tail], T1[estimator.name][tail], weights, result)
        if estimator.detects_changes:
            chained = estimator.change_chains()
            result.changes[estimator.name] = changes_found(chained, time, fused)
            result.followed[estimator.name] = followed_changes(estimator.reopenings, chained, time, fused,
                                                               None if std is None else 2 * std / final)
            _change_check(estimator, float(time[-1]), found)
    return result


def _clip_check(estimator, tails: dict[str, np.ndarray], window: float) -> str | None:
    """The finding where one of ``tails`` (T2 over the last window: the fused one's, the leading
    member's) was on one of the filters' clipping bounds (``inv_T2_bounds``) there: the data
    pushed it beyond."""
    config = getattr(estimator, "config", None)
    if config is None:
        return None
    lo, hi = config.inv_T2_bounds
    for label, values in tails.items():
        for bound in (1.0 / lo, 1.0 / hi):
            if np.any(np.abs(values / bound - 1) <= AT_BOUND):
                return (f"{estimator.name}: T2 was at its clipping bound {bound:g} s ({label}, within the last "
                        f"{window:g} s; filter.inv_T2_bounds): the data push it beyond, so it is no identification; "
                        "if the drive's T2 can lie there, widen inv_T2_bounds")
    return None


def _move(values: np.ndarray) -> float:
    """How far ``values`` moved over the window: ``|last - first|``."""
    return abs(float(values[-1] - values[0]))


def _trend(time: np.ndarray, values: np.ndarray) -> float:
    """The magnitude of the least-squares slope of ``values`` over ``time`` (0 for fewer than
    three samples)."""
    if len(time) < 3:
        return 0.0
    return abs(float(np.polyfit(time - time[-1], values, 1)[0]))


def _change_check(estimator, end: float, found: list[str]) -> None:
    """A detection that stopped (the corrections did not make the model fit), or a change too
    close to the end for the innovation test to have seen what followed it."""
    stopped, changes = estimator.detection_stopped, estimator.changes
    if stopped is not None:
        restart = changes[-1].time if changes else stopped
        found.append(f"{estimator.name}: the innovations rejected the model again {stopped - restart:.2f} s after the "
                     f"correction at {restart:.3f} s: a model that does not match the drive, not a change of the load "
                     f"(change detection stopped at {stopped:.3f} s), so T2 is not to be trusted; identify the shaft "
                     "too (identify: [T2, Tc]) or check the filter's T1 and Tc, R and the torque signal")
    elif changes and end - changes[-1].time < 2 * WINDOW:
        found.append(f"{estimator.name}: the load changed at {changes[-1].time:.3f} s, {end - changes[-1].time:.2f} s "
                     f"before the end: too little data after it to test the model (the innovation test needs "
                     f"{2 * WINDOW:g} s), so T2 is not to be trusted yet; record longer after a change")


def changes_found(chains, time: np.ndarray, fused: np.ndarray) -> list[dict]:
    """The detected changes for ``run.json``, one per chain of corrections
    (:func:`estimators.changes.chains`): ``time`` and ``onset`` (s) of its first detection,
    ``T2_before`` (the fused T2 at that onset), ``T2_after``, the fused T2 re-converged: at the
    last sample before the next change, or at the end; ``corrections``, the times (s) of its
    detections (a large change may take two); ``confirmed`` False for a chain the innovations
    kept rejecting (a misfit, not a change)."""
    found = []
    for i, chain in enumerate(chains):
        first = chain[0]
        until = chains[i + 1][0].time if i + 1 < len(chains) else np.inf
        last = int(np.searchsorted(time, until - 1e-9)) - 1
        found.append({"time": first.time, "onset": first.onset, "T2_before": first.T2_before,
                      "T2_after": float(fused[last]), "confirmed": all(c.confirmed for c in chain),
                      "corrections": [c.time for c in chain]})
    return found


def followed_changes(reopenings, chained, time: np.ndarray, fused: np.ndarray, band: float | None) -> list[dict]:
    """The small changes that were followed, for ``run.json``: the re-openings
    (:class:`estimators.Reopening`) grouped as the detector chains its detections (each
    within ``REOPENINGS_APART`` of the one before), each group with ``time`` (s) of its first
    re-opening, ``T2_before`` (the fused T2 at that hypothesis' onset) and ``T2_after`` (the
    fused T2 at the last sample before the next re-opening or detected change, or at the
    end), kept where T2 moved by more than ``band`` (the final 2σ, relative; None: kept):
    elsewhere the data put T2 back, and nothing changed that the run can tell. A re-opening
    less than ``REOPENINGS_APART`` after a detected change's last correction is that change
    being followed further (its ``T2_after`` has it), not another one."""
    corrected = [t for chain in chained for t in (c.time for c in chain)]
    groups: list[list] = []
    for reopening in reopenings:
        if any(0 <= reopening.time - t < REOPENINGS_APART for t in corrected):
            continue
        if groups and reopening.time - groups[-1][-1].time < REOPENINGS_APART:
            groups[-1].append(reopening)
        else:
            groups.append([reopening])
    events = sorted([g[0].time for g in groups] + [chain[0].time for chain in chained])
    found = []
    for group in groups:
        first = group[0]
        until = next((t for t in events if t > group[-1].time + 1e-9), np.inf)
        after = float(fused[int(np.searchsorted(time, until - 1e-9)) - 1])
        if band is None or abs(after / first.T2_before - 1) > band:
            found.append({"time": first.time, "T2_before": first.T2_before, "T2_after": after,
                          "reopenings": [r.time for r in group]})
    return found


def _measurement(estimator) -> dict:
    """How the filters took the data: ``delay_samples``, the samples by which they paired each
    speed with an older torque (``FilterConfig.delay``), and ``torque_lag_s``, the current loop
    they put between the torque command and the motor (``FilterConfig.torque_lag``), ``speed``
    (``sampled`` or ``averaged``, ``FilterConfig.speed``); where the data chose them (``auto``,
    :class:`estimators.InputSearch`), ``searched``: what was tried and how clearly the data
    chose (the lag refined between the candidates)."""
    config = getattr(estimator, "config", None)
    if config is None:
        return {}
    out = {"delay_samples": config.delay, "torque_lag_s": config.torque_lag, "speed": config.speed}
    searched = estimator.input_search()
    if searched is not None:
        out["searched"] = searched
        if searched.get("torque_lag_refined") is not None:
            out["torque_lag_s"] = searched["torque_lag_refined"]
    return out


def _search_check(estimator, found: list[str]) -> None:
    """A delay the data did not choose: the best candidate of another delay within the lead
    (``estimators.input_search.LEAD``); a lag at the slow edge of the candidates."""
    searched = estimator.input_search()
    if searched is None:
        return
    margin = searched["delay_margin"]
    if margin is not None and margin < LEAD:
        found.append(f"{estimator.name}: the data do not tell the speed's delay: {searched['delay']} samples is only "
                     f"{margin:.1f} ahead of another in log-likelihood (at least {LEAD:.1f} decides), so T2 rests on a "
                     f"delay nobody determined; declare the delay your logger adds (sensors.<y>.delay) or record "
                     "more speed changes")
    lags = searched["torque_lags"]
    if len(lags) > 1 and searched["torque_lag"] == max(lags):
        found.append(f"{estimator.name}: the current loop is at least as slow as the slowest lag tried "
                     f"({1e3 * max(lags):g} ms), so T2 rests on a lag the search could not reach; give filter.torque_lag "
                     "from the drive's torque bandwidth")


def _given_shaft(estimator, T2: float) -> dict:
    """What a T2 identified with a known shaft rests on: the filters' Tc, and how far T2 moves
    per relative error in it. The data fix the resonance (1/T1 + 1/T2)/Tc, so a Tc off by a
    fraction e moves 1/T2 by (1 + T2/T1) e to first order: the band holds for the Tc given."""
    config = getattr(estimator, "config", None)
    if config is None or config.joint:
        return {}
    return {"given_Tc": config.Tc, "T2_per_Tc": 1.0 + T2 / config.T1}


def _shaft_finding(name: str, shaft: dict, T2: float, band: float) -> str | None:
    """The finding where a shaft ``tolerance`` off the given one (:class:`estimators.ShaftCheck`'s
    copies) is not ruled out by the data, its log-likelihood within ``lead`` of the given
    shaft's, and puts T2 outside the band (``band``: 2 sigma / T2): of such copies, the one
    farthest from ``T2``."""
    open_ = [c for c in shaft["copies"] if not c["ruled_out"] and c["T2"] is not None and abs(c["T2"] / T2 - 1) > band]
    if not open_:
        return None
    copy = max(open_, key=lambda c: abs(c["T2"] / T2 - 1))
    lower = copy["Tc"] < shaft["Tc"]
    which = (f"a shaft with Tc {100 * shaft['tolerance']:.0f} % {'lower' if lower else 'higher'} "
             f"({'stiffer' if lower else 'softer'}, {copy['Tc']:.3g} s instead of {shaft['Tc']:.3g} s)")
    if copy["behind"] < -shaft["lead"]:
        said = (f"the data prefer {which}: filters on it explain them better (log-likelihood "
                f"{-copy['behind']:.1f} ahead) and")
    else:
        said = (f"the data cannot rule out {which}: filters on it explain them about as well (log-likelihood "
                f"{abs(copy['behind']):.1f} {'behind' if copy['behind'] >= 0 else 'ahead'}; more than "
                f"{shaft['lead']:.1f} behind would rule it out) and")
    return (f"{name}: {said} end at T2 = {copy['T2']:.4g} s ({100 * (copy['T2'] / T2 - 1):+.0f} %), outside the "
            f"band ± {100 * band:.1f} %: T2 rests on the Tc given, not to be trusted; identify the shaft too "
            "(identify: [T2, Tc]), or make it ring with brisker speed changes and load steps")


def _shaft_check(estimator, Tc: float, weights: dict[str, float], result: Identification) -> None:
    std = band_std(estimator.member_Tc_std(), [weights[m] for m in estimator.member_labels] or [1.0])
    result.shaft[estimator.name] = {"Tc": Tc, "Tc_std": std}
    if std is not None and 2 * std > UNCERTAIN * Tc:
        result.warnings.append(f"{estimator.name}: the data determine the shaft's Tc only to ± {200 * std / Tc:.0f} % "
                               "(2σ of the filters' covariances): not to be trusted; torque steps that make the "
                               "shaft ring (brisk speed changes, load steps) determine it")


def _motor_check(estimator, time: np.ndarray, trajectory: np.ndarray, weights: dict[str, float],
                 result: Identification) -> None:
    """The final T1 with its band, and the checks T2 has: determined, and settled over the
    last window (``time``, ``trajectory``): moved by less than MOVE_JOINT sigma, as T2 in joint mode."""
    T1 = float(trajectory[-1])
    std = band_std(estimator.member_T1_std(), [weights[m] for m in estimator.member_labels] or [1.0])
    result.motor[estimator.name] = {"T1": T1, "T1_std": std}
    window = time[-1] - time[0]
    span = (trajectory.max() - trajectory.min()) / T1
    move = _move(trajectory) / T1
    if span > SETTLED_SPAN or (std is not None and move > MOVE_JOINT * std / T1):
        result.warnings.append(f"{estimator.name}: the motor's T1 has not settled, it still moves by "
                               f"{100 * max(span, move):.1f} % over the last {window:g} s (its band ± "
                               f"{'—' if std is None else f'{200 * std / T1:.1f}'} % is 2σ): not to be trusted yet; "
                               "record longer, with speed changes under torque and load steps")
    if std is not None and 2 * std > UNCERTAIN * T1:
        result.warnings.append(f"{estimator.name}: the data determine the motor's T1 only to ± {200 * std / T1:.0f} % "
                               "(2σ of the filters' covariances): not to be trusted; speed changes under torque and "
                               "load steps determine it")


def _leading_member(estimator, weights: dict[str, float]) -> int:
    """The member with the largest final weight (a single NEKF: itself)."""
    members = estimator.member_labels
    if not members or not all(m in weights for m in members):
        return 0
    return int(np.argmax([weights[m] for m in members]))


def _innovation_check(estimator, weights: dict[str, float], result: Identification) -> None:
    test = estimator.innovation_test()
    if test is None:
        reason = estimator.innovation_untested()
        if reason is not None:
            result.warnings.append(f"{estimator.name}: {reason}, so T2 is not to be trusted; record longer after the "
                                   "last reset or change, with the load held for a second or more at a time")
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
        "(or one that changed during the run), not to be trusted; "
        + ("check the filter's T1 against the drive, " if estimator.joint else
           "identify the shaft too (identify: [T2, Tc]) or check the filter's T1 and Tc against the drive, ")
        + "R against the speed noise, the torque signal's unit and sign, and how the speed is measured and the "
          "torque applied (declare an encoder and a delay under sensors:, a current loop as filter.torque_lag, "
          "or let the data find them: filter.delay: auto, filter.torque_lag: auto)")


def band_std(member_std, weights) -> float | None:
    """The standard deviation reported for a fused parameter (T2 or Tc, s): the members' own
    (``member_std``, by the delta method on their posterior covariances) combined for Eq.
    (14)'s weighted sum with ``weights`` (:func:`estimators.fused_T2_std`; a single NEKF: its
    own). None where a member publishes none."""
    if member_std is None or not np.all(np.isfinite(member_std)):
        return None
    member_std = np.asarray(member_std, dtype=float)
    return float(member_std[0]) if len(member_std) == 1 else fused_T2_std(member_std, weights)


def _final_std(estimator, weights: dict[str, float]) -> float | None:
    members = estimator.member_labels
    return band_std(estimator.member_T2_std(), [weights[m] for m in members] or [1.0])
