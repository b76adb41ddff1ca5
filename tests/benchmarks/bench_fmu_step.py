"""Benchmark: cost of stepping fmus/TwoMassDrive.fmu through fmpy (prints figures).

    python tests/benchmarks/bench_fmu_step.py [--steps N]

Reports the microseconds per 5 ms fmi2DoStep alone and per bare master-loop iteration
(setReal of two inputs + doStep + getReal of four outputs), for the default internal RK4
step and two others, all measured in this one process; then what one ``fmi2SetReal`` of two
values costs called three ways (medians of 5): fmpy's ``setReal``, fmpy's ctypes function
with its arguments prepared once, and the same function through a cffi pointer
(:mod:`cosim.fmi.fast_calls`, what the master's loop calls).
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from cosim.fmi import fast_calls  # noqa: E402

FMU = ROOT / "fmus" / "TwoMassDrive.fmu"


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


def call_costs(directory, description, calls: int, repeats: int = 5) -> dict:
    """µs per fmi2SetReal of two values: fmpy's method, its ctypes function with prepared
    arguments, the cffi pointer (medians of ``repeats``)."""
    vr = {v.name: v.valueReference for v in description.modelVariables}
    slave = FMU2Slave(guid=description.guid, unzipDirectory=directory,
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="calls")
    slave.instantiate()
    refs = [vr["wRef"], vr["mL"]]
    function = slave.dll.fmi2SetReal
    ctypes_args = (slave.component, (ctypes.c_uint32 * 2)(*refs), ctypes.c_size_t(2), (ctypes.c_double * 2)(1.0, 0.3))
    values = fast_calls.Values(refs)
    values.array[:] = [1.0, 0.3]
    pointer = fast_calls.pointer(function, "fmi2_values")
    cffi_args = (fast_calls.instance(slave.component), values.refs, values.count, values.buffer)
    ways = {"fmpy setReal": lambda: slave.setReal(refs, [1.0, 0.3]),
            "ctypes function, prepared": lambda: function(*ctypes_args),
            "cffi pointer, prepared": lambda: pointer(*cffi_args)}
    costs = {}
    for name, call in ways.items():
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(calls):
                call()
            times.append((time.perf_counter() - start) / calls)
        costs[name] = statistics.median(times) * 1e6
    slave.freeInstance()
    return costs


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
        costs = call_costs(directory, description, args.steps)
        print("\none fmi2SetReal of two values, medians of 5 [us]")
        for name, cost in costs.items():
            print(f"  {name:<27} {cost:6.2f}")
    finally:
        shutil.rmtree(directory, ignore_errors=True)


if __name__ == "__main__":
    main()
