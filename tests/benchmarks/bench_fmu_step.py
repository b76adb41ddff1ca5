"""Benchmark: cost of stepping fmus/TwoMassDrive.fmu through fmpy (prints figures).

    python tests/benchmarks/bench_fmu_step.py [--steps N]

Reports the microseconds per 5 ms fmi2DoStep alone and per bare master-loop iteration
(setReal of two inputs + doStep + getReal of four outputs), for the default internal RK4
step and two others, all measured in this one process.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

FMU = Path(__file__).resolve().parents[2] / "fmus" / "TwoMassDrive.fmu"


def measure(directory, description, steps: int, internal_step: float | None):
    vr = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU2Slave(
        guid=description.guid,
        unzipDirectory=directory,
        modelIdentifier=description.coSimulation.modelIdentifier,
        instanceName="bench",
    )
    slave.instantiate()
    if internal_step is not None:
        slave.setReal([vr["internalStepSize"]], [internal_step])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    inputs = [vr["wRef"], vr["mL"]]
    outputs = [vr["w1"], vr["w2"], vr["ms"], vr["me"]]
    h = 0.005
    slave.setReal(inputs, [1.0, 0.3])
    start = time.perf_counter()
    for k in range(steps):
        slave.doStep(k * h, h)
    do_step = (time.perf_counter() - start) / steps
    start = time.perf_counter()
    for k in range(steps, 2 * steps):
        slave.setReal(inputs, [1.0 if (k // 600) % 2 else -1.0, 0.3])
        slave.doStep(k * h, h)
        slave.getReal(outputs)
    loop = (time.perf_counter() - start) / steps
    slave.terminate()
    slave.freeInstance()
    return do_step, loop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    description = read_model_description(str(FMU))
    directory = extract(str(FMU))
    try:
        print(f"{'internal step [s]':>17} {'sub-steps':>9} {'doStep [us]':>12} {'loop [us]':>10}")
        for internal in (None, 1e-4, 1e-3):
            label = "2.5e-4 (default)" if internal is None else f"{internal:g}"
            sub = round(0.005 / (internal or 2.5e-4))
            do_step, loop = measure(directory, description, args.steps, internal)
            print(f"{label:>17} {sub:>9} {do_step * 1e6:12.2f} {loop * 1e6:10.2f}")
    finally:
        shutil.rmtree(directory, ignore_errors=True)


if __name__ == "__main__":
    main()
