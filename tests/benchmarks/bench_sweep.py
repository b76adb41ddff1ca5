"""Benchmark: `cosim sweep scenarios/extended.yaml` with 1 and 2 workers (prints figures).

    python tests/benchmarks/bench_sweep.py

For each worker count: the wall time of the whole command as a user runs it (cluster
start included), the runs per second, and the peak resident memory of the worker
processes (read from the workers at the end through Dask).
"""

from __future__ import annotations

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


def main() -> None:
    from dask.distributed import Client, LocalCluster

    from cosim.studies.sweep import run_sweep

    study = ROOT / "scenarios" / "extended.yaml"
    print(f"{'workers':>7} {'command [s]':>12} {'sweep [s]':>10} {'runs':>5} {'runs/s':>7} {'worker peak RSS [MiB]':>22}")
    for workers in (1, 2):
        folder = Path(tempfile.mkdtemp())
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", str(study), "--out", str(folder / "cli"),
                        "--workers", str(workers)], check=True, capture_output=True, cwd=ROOT)
        command = time.perf_counter() - start
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                result = run_sweep(study, out=folder / "api", scheduler=cluster.scheduler_address)
                peaks = client.run(worker_peak_kib)
        peak = max(peaks.values()) / 1024
        print(f"{workers:>7} {command:12.2f} {result.wall_time:10.2f} {result.executed:>5} "
              f"{result.executed / result.wall_time:7.1f} {peak:22.0f}")
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
