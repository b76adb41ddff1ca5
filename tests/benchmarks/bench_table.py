"""The speed table of docs/benchmarks.md: every figure against its reference, in one run.

    python tests/benchmarks/bench_table.py [--hours 1] [--claims]

Prints a Markdown table (the machine it ran on first) from the functions of the other
benchmark scripts: the loop against a bare fmpy loop, `cosim run` and `cosim sweep` against
the floor ``python -c "import numpy, fmpy"``, an hour of test 4 (writing, and the whole
command against its loop), ``MNEKF.step`` against the kernel looped in C, and with
``--claims`` the CPU-seconds per case of the claims map (4608 cases, some minutes).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parents[1]))

import bench_estimators  # noqa: E402
import bench_run_loop  # noqa: E402
import bench_sweep  # noqa: E402
from reference import ROOT  # noqa: E402


def machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() \
        else platform.processor()
    import fmpy
    import numpy

    return (f"{os.cpu_count()} cores of {cpu}, {platform.system()} {platform.release()}, Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, fmpy {fmpy.__version__}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0, help="simulated hours of the long run")
    parser.add_argument("--claims", action="store_true", help="also the claims map's CPU-seconds per case")
    args = parser.parse_args()
    rows = []
    # first, on a machine not yet warmed by the studies; the C loop and the API in five rounds
    # in turn, the best of each; the joint and detection figures medians of 15: a step is a few µs
    for n, (api, limit) in bench_estimators.step_figures().items():
        rows.append((f"`MNEKF.step`, n = {n}, public API / the kernel looped in C (best of 5 rounds)",
                     f"{api:.2f} µs / {limit:.2f} µs",
                     api / limit, "≤ 2.5"))
    u, y = bench_estimators.step_data()
    for n, (alone, joint) in bench_estimators.joint_figures(u, y, repeats=15).items():
        rows.append((f"`MNEKF.step` with `identify: [T2, Tc]`, n = {n} / the T2-only step",
                     f"{joint:.2f} µs / {alone:.2f} µs", joint / alone, "≤ 2"))
    for n, (off, on) in bench_estimators.detection_figures(u, y, repeats=15).items():
        rows.append((f"`MNEKF.step` with `changes: detect`, n = {n} / the step without",
                     f"{on:.2f} µs / {off:.2f} µs", on / off, ""))
    loop = bench_run_loop.loop_figures()
    rows.append(("test4 loop with the MNEKF / bare fmpy loop (best of 7 rounds)", f"{loop['mnekf']:.1f} µs / "
                 f"{loop['bare']:.1f} µs per step", loop["mnekf"] / loop["bare"], "≤ 1.0"))
    command = bench_run_loop.command_figures()
    rows.append(("`cosim run scenarios/test4.yaml` / floor (medians of 5)",
                 f"{command['run']:.2f} s / {command['floor']:.2f} s", command["run"] / command["floor"], "≤ 3"))
    sweep = bench_sweep.sweep_figures()
    rows.append(("`cosim sweep scenarios/extended.yaml`, fresh folder / floor (medians of 3)",
                 f"{sweep['command']:.2f} s / {sweep['floor']:.2f} s", sweep["command"] / sweep["floor"], "≤ 8"))
    hour = bench_run_loop.hour_figures(args.hours)
    rows.append((f"writing CSV + MAT of {args.hours:g} simulated hour(s) of test4 ({hour['files_MiB']:.0f} MiB)",
                 f"{hour['writing']:.1f} s", None, "≤ 5 s per hour"))
    rows.append(("the same run, whole command with figures / its loop", f"{hour['whole']:.1f} s / "
                 f"{hour['whole_loop']:.1f} s", hour["whole"] / hour["whole_loop"], "≤ 2"))
    if args.claims:
        claims = bench_sweep.cpu_per_case(ROOT / "scenarios" / "claims.yaml")
        rows.append((f"claims map, CPU-s per case ({claims['cases']} cases, --workers 2)",
                     f"{claims['cpu_per_case']:.4f} CPU-s", None, "≤ 0.016"))
    print(f"Measured on {machine()}.\n")
    print("| figure | measured | ratio | target |\n|---|---|---|---|")
    for figure, measured, ratio, target in rows:
        print(f"| {figure} | {measured} | {'' if ratio is None else f'{ratio:.2f}'} | {target} |")


if __name__ == "__main__":
    main()
