"""Benchmark: `cosim sweep scenarios/extended.yaml` as users run it, and with 1 and 2 workers.

    python tests/benchmarks/bench_sweep.py [--repeats R] [--study scenarios/claims.yaml]
    python tests/benchmarks/bench_sweep.py --cpu scenarios/claims.yaml     # CPU-seconds per case

``--study`` benchmarks another study the same way (the claims map: 4608 cases). ``--cpu``
runs a study once with ``--workers 2`` and once on an external scheduler (a cluster of two
workers started by the script, ``--scheduler``) and prints the CPU-seconds (user + system of
the command, its scheduler and its workers) per case.

The whole command, each time into a fresh folder, is also given as a ratio to the floor
``python -c "import numpy, fmpy"`` started the same way (:mod:`reference`).

For the default (no ``--workers``: serial when the study is smaller than a cluster's
start-up) and for 1 and 2 Dask workers: the wall time of the whole command (cluster start
and report included; median of R runs), the runs per second of the sweep itself, and for
the Dask rows the peak resident memory of the worker processes (read through Dask).
"""

from __future__ import annotations

import argparse
import resource
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

import pandas as pd
import psutil

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from reference import cosim, floor_seconds, timed  # noqa: E402


def worker_peak_kib() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def command_seconds(study: Path, workers: int | None, repeats: int) -> float:
    """Median wall seconds of the whole command, each run into a fresh folder (after a warm-up)."""
    times = []
    for _ in range(repeats + 1):
        folder = Path(tempfile.mkdtemp())
        extra = [] if workers is None else ["--workers", workers]
        times.append(timed(cosim("sweep", study, "--out", folder, *extra))[0])
        shutil.rmtree(folder, ignore_errors=True)
    return statistics.median(times[1:])


def sweep_figures(study: Path = ROOT / "scenarios" / "extended.yaml", repeats: int = 3) -> dict:
    """The whole command as users run it and the floor, medians of ``repeats``."""
    return {"floor": floor_seconds(repeats), "command": command_seconds(study, None, repeats)}


def cpu_per_case(study: Path, workers: int = 2) -> dict:
    """CPU-seconds per case of one run of the study on ``workers`` Dask workers."""
    folder = Path(tempfile.mkdtemp())
    wall, cpu = timed(cosim("sweep", study, "--out", folder, "--workers", workers))
    cases = len(pd.read_csv(folder / "sweep.csv"))
    shutil.rmtree(folder, ignore_errors=True)
    return {"cases": cases, "wall": wall, "cpu": cpu, "cpu_per_case": cpu / cases}


def _cpu_seconds() -> float:
    times = psutil.Process().cpu_times()
    return times.user + times.system


def cpu_per_case_external(study: Path, workers: int = 2) -> dict:
    """The same on an external scheduler (``--scheduler``): a cluster with Dask's own worker
    settings started here; CPU of the command, the scheduler (this process) and the workers."""
    import logging

    from dask.distributed import Client, LocalCluster

    folder = Path(tempfile.mkdtemp())
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        before_workers, before_here = sum(client.run(_cpu_seconds).values()), _cpu_seconds()
        wall, command = timed(cosim("sweep", study, "--out", folder, "--scheduler", cluster.scheduler_address))
        spent = sum(client.run(_cpu_seconds).values()) - before_workers + _cpu_seconds() - before_here
    cases = len(pd.read_csv(folder / "sweep.csv"))
    shutil.rmtree(folder, ignore_errors=True)
    return {"cases": cases, "wall": wall, "cpu": command + spent, "cpu_per_case": (command + spent) / cases}


def main() -> None:
    from dask.distributed import Client, LocalCluster

    from cosim.studies.sweep import run_sweep

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--study", default="scenarios/extended.yaml", help="study file (default scenarios/extended.yaml)")
    parser.add_argument("--cpu", metavar="STUDY", help="only the CPU-seconds per case of STUDY on 2 workers")
    args = parser.parse_args()
    if args.cpu:
        for how, measure in (("--workers 2", cpu_per_case), ("--scheduler (2 workers started here)",
                                                              cpu_per_case_external)):
            figures = measure((ROOT / args.cpu).resolve())
            print(f"{args.cpu}, {how}: {figures['cases']} cases in {figures['wall']:.1f} s wall, "
                  f"{figures['cpu']:.1f} CPU-s, {figures['cpu_per_case']:.4f} CPU-s per case")
        return
    study = (ROOT / args.study).resolve()
    floor = floor_seconds(args.repeats)
    print(f"floor `python -c \"import numpy, fmpy\"`: {floor:.2f} s (median of {args.repeats})")
    print(f"{study.relative_to(ROOT)}, medians of {args.repeats}")
    print(f"{'workers':>8} {'command [s]':>12} {'sweep [s]':>10} {'runs':>5} {'runs/s':>7} {'worker peak RSS [MiB]':>22}")
    folder = Path(tempfile.mkdtemp())
    result = run_sweep(study, out=folder / "default", progress=False)
    where = "(in process)" if result.detail.find("serial") >= 0 else "(local cluster)"
    command = command_seconds(study, None, args.repeats)
    print(f"{'default':>8} {command:12.2f} {result.wall_time:10.2f} "
          f"{result.executed:>5} {result.executed / result.wall_time:7.1f} {where:>22}   "
          f"command / floor {command / floor:.1f}")
    for workers in (1, 2):
        command = command_seconds(study, workers, args.repeats)
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                result = run_sweep(study, out=folder / f"api{workers}", scheduler=cluster.scheduler_address,
                                   progress=False)
                peaks = client.run(worker_peak_kib)
        peak = max(peaks.values()) / 1024
        print(f"{workers:>8} {command:12.2f} {result.wall_time:10.2f} {result.executed:>5} "
              f"{result.executed / result.wall_time:7.1f} {peak:22.0f}")
    shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
