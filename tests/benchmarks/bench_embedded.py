"""Benchmark: the embedded export on Cortex-M, bare-metal under QEMU.

    python tests/benchmarks/bench_embedded.py [SCENARIO]

For ``scenarios/identify.yaml`` (or SCENARIO) with n = 1, 3, 6 members, its change detection
on (as shipped) and off, exported in double for a Cortex-M7 (mps2-an500) and in float for a
Cortex-M7 and a Cortex-M4F (mps2-an386), stepped over the template's 8 s run (1601 samples):

- instructions a step, the mean and the worst, counted by a QEMU TCG plugin
  (tests/benchmarks/qemu_insn.c, built here with the host's cc) between two marker calls
  around each step, the markers' own cost taken off;
- the export's text (code and constants, with what it pulls from newlib's libc and libm),
  data and bss in the linked image (the linker's map, the harness and its samples left out);
- the stack the steps used (tests/c/cortex_m/harness.c paints it before them);
- the share of a 5 ms sample at 168 MHz (M4F) and 400 MHz (M7), at one cycle per
  instruction: a lower bound (loads, divisions and square roots take more cycles, a
  zero-wait-state memory fewer stalls), to be scaled by the target's measured CPI.

QEMU counts instructions, not cycles: the counts are exact and the same on any host.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests"))

import cortex_m  # noqa: E402
from cosim.export.embedded import generate, write  # noqa: E402
from cosim.scenario import load_scenario  # noqa: E402
from cosim.studies.sweep import simulate_trajectory  # noqa: E402

PLUGIN = Path(__file__).resolve().parent / "qemu_insn.c"
CLOCK = {"M4F float": 168e6, "M7 float": 400e6, "M7 double": 400e6}
SAMPLE = 0.005  # s


def plugin(folder: Path) -> Path:
    library = folder / "qemu_insn.so"
    subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-o", library, PLUGIN], check=True)
    return library


def members(n: int, template: list, T2N: float) -> list:
    """The template's initial T2 (s) for its own n, else n spread as the estimator benchmarks do."""
    if n == len(template):
        return list(template)
    return [float(v) * T2N for v in (np.linspace(6.5, 0.5, n) if n > 1 else [2.0])]


def measure(spec, Ts, precision: str, target: str, me, w1, folder: Path, library: Path) -> dict:
    export = write(generate(spec, Ts, precision), folder / "export")
    elf = cortex_m.build(export, target, cortex_m.as_real(me, precision), cortex_m.as_real(w1, precision),
                         folder / "image", bench=True)
    marks = cortex_m.symbols(elf)
    text = cortex_m.run(elf, target, plugin=[str(library), f"begin={marks['mnekf_bench_begin']:#x}",
                                             f"end={marks['mnekf_bench_end']:#x}"])
    fields = dict(zip(*[iter(text.split())] * 2))
    return {"mean": float(fields["mean"]), "worst": int(fields["worst"]), "stack": int(fields["stack"]),
            **cortex_m.footprint(folder / "image" / "image.map")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "identify.yaml"))
    args = parser.parse_args()
    if cortex_m.missing():
        print(cortex_m.missing())
        return 2
    path = Path(args.scenario)
    scenario, _ = load_scenario(path)
    base = scenario.estimators[0]
    template = list(base.initial_T2)
    columns = simulate_trajectory(str(path), {})
    me, w1 = columns["me"], columns["w1_measured"]
    print(f"{path.name}: {len(me)} samples; instructions a step (mean / worst), the export's text, data "
          f"and bss, the steps' stack; share of a {SAMPLE * 1e3:g} ms sample at one cycle per instruction")
    print()
    print("| changes | n | target | instructions | worst | text | data | bss | stack | share |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        library = plugin(Path(scratch))
        for changes in ("detect", "off"):
            for n in (1, 3, 6):
                spec = base.model_copy(update={"initial_T2": members(n, template, scenario.T2N), "changes": changes})
                for target in cortex_m.TARGETS:
                    precision = cortex_m.TARGETS[target][2]
                    folder = Path(scratch) / f"{changes}{n}{target.replace(' ', '')}"
                    r = measure(spec, scenario.step, precision, target, me, w1, folder, library)
                    share = r["worst"] / CLOCK[target] / SAMPLE
                    print(f"| {changes} | {n} | {target} | {r['mean']:.0f} | {r['worst']} | {r['text']} | "
                          f"{r['data']} | {r['bss']} | {r['stack']} | {100 * share:.2f} % at "
                          f"{CLOCK[target] / 1e6:g} MHz |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
