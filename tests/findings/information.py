"""What the recordings could determine: the Cramér-Rao bound of T2 along the true trajectories.

    python tests/findings/information.py                       # the documentation's table (about 1 min)
    python tests/findings/information.py --first-convergence   # the change runs before their change (about 2 min)

The question it answers: is the joint identification's error from 4 s (up to 1.2 % with the
load's steps found, 4.3 % with the load a random walk; the aim is 2 %) what the data allow, or
what the filters' model of them allows? For each of the
recordings of the joint identification's table (``identification.py``: the two brisk drives,
true T2 1, 2.5 and 4 T2N, true Tc 0.6-1.6 x the assumed 0.0026 s, 8 s, speed noise 1e-3 pu) the
standard deviation no unbiased estimator can beat, from the Fisher information of the
measured motor speed about ``1/T2`` (and ``psi``, the shaft's squared resonance, when Tc is
identified too), accumulated along the true trajectory. With the state
``x = [w1, w2, ms, mL, 1/T2(, psi)]``, ``y = w1 + v`` (``var v = R``) and the exact
zero-order-hold step ``x(k+1) = f(x(k), me(k))`` (``estimators.two_mass_model``, Eq. 8-10 of
the paper with the closed form), the recursion is the Kalman filter's covariance with every
Jacobian ``F(k) = df/dx`` taken at the true state (Tichavský, Muravchik and Nehorai's
posterior Cramér-Rao bound for additive Gaussian noise)::

    P(k|k) = (P(k|k-1)^-1 + C^T C / R)^-1,   P(k+1|k) = F(k) P(k|k) F(k)^T + Q

from the filters' prior ``P0``, with ``Q`` the model of what moves between samples:

- ``load constant between steps``: the simulated drive itself: nothing moves but the load
  torque, which at each of its steps becomes a new unknown (its variance grows by 10^4 pu^2
  there and only there). An estimator that had to find the steps first can only do worse.
- ``the load drifting slowly``: the same with a random walk of the load of 10^-5 pu^2 per
  sample between the steps, for a load that is not quite constant (the joint filters' model
  between the steps they find, ``estimators.load_steps``).
- ``a random walk of the load``: ``Q`` of the filters (``estimators.config.DEFAULT_Q_JOINT``
  without the random walks of 1/T2 and psi, the truth being constant): a load torque that is a
  random walk of 10^-3 pu^2 per sample and a shaft torque of 10^-5, no steps known.

Each cell: the bound's standard deviation of T2 at 4 s, relative, over the seven shafts (the
smallest-largest), with Tc identified under each load model and, for comparison, with Tc
known under a random walk of the load. The last two columns: the filters' own standard deviation of the fused T2
at 4 s (``estimators.fused_T2_std`` on the members' covariances, the template's MNEKF with
``identify: [T2, Tc]``) and their largest error from 4 s to the end, over the same seven.

``--first-convergence``: the same question for T2 alone (Tc known), on the 240 runs of
``changes.py`` before their change (the template's MNEKF with ``changes: detect``, ``R`` read
off the whole recording): the runs whose T2 is more than 2 % off somewhere from 0.7 s to the
change, and for those the bound at the moment of their largest error under the filters' noise
model and for a load drifting slowly.

A finding, not a test.
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from estimators import MNEKF, FilterConfig, fused_T2_std, measurement_noise_variance  # noqa: E402
from estimators.config import DEFAULT_P0, DEFAULT_P0_JOINT, DEFAULT_Q_JOINT  # noqa: E402
from estimators.two_mass_model import INV_T2, ML, PSI, TwoMassModel  # noqa: E402
from synthetic import T1, T2N, TC, TS, drive  # noqa: E402
import changes  # noqa: E402  (the change runs of tests/findings/changes.py)

NOISE, DURATION, SEED, AT = 1e-3, 8.0, 5, 4.0
DRIVES = {"reversals, state controller": ("state", "reversals"), "staircase, PI on w1": ("pi", "staircase")}
TRUE_T2 = (1.0, 2.5, 4.0)
TC_FACTORS = (0.6, 0.8, 0.9, 1.0, 1.1, 1.2, 1.6)
NEW_LOAD = 1e4  # pu^2: the variance a load step adds (a new unknown)
LOAD_MODELS = {  # name -> (random walk of [w1, w2, ms, mL] per sample, the steps known)
    "load constant between steps": ((0.0, 0.0, 0.0, 0.0), True),
    "the load drifting slowly": ((0.0, 0.0, 0.0, 1e-5), True),
    "a random walk of the load": (tuple(DEFAULT_Q_JOINT[:4]), False),
}


def bound(d, Tc: float, joint: bool, walk, steps_known: bool, samples: int | None = None) -> np.ndarray:
    """The Cramér-Rao bound of ``std(1/T2) / (1/T2)`` (= that of T2) at every sample of the
    drive ``d`` (true shaft ``Tc``; the first ``samples``, all if None), with or without psi
    identified, under the load model."""
    model = TwoMassModel(T1, Tc, TS, "zoh", joint=joint)
    theta = 1.0 / d.T2
    n = len(d.time) if samples is None else samples
    x = np.zeros((n, model.states))
    x[:, :4] = np.column_stack([d.w1, d.w2, d.ms, d.mL])[:n]
    x[:, INV_T2] = theta
    if joint:
        x[:, PSI] = (1.0 / T1 + theta) / Tc
    P = np.diag(DEFAULT_P0_JOINT if joint else DEFAULT_P0).astype(float)
    steps = set(np.flatnonzero(np.diff(d.mL)) + 1) if steps_known else set()
    Q = np.zeros(model.states)
    Q[:4] = walk
    C = np.zeros(model.states)
    C[0] = 1.0
    R = NOISE**2
    relative = np.zeros(n)
    for k in range(n):
        K = P @ C / (P[0, 0] + R)
        A = np.eye(model.states) - np.outer(K, C)
        P = A @ P @ A.T + R * np.outer(K, K)  # Joseph form: symmetric and definite over 1600 updates
        relative[k] = np.sqrt(P[INV_T2, INV_T2]) / theta
        if k + 1 < n:
            _, F = model.transition(x[k], d.me[k])
            P = F @ P @ F.T + np.diag(Q)
            if k + 1 in steps:
                P[ML, ML] += NEW_LOAD
    return relative


def filters(d, y, Tc: float) -> tuple[float, float]:
    """The template's joint MNEKF on the recording: (its std of the fused T2 at 4 s, its
    largest error from 4 s), relative."""
    config = FilterConfig(R=measurement_noise_variance(y), identify=("T2", "Tc"))
    r = MNEKF(config, [6.5 * T2N, 2 * T2N, 0.5 * T2N]).run(d.me, y)
    at = int(round(AT / TS))
    theta = r.members[at, :, INV_T2]
    std = fused_T2_std(np.sqrt(r.P_diag[at, :, INV_T2]) / theta**2, r.weights[at])
    return std / r.T2[at], float(np.abs(r.T2[at:] / d.T2 - 1).max())


def cell(args) -> list[float]:
    """One recording: the bounds at 4 s (Tc identified, each load model; Tc known, a random walk
    of the load), then the filters' own standard deviation and largest error."""
    controller, profile, T2_factor, Tc_factor = args
    Tc = Tc_factor * TC
    d, y = drive(T2_factor * T2N, DURATION, NOISE, SEED, controller, profile, Tc)
    at = int(round(AT / TS))
    bounds = [bound(d, Tc, True, *model)[at] for model in LOAD_MODELS.values()]
    bounds.append(bound(d, Tc, False, *LOAD_MODELS["a random walk of the load"])[at])
    return bounds + list(filters(d, y, Tc))


