"""Benchmark: `cosim sweep scenarios/extended.yaml` as users run it, and with 1 and 2 workers.

    python tests/benchmarks/bench_sweep.py [--repeats R] [--study scenarios/claims.yaml]

``--study`` benchmarks another study the same way (the claims map: 4608 cases).

For the default (no ``--workers``: serial when the study is smaller than a cluster's
start-up) and for 1 and 2 Dask workers: the wall time of the whole command (cluster start
and report included; median of R runs), the runs per second of the sweep itself, and for
the Dask rows the peak resident memory of the worker processes (read through Dask).
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def worker_peak_kib() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def command_seconds(study: Path, workers: int | None, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        folder = Path(tempfile.mkdtemp())
        extra = [] if workers is None else ["--workers", str(workers)]
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", str(study), "--out", str(folder), *extra],
                       check=True, capture_output=True, cwd=ROOT)
        times.append(time.perf_counter() - start)
        shutil.rmtree(folder, ignore_errors=True)
    return sorted(times)[len(times) // 2]


def main() -> None:
    from dask.distributed import Client, LocalCluster

    from cosim.studies.sweep import run_sweep

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--study", default="scenarios/extended.yaml", help="study file (default scenarios/extended.yaml)")
    args = parser.parse_args()
    study = (ROOT / args.study).resolve()
    print(f"{study.relative_to(ROOT)}, medians of {args.repeats}")
    print(f"{'workers':>8} {'command [s]':>12} {'sweep [s]':>10} {'runs':>5} {'runs/s':>7} {'worker peak RSS [MiB]':>22}")
    folder = Path(tempfile.mkdtemp())
    result = run_sweep(study, out=folder / "default", progress=False)
    where = "(in process)" if result.detail.find("serial") >= 0 else "(local cluster)"
    print(f"{'default':>8} {command_seconds(study, None, args.repeats):12.2f} {result.wall_time:10.2f} "
          f"{result.executed:>5} {result.executed / result.wall_time:7.1f} {where:>22}")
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
