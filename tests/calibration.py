"""The seeded runs of the band's calibration study (shared by the test and the findings script).

Each run: a bench-like recording of the independent simulator (``synthetic.py``) with a true
T2 drawn from 0.7-5 T2N and, where the shaft is identified, a true Tc from 0.6-1.6x the
assumed 0.0026 s; the two brisk drives alternating (state controller with reversals, PI on
the measured speed with a staircase); speed noise 1e-3 pu; 6 s; the template's MNEKF (started
at 6.5, 2 and 0.5 T2N, the default settings, R read off the measurement). What is kept: the
final relative errors of T2 (and Tc), the final band each run reports and whether the run
trusts its identification, computed as ``cosim.run.trust`` computes them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.run.trust import Identification, band_std, identify
from estimators import MNEKF, FilterConfig, measurement_noise_variance
from estimators.config import DEFAULT_Q, DEFAULT_Q_JOINT
from estimators.load_steps import LoadSteps
from estimators.two_mass_model import INV_T2
from synthetic import T2N, TC, drive

DRIVES = (("state", "reversals"), ("pi", "staircase"))
# the scenario key filter.load's values as FilterConfig.load_steps takes them
LOAD_MODELS = {"auto": "default", "steps": LoadSteps(), "walk": None}
INITIAL_T2 = (6.5, 2.0, 0.5)


def walk_of_inv_T2(walk: float | None, joint: bool) -> list[float] | None:
    """The default process noise's diagonal (T2 alone or, ``joint``, with the shaft) with
    ``walk`` as the random walk of 1/T2, for the findings' trials of a constant walk (they take
    it with :func:`trial_walk`, or ``filter.walk: constant``); None: the defaults."""
    if walk is None:
        return None
    Q = list(DEFAULT_Q_JOINT if joint else DEFAULT_Q)
    Q[INV_T2] = walk
    return Q


def trial_walk(Q) -> dict:
    """``FilterConfig``'s keywords for a trial's process noise (its diagonal ``Q``, from
    :func:`walk_of_inv_T2`): that Q with its walk of 1/T2 constant (no opening,
    ``estimators.opening``: the trial is of that walk); none for None, the defaults."""
    return {} if Q is None else {"Q": np.diag(Q), "opening": None}


def study(runs: int, seed: int, joint: bool, workers: int = 2, Q=None, load: str = "auto",
          cut: float = 0.0) -> np.ndarray:
    """``(runs, 7)``: per run the final relative error and the reported relative standard
    deviation of T2, then of Tc (NaN without ``joint``), then 1.0 where the run trusts its
    identification (no warning of :func:`cosim.run.trust.identify`), else 0.0; then what the
    run was: its true T2 in T2N and its drive (the index into :data:`DRIVES`). Run ``i``
    depends on ``(seed, i)`` alone, so ``workers`` processes give the same rows. ``Q``: the
    filters' process noise (its diagonal) instead of the defaults, ``load`` the load's model as
    the scenario key ``filter.load`` names it, for the findings' trials. With ``cut`` (s) an
    eighth column: 1.0 where the same recording, its last ``cut`` seconds left out, is trusted
    (a fresh estimator over the shorter log, as a user who stopped the logger earlier)."""
    cases = [(seed, i, joint, Q, load, cut) for i in range(runs)]
    if workers <= 1:
        return np.array([one_run(*case) for case in cases])
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers) as pool:
        return np.array(list(pool.map(one_run, *zip(*cases), chunksize=max(1, runs // (4 * workers)))))


def one_run(seed: int, i: int, joint: bool, Q=None, load: str = "auto", cut: float = 0.0) -> np.ndarray:
    """Run ``i`` of the study of ``seed`` (see :func:`study`)."""
    rng = np.random.default_rng([seed, i])
    row = np.full(8 if cut else 7, np.nan)
    identified = ("T2", "Tc") if joint else ("T2",)
    T2 = rng.uniform(0.7, 5.0) * T2N
    Tc = rng.uniform(0.6, 1.6) * TC if joint else TC
    controller, profile = DRIVES[i % 2]
    data, measured = drive(T2, 6.0, 1e-3, seed + i, controller, profile, Tc)
    config = FilterConfig(R=measurement_noise_variance(measured), identify=identified, **trial_walk(Q),
                          load_steps=LOAD_MODELS[load])
    estimator = MNEKF(config, [f * T2N for f in INITIAL_T2])
    online = judged_online(estimator, data.time, data.me, measured)
    if cut:
        kept = len(measured) - round(cut / (data.time[1] - data.time[0]))
        shorter = judged_online(MNEKF(config, [f * T2N for f in INITIAL_T2]), data.time[:kept], data.me[:kept],
                                measured[:kept])
        row[7] = float(not shorter.verdict.warnings)
    out, weights = online.recorded[-1], online.weights
    T2_std = band_std(estimator.member_T2_std(), list(weights.values()))
    row[:2] = out[4] / T2 - 1, T2_std / out[4]
    if joint:
        Tc_std = band_std(estimator.member_Tc_std(), list(weights.values()))
        row[2:4] = out[5] / Tc - 1, Tc_std / out[5]
    row[4] = float(not online.verdict.warnings)
    row[5:7] = T2 / T2N, i % 2
    return row


@dataclass(frozen=True)
class OnlineRun:
    """An estimator stepped over a recording: its columns per sample (``recorded``, ``column``
    the index of each name), the members' final weights and the end-of-run verdict."""

    recorded: np.ndarray
    column: dict
    weights: dict
    verdict: Identification
    sampled: np.ndarray | None = None


def judged_online(estimator, time: np.ndarray, me: np.ndarray, measured: np.ndarray, sample=None) -> OnlineRun:
    """Step ``estimator`` online over the recording, as ``cosim run`` steps it (its row
    writer, sample by sample), and judge the run as ``cosim.run.trust`` does (the final
    fused Tc passed on where the estimator identifies the shaft); ``sample()``, if given, read
    after every sample into ``OnlineRun.sampled`` (one row of its values a sample)."""
    out = np.zeros(len(estimator.columns))
    recorded = np.zeros((len(measured), len(out)))
    sampled = None
    write_row = estimator.row_writer(out)
    for k in range(len(measured)):
        write_row(me[k], measured[k])
        recorded[k] = out
        if sample is not None:
            values = np.atleast_1d(sample())
            if sampled is None:
                sampled = np.zeros((len(measured), len(values)))
            sampled[k] = values
    column = {name: j for j, name in enumerate(estimator.columns)}
    weights = {label: out[column[f"{label}.weight"]] for label in estimator.member_labels}
    trajectories = {label: recorded[:, column[f"{label}.T2"]] for label in estimator.labels}
    Tc = {estimator.name: out[column[f"{estimator.name}.Tc"]]} if f"{estimator.name}.Tc" in column else None
    return OnlineRun(recorded, column, weights, identify(time, trajectories, weights, [estimator], Tc), sampled)


def coverage(errors: np.ndarray, std: np.ndarray) -> float:
    """The share of runs whose final error lies inside the reported two standard deviations."""
    return float(np.mean(np.abs(errors) <= 2 * std))
