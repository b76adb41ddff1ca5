"""Benchmark: cost of one MNEKF step against n FilterPy EKFs (prints figures).

    python tests/benchmarks/bench_estimators.py [--samples N]

For n = 1, 2, 3, 6, 12 members: microseconds per online ``MNEKF.step`` (the bank is
batched, one set of array operations per sample), microseconds per step of n FilterPy
``ExtendedKalmanFilter`` objects fed the same model and data in a Python loop, and the
replay path ``MNEKF.run`` batched over 64 runs (microseconds per run-sample). All in this
one process, on the same data.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from synthetic import T2N, simulate  # noqa: E402

from estimators import MNEKF, FilterConfig  # noqa: E402


def filterpy_filters(config: FilterConfig, initial_T2: np.ndarray):
    from filterpy.kalman import ExtendedKalmanFilter

    filters = []
    for T2 in initial_T2:
        ekf = ExtendedKalmanFilter(dim_x=5, dim_z=1)
        ekf.x = np.array([0, 0, 0, 0, 1 / T2])
        ekf.P = np.array(config.P0)
        ekf.Q = np.array(config.Q)
        ekf.R = np.array([[config.R]])
        filters.append(ekf)
    return filters


def time_filterpy(config, initial_T2, u, y) -> float:
    model = config.model
    H = np.array([[1.0, 0, 0, 0, 0]])
    filters = filterpy_filters(config, initial_T2)
    hj, hx = (lambda x: H), (lambda x: x[:1])
    start = time.perf_counter()
    for k in range(len(u)):
        z = np.array([y[k]])
        for ekf in filters:
            ekf.update(z, HJacobian=hj, Hx=hx)
            ekf.x, ekf.F = model.transition(ekf.x, u[k])
            ekf.P = ekf.F @ ekf.P @ ekf.F.T + ekf.Q
    return (time.perf_counter() - start) / len(u)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    args = parser.parse_args()
    data = simulate(3 * T2N, args.samples * 0.005)
    u, y = data.me[: args.samples], data.measured_w1(0.002, seed=1)[: args.samples]
    config = FilterConfig()
    runs = 64
    U, Y = np.tile(u[:, None], (1, runs)), np.tile(y[:, None], (1, runs))
    print(f"{'n':>3} {'MNEKF.step [us]':>16} {'vs n=1':>7} {'n FilterPy [us]':>16} {'speed-up':>9} {'replay x64 [us/run-sample]':>27}")
    base = None
    for n in (1, 2, 3, 6, 12):
        initial = np.linspace(6.5, 0.5, n) * T2N if n > 1 else np.array([0.5 * T2N])
        estimator = MNEKF(config, initial)
        start = time.perf_counter()
        for k in range(len(u)):
            estimator.step(u[k], y[k])
        ours = (time.perf_counter() - start) / len(u)
        base = base or ours
        theirs = time_filterpy(config, initial, u, y)
        start = time.perf_counter()
        estimator.run(U[:500], Y[:500])
        replay = (time.perf_counter() - start) / (500 * runs)
        print(f"{n:>3} {ours * 1e6:16.1f} {ours / base:7.2f} {theirs * 1e6:16.1f} {theirs / ours:8.1f}x {replay * 1e6:27.2f}")


if __name__ == "__main__":
    main()
