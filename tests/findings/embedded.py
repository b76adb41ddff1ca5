"""The float export against the double one on the runs hardest for float: does the covariance
stay positive definite, and how far does the float T2 go from the double one?

    python tests/findings/embedded.py   # about 3 min

The embedded export (``cosim export-estimator --kind embedded``) of each run's scenario, built
for the host in float and in double with the export's flags, replayed on the run's samples
(``tests/c/embedded_t2.c``; the samples in the export's number type):

- identify.yaml as shipped (T2 = 3 T2N, change detection on), and at the heavy and the light
  end of its members' range (T2 = 6.5 and 0.5 T2N);
- bench.yaml (an encoder's speed, read a sample late) with its 8192 counts a revolution, and
  quantized four and sixteen times more coarsely (2048, 512);
- long runs: identify.yaml for an hour (720,000 samples: its reference keeps reversing, its
  load holds its last step), bench.yaml for five minutes (its motor angle, which its encoder
  counts, passes the FMU's output limit of 1000 rad after 315 s of reversals).

Columns: the samples; whether the float build ran to the end (its covariances positive
definite at every sample, the kernel's check) or where it stopped; the float T2 against the
double one, ``|T2_float / T2_double - 1|``, at the end and at worst from 4 s on; the double
T2's error against the truth at the end, for scale.

A finding, not a test (tests/test_embedded_export.py asserts the float export within rounding
of the double one on the 8 s templates).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cosim.export.embedded import COMPILE_FLAGS, generate, write  # noqa: E402
from cosim.studies.study import Case, case_scenario  # noqa: E402
from cosim.studies.sweep import base_document, simulate_trajectory  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DRIVER = ROOT / "tests" / "c" / "embedded_t2.c"
RUNS = (  # (label, scenario, --set values)
    ("identify, T2 3 T2N", "identify.yaml", {}),
    ("identify, T2 6.5 T2N (heavy)", "identify.yaml", {"plant.parameters.T2": "6.5 T2N"}),
    ("identify, T2 0.5 T2N (light)", "identify.yaml", {"plant.parameters.T2": "0.5 T2N"}),
    ("bench, 8192 counts", "bench.yaml", {}),
    ("bench, 2048 counts", "bench.yaml", {"sensors.w1.encoder.counts_per_rev": 2048}),
    ("bench, 512 counts", "bench.yaml", {"sensors.w1.encoder.counts_per_rev": 512}),
    ("identify, one hour", "identify.yaml", {"duration": 3600.0}),
    # the bench's motor angle (its encoder's) drifts past the FMU's output limit of 1000 rad after
    # 315 s of this profile: five minutes
    ("bench, five minutes", "bench.yaml", {"duration": 300.0}),
)
FROM = 4.0  # s: after the first convergence (the identification tables' aim starts there)


def replay(spec, Ts: float, precision: str, me, w1, folder: Path) -> tuple[np.ndarray, str]:
    """The export of ``spec`` in ``precision`` replayed on the samples: its fused T2 per sample,
    and where it stopped ("" if it ran to the end)."""
    export = write(generate(spec, Ts, precision), folder / precision)
    program = folder / f"replay_{precision}"
    subprocess.run(["cc", *COMPILE_FLAGS, f"-I{export}", DRIVER, export / "mnekf_embedded.c", "-lm", "-o", program],
                   check=True)
    real = np.float32 if precision == "float" else np.float64
    samples = np.column_stack([me, w1]).astype(real).astype(np.float64)
    done = subprocess.run([program], input=samples.tobytes(), capture_output=True)
    return np.frombuffer(done.stdout, dtype=np.float64), done.stderr.decode().strip()


def main() -> None:
    print("| run | samples | float ran to the end | float/double T2 at the end | worst from 4 s | "
          "double T2 vs truth at the end |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        for k, (label, name, values) in enumerate(RUNS):
            path = ROOT / "scenarios" / name
            scenario, _ = case_scenario(base_document(str(path)), Case(0, values, ""))
            columns = simulate_trajectory(str(path), values)
            me, w1, truth = columns["me"], columns["w1_measured"], columns["T2"]
            spec = scenario.estimators[0]
            folder = Path(scratch) / str(k)
            T2 = {}
            stopped = ""
            for precision in ("double", "float"):
                T2[precision], stop = replay(spec, scenario.step, precision, me, w1, folder)
                if precision == "float":
                    stopped = stop
                elif stop:
                    raise RuntimeError(f"{label}: the double build stopped: {stop}")
            n = len(T2["float"])
            ratio = np.abs(T2["float"] / T2["double"][:n] - 1)
            start = int(round(FROM / scenario.step))
            ran = "yes" if not stopped else f"no: sample {stopped}"
            print(f"| {label} | {len(me)} | {ran} | {ratio[-1]:.1e} | {ratio[start:].max():.1e} | "
                  f"{100 * (T2['double'][-1] / truth[-1] - 1):+.2f} % |", flush=True)


if __name__ == "__main__":
    from published import recorded

    with recorded(__file__):
        main()
