"""Benchmark: one online MNEKF step, native and numpy, against n FilterPy EKFs and the C limit.

    python tests/benchmarks/bench_estimators.py [--samples N] [--repeats R]

For the discretisations zoh (what the scenarios use) and euler (the paper's Eq. 9) and
n = 1, 3, 6, 12 members, microseconds per sample (median of R repeats after a warm-up):

- ``MNEKF.step`` through the public API (returns an ``Estimate``), native kernel and
  numpy reference;
- the kernel looped in C without Python (``bench_kernel.c``, compiled here with the
  flags of the extension): the C limit, and the native step's ratio to it;
- n FilterPy ``ExtendedKalmanFilter`` objects in a Python loop, given hand-written
  transitions and Jacobians (Eq. 9 for euler; the closed-form ZOH of one filter for zoh):
  FilterPy's best case; and the speed-up of the native step over them;
- the replay ``MNEKF.run`` batched over 64 runs (µs per run-sample), native;
- the joint identification (``identify: [T2, Tc]``, six states, zoh) against the T2-only
  step, both through the public API, native, and their ratio;
- the step with change detection (``changes: detect``, the default of the scenarios'
  estimators) against the step without, both through the public API, native, zoh;
- the step with an encoder's speed and a delay of 2 samples (``estimators.inputs``) against the
  T2-only step, and the search of ``delay: auto`` (4 candidates) and of both ``auto`` (40),
  through the public API, native, zoh.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))
from synthetic import T2N, simulate  # noqa: E402

from estimators import MNEKF, ChangeDetection, FilterConfig  # noqa: E402
from estimators.native.build import COMPILE_ARGS  # noqa: E402
from estimators.zoh_closed_form import zoh_blocks  # noqa: E402

SIZES = (1, 3, 6, 12)


def median_time(function, samples: int, repeats: int) -> float:
    """Median over ``repeats`` of the seconds per sample of ``function()``, after one warm-up call."""
    function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) / samples)
    return float(np.median(times))


def filterpy_step_functions(config: FilterConfig):
    """Hand-written ``(x, u) -> (x_next, F)`` for one filter, as a FilterPy user writes it."""
    T1, Tc, Ts = config.T1, config.Tc, config.Ts

    def euler(x, u):
        w1, w2, ms, mL, theta = x
        F = np.eye(5)
        F[0, 2] = -Ts / T1
        F[1, 2], F[1, 3], F[1, 4] = Ts * theta, -Ts * theta, Ts * (ms - mL)
        F[2, 0], F[2, 1] = Ts / Tc, -Ts / Tc
        return np.array([w1 + Ts / T1 * (u - ms), w2 + Ts * theta * (ms - mL), ms + Ts / Tc * (w1 - w2), mL, theta]), F

    def zoh(x, u):
        phi, dphi = zoh_blocks(x[4], T1, Tc, Ts)
        z = np.array([x[0], x[1], x[2], x[3], u])
        F = np.eye(5)
        F[:3, :4] = phi[:, :4]
        F[:3, 4] = dphi @ z
        return np.concatenate([phi @ z, x[3:]]), F

    return {"euler": euler, "zoh": zoh}[config.discretisation]


def filterpy_time(config, initial, u, y, repeats) -> float:
    from filterpy.kalman import ExtendedKalmanFilter

    transition = filterpy_step_functions(config)
    H = np.array([[1.0, 0, 0, 0, 0]])
    hj, hx = (lambda x: H), (lambda x: x[:1])

    def loop():
        filters = []
        for T2 in initial:
            ekf = ExtendedKalmanFilter(dim_x=5, dim_z=1)
            ekf.x, ekf.P, ekf.Q, ekf.R = np.array([0, 0, 0, 0, 1 / T2]), np.array(config.P0), np.array(config.Q), np.array([[config.R]])
            filters.append(ekf)
        for k in range(len(u)):
            z = np.array([y[k]])
            for ekf in filters:
                ekf.update(z, HJacobian=hj, Hx=hx)
                ekf.x, ekf.F = transition(ekf.x, u[k])
                ekf.P = ekf.F @ ekf.P @ ekf.F.T + ekf.Q

    return median_time(loop, len(u), repeats)


def c_limits(rounds: int = 1, between=None) -> list[dict]:
    """``rounds`` runs of the C harness, each ``{(discretisation, n): µs}`` (compiled once;
    ``between()`` is called after each run), or [] without a compiler."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return []
    native = ROOT / "estimators" / "native"
    runs = []
    with tempfile.TemporaryDirectory() as folder:
        binary = Path(folder) / "bench_kernel"
        subprocess.run([compiler, *COMPILE_ARGS, f"-I{native}", str(HERE / "bench_kernel.c"), str(native / "kernel.c"),
                        "-lm", "-o", str(binary)], check=True)
        for _ in range(rounds):
            text = subprocess.run([str(binary)], check=True, capture_output=True, text=True).stdout
            runs.append({(d, int(n)): float(us) for d, n, us in (line.split() for line in text.splitlines())})
            if between is not None:
                between()
    return runs


def joint_figures(u, y, repeats: int, sizes=(1, 3, 6)) -> dict:
    """``{n: (T2-only µs, joint µs)}`` per ``MNEKF.step`` through the public API, native, zoh."""
    alone, joint = FilterConfig(), FilterConfig(identify=("T2", "Tc"))
    return {n: (online_step_us(alone, initial_T2(n), u, y, "native", repeats),
                online_step_us(joint, initial_T2(n), u, y, "native", repeats)) for n in sizes}