def main() -> None:
    cells = [(c, p, f, g) for c, p in DRIVES.values() for f in TRUE_T2 for g in TC_FACTORS]
    with ProcessPoolExecutor(2) as pool:
        results = np.array(list(pool.map(cell, cells))).reshape(len(DRIVES), len(TRUE_T2), len(TC_FACTORS), -1)
    print("In % of T2: standard deviations at 4 s and, last, the largest error from 4 s on (the smallest-largest"
          " over true Tc 0.6-1.6 x the assumed):")
    print()
    print("| recording | " + " | ".join(f"bound: {m}" for m in LOAD_MODELS)
          + " | the same, Tc known | the filters' own"
          " | their largest error from 4 s |")
    print("|---|" + "---|" * (len(LOAD_MODELS) + 3))
    for i, name in enumerate(DRIVES):
        for j, factor in enumerate(TRUE_T2):
            values = 100 * results[i, j]
            spans = [f"{values[:, m].min():.2f}" if f"{values[:, m].min():.2f}" == f"{values[:, m].max():.2f}"
                     else f"{values[:, m].min():.2f}–{values[:, m].max():.2f}" for m in range(values.shape[1])]
            print(f"| {name}, T2 = {factor:g} T2N | " + " | ".join(spans) + " |")


def first_convergence(i: int) -> tuple[float, float, float, float, float]:
    """Run ``i`` of ``changes.py`` before its change: (T2 in T2N, T2's largest error from 0.7 s
    to the change, its time, the bounds there under the filters' noise model and for a load
    drifting slowly)."""
    before, after, at, controller = changes.drawn(i)
    d, y = drive(before * T2N, changes.DURATION, NOISE, changes.SEED + i, controller, "reversals",
                 change=(at, after * T2N))
    error = np.abs(changes.Trial().estimator(y).run(d.me, y).T2 / (before * T2N) - 1)
    k = int(np.argmax(np.where((d.time >= 0.7) & (d.time < at - 1e-9), error, -1.0)))
    return (before, float(error[k]), float(d.time[k]),
            *(float(bound(d, TC, False, *LOAD_MODELS[m], samples=k + 1)[k]) for m in ("a random walk of the load",
                                                                                       "the load drifting slowly")))


def first_convergence_table(runs: int = 240) -> None:
    with ProcessPoolExecutor(2) as pool:
        rows = np.array(list(pool.map(first_convergence, range(runs))))
    off = rows[rows[:, 1] > 0.02]
    print(f"{len(off)} of {runs} runs more than 2 % off from 0.7 s (T2 {off[:, 0].min():.1f}-{off[:, 0].max():.1f} T2N, "
          f"at most {100 * off[:, 1].max():.1f} %, at {off[:, 2].min():.2f}-{off[:, 2].max():.2f} s); the bound of T2 "
          f"there: {100 * off[:, 3].min():.2f}-{100 * off[:, 3].max():.2f} % under the filters' noise model, "
          f"{100 * off[:, 4].min():.2f}-{100 * off[:, 4].max():.2f} % for a load drifting slowly; over all "
          f"{runs} runs the largest error is {np.median(rows[:, 1] / rows[:, 3]):.2f} x the first bound (median)")


if __name__ == "__main__":
    from published import recorded

    with recorded(__file__):
        if sys.argv[1:] == ["--first-convergence"]:
            first_convergence_table()
        else:
            main()
