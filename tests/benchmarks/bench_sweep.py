"""Benchmark: `cosim sweep scenarios/extended.yaml` as users run it, and with 1 and 2 workers.

    python tests/benchmarks/bench_sweep.py [--repeats R] [--study scenarios/claims.yaml]
    python tests/benchmarks/bench_sweep.py --cpu scenarios/claims.yaml     # CPU-seconds per case
    python tests/benchmarks/bench_sweep.py --scale 100000                  # 10^5 cases on a cluster

``--study`` benchmarks another study the same way (the claims map: 4608 cases). ``--cpu``
runs a study once with ``--workers 2`` and once on an external scheduler (a cluster of two
workers started by the script, ``--scheduler``) and prints the CPU-seconds (user + system of
the command, its scheduler and its workers) per case.

``--scale N`` widens the claims map to at least N cases (a first axis of noise seeds over its
4,608 cases: 22 seeds for 10^5), runs the first two seeds' cases serially (``--workers 0
--limit``) and every case on a loopback cluster started as the docs' "On a cluster" has it (a
``dask scheduler`` and a ``dask worker --nworkers 2 --nthreads 1`` with the docs' Dask
configuration, the client ``--scheduler`` its scheduler file), and prints the CPU-seconds per
case of each (the cluster's: the command, the scheduler and the workers, from the sweep's
start to its end), their ratio, and whether the cluster's first rows are the serial ones byte
for byte.

The whole command, each time into a fresh folder, is also given as a ratio to the floor
``python -c "import numpy, fmpy"`` started the same way (:mod:`reference`).

For the default (no ``--workers``: serial when the study is smaller than a cluster's
start-up) and for 1 and 2 Dask workers: the wall time of the whole command (cluster start
and report included; median of R runs), the runs per second of the sweep itself, and for
the Dask rows the peak resident memory of the worker processes (read through Dask).
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import psutil
import yaml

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


# The docs' Dask configuration of a worker machine ("Studies", on a cluster).
DASK_CONFIG = {"distributed": {"nanny": {"pre-spawn-environ": {"MALLOC_TRIM_THRESHOLD_": None}}}}


def scaled_study(cases: int, folder: Path) -> tuple[Path, int, int]:
    """The claims map under a first axis of noise seeds, enough of them for ``cases``: the
    study file, its cases, and the cases of one seed (the first axis varies slowest)."""
    claims = yaml.safe_load((ROOT / "scenarios" / "claims.yaml").read_text())
    per_seed = math.prod(len(values) for values in claims["axes"].values())
    seeds = max(2, math.ceil(cases / per_seed))
    study = {"name": f"claims_{seeds}_seeds", "base": str(ROOT / "scenarios" / "paper" / "claims_base.yaml"),
             "axes": {"noise.seed": list(range(1, seeds + 1)), **claims["axes"]},
             # the ledger measured in the docs, and the one whose bytes are compared (above
             # 100,000 cases `auto` writes Parquet parts)
             "outputs": {"results": "csv"}}
    path = folder / "study.yaml"
    path.write_text(yaml.safe_dump(study, sort_keys=False))
    return path, seeds * per_seed, per_seed


def _tree_cpu(processes: list[psutil.Popen]) -> float:
    """CPU-seconds (user + system) of ``processes`` and their live descendants."""
    total = 0.0
    for process in processes:
        for member in [process, *process.children(recursive=True)]:
            try:
                times = member.cpu_times()
            except psutil.NoSuchProcess:
                continue
            total += times.user + times.system
    return total


def loopback_cluster(folder: Path, workers: int = 2) -> tuple[str, list[psutil.Popen]]:
    """A scheduler and a worker command with ``workers`` processes, started as the docs have it;
    the scheduler file, once the workers have joined, and the processes."""
    from dask.distributed import Client

    (folder / "dask").mkdir()
    (folder / "dask" / "distributed.yaml").write_text(yaml.safe_dump(DASK_CONFIG))
    environment = {k: v for k, v in os.environ.items() if k != "MALLOC_TRIM_THRESHOLD_"}
    environment["DASK_CONFIG"] = str(folder / "dask")
    scheduler_file = str(folder / "scheduler.json")
    dask = str(Path(sys.executable).with_name("dask"))
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": environment}
    processes = [psutil.Popen([dask, "scheduler", "--scheduler-file", scheduler_file, "--no-dashboard"], **quiet)]
    while not Path(scheduler_file).is_file():
        time.sleep(0.1)
    processes.append(psutil.Popen([dask, "worker", "--scheduler-file", scheduler_file, "--nworkers", str(workers),
                                   "--nthreads", "1"], **quiet))
    with Client(scheduler_file=scheduler_file, set_as_default=False) as client:
        client.wait_for_workers(workers, timeout=120)
    return scheduler_file, processes


def at_scale(cases: int) -> None:
    """The claims map widened to ``cases``: serially on two seeds, on a loopback cluster to the end."""
    folder = Path(tempfile.mkdtemp())
    study, total, per_seed = scaled_study(cases, folder)
    serial_cases = 2 * per_seed
    print(f"the claims map over {total // per_seed} noise seeds: {total:,} cases")
    wall, cpu = timed(cosim("sweep", study, "--out", folder / "serial", "--workers", 0, "--limit", serial_cases))
    serial = cpu / serial_cases
    print(f"serial (--workers 0 --limit {serial_cases}): {wall:.0f} s wall, {cpu:.1f} CPU-s, "
          f"{serial:.4f} CPU-s a case")
    scheduler_file, processes = loopback_cluster(folder)
    try:
        before = _tree_cpu(processes)
        wall, command = timed(cosim("sweep", study, "--out", folder / "cluster", "--scheduler", scheduler_file))
        cluster = _tree_cpu(processes) - before
    finally:
        for process in processes:
            process.terminate()
        for process in processes:
            process.wait(30)
    per_case = (command + cluster) / total
    print(f"loopback cluster (dask scheduler, dask worker --nworkers 2 --nthreads 1): {total:,} cases in "
          f"{wall:.0f} s wall, {command + cluster:.0f} CPU-s (the command {command:.0f}, scheduler and workers "
          f"{cluster:.0f}), {per_case:.4f} CPU-s a case: {per_case / serial:.2f}x the serial run's")
    with open(folder / "serial" / "sweep.csv", "rb") as ours, open(folder / "cluster" / "sweep.csv", "rb") as theirs:
        first = [line for _, line in zip(range(serial_cases + 1), theirs)]
        print(f"the cluster's first {serial_cases} rows are the serial run's byte for byte: "
              f"{first == ours.readlines()}")
    shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    from dask.distributed import Client, LocalCluster

    from cosim.studies.sweep import run_sweep

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--study", default="scenarios/extended.yaml", help="study file (default scenarios/extended.yaml)")
    parser.add_argument("--cpu", metavar="STUDY", help="only the CPU-seconds per case of STUDY on 2 workers")
    parser.add_argument("--scale", type=int, metavar="N",
                        help="the claims map widened to N cases: serial against a loopback cluster")
    args = parser.parse_args()
    if args.scale:
        at_scale(args.scale)
        return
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