def detection_figures(u, y, repeats: int, sizes=(1, 3, 6)) -> dict:
    """``{n: (µs without, µs with change detection)}`` per ``MNEKF.step`` through the public
    API, native, zoh (the data converge within a second: the test runs for the rest)."""
    config = FilterConfig()
    return {n: (online_step_us(config, initial_T2(n), u, y, "native", repeats),
                online_step_us(config, initial_T2(n), u, y, "native", repeats, ChangeDetection())) for n in sizes}


def input_figures(u, y, repeats: int, sizes=(1, 3, 6)) -> dict:
    """``{n: (T2-only µs, encoder and delay 2 µs, delay: auto µs, both auto µs)}`` per step through
    the public API, native, zoh."""
    from estimators import InputSearch
    from estimators.input_search import DELAYS, LAGS

    def searched(n, lags):
        def make(delay, lag):
            return MNEKF(FilterConfig(delay=delay, torque_lag=lag), initial_T2(n), backend="native")

        def online():
            search = InputSearch(make, DELAYS, lags, name="MNEKF")
            for k in range(len(u)):
                search.step(u[k], y[k])

        return median_time(online, len(u), repeats) * 1e6

    plain, late = FilterConfig(), FilterConfig(speed="averaged", delay=2)
    return {n: (online_step_us(plain, initial_T2(n), u, y, "native", repeats),
                online_step_us(late, initial_T2(n), u, y, "native", repeats),
                searched(n, (0.0,)), searched(n, LAGS)) for n in sizes}


def online_step_us(config: FilterConfig, initial, u, y, backend: str, repeats: int, changes=None) -> float:
    """µs per ``MNEKF.step`` through the public API (a fresh estimator each repeat)."""
    def online():
        estimator = MNEKF(config, initial, backend=backend, changes=changes)
        for k in range(len(u)):
            estimator.step(u[k], y[k])

    return median_time(online, len(u), repeats) * 1e6


def initial_T2(n: int) -> np.ndarray:
    return np.linspace(6.5, 0.5, n) * T2N if n > 1 else np.array([0.5 * T2N])


def step_data(samples: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """The torque and the measured speed every step benchmark replays."""
    data = simulate(3 * T2N, samples * 0.005)
    return data.me[:samples], data.measured_w1(0.002, seed=1)[:samples]


def step_figures(samples: int = 2000, rounds: int = 5, sizes=(1, 3, 6)) -> dict:
    """``{n: (public API µs, C loop µs)}`` of the closed-form ZOH MNEKF the scenarios use:
    ``rounds`` rounds of the C harness and of three repeats through the API in turn, the best
    round of each (a shared machine's busy minutes then slow both, not one)."""
    u, y = step_data(samples)
    config, api = FilterConfig(), {n: [] for n in sizes}

    def through_the_api():
        for n in sizes:
            api[n].append(online_step_us(config, initial_T2(n), u, y, "native", 3))

    limits = c_limits(rounds, between=through_the_api)
    if not limits:
        through_the_api()
    return {n: (min(api[n]), min((r.get(("zoh", n), float("nan")) for r in limits), default=float("nan")))
            for n in sizes}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    u, y = step_data(args.samples)
    runs = 64
    U, Y = np.tile(u[:500, None], (1, runs)), np.tile(y[:500, None], (1, runs))
    limits = next(iter(c_limits()), {})
    print(f"median of {args.repeats} repeats after a warm-up, {args.samples} samples, µs per sample")
    print(f"{'disc':>5} {'n':>3} {'native':>8} {'numpy':>8} {'C limit':>8} {'native/C':>9} {'FilterPy':>9} "
          f"{'FilterPy/native':>16} {'replay x64':>11}")
    for discretisation in ("zoh", "euler"):
        config = FilterConfig(discretisation=discretisation)
        for n in SIZES:
            initial = initial_T2(n)
            steps = {backend: online_step_us(config, initial, u, y, backend, args.repeats)
                     for backend in ("native", "numpy")}
            theirs = filterpy_time(config, initial, u, y, args.repeats) * 1e6
            replay_estimator = MNEKF(config, initial, backend="native")
            replay = median_time(lambda: replay_estimator.run(U, Y), 500 * runs, args.repeats) * 1e6
            limit = limits.get((discretisation, n), float("nan"))
            print(f"{discretisation:>5} {n:>3} {steps['native']:8.2f} {steps['numpy']:8.1f} {limit:8.2f} "
                  f"{steps['native'] / limit:8.2f}x {theirs:9.1f} {theirs / steps['native']:15.0f}x {replay:11.3f}")
    print("\njoint identification (identify: [T2, Tc]), MNEKF.step through the API, native, zoh, µs per sample")
    print(f"{'n':>3} {'T2 only':>8} {'T2, Tc':>8} {'ratio':>6}")
    for n, (alone, joint) in joint_figures(u, y, args.repeats).items():
        print(f"{n:>3} {alone:8.2f} {joint:8.2f} {joint / alone:6.2f}")
    print("\nchange detection (changes: detect), MNEKF.step through the API, native, zoh, µs per sample")
    print(f"{'n':>3} {'off':>8} {'detect':>8} {'ratio':>6}")
    for n, (off, on) in detection_figures(u, y, args.repeats).items():
        print(f"{n:>3} {off:8.2f} {on:8.2f} {on / off:6.2f}")
    print("\nthe torque the filters take (estimators.inputs), MNEKF.step through the API, native, zoh, µs per sample")
    print(f"{'n':>3} {'T2 only':>8} {'encoder, delay 2':>17} {'ratio':>6} {'delay: auto':>12} {'both auto':>10}")
    for n, (alone, late, delay, both) in input_figures(u, y, args.repeats).items():
        print(f"{n:>3} {alone:8.2f} {late:17.2f} {late / alone:6.2f} {delay:12.1f} {both:10.1f}")


if __name__ == "__main__":
    main()
