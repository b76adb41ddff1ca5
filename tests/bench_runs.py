"""Runs on the bench plant through the FMU and the master, for the findings' bench tables.

One effect at a time (``EFFECTS``, each at two sizes) on ``scenarios/bench.yaml`` with every
other effect off, under either controller (the state controller on the template's reversals,
or the PI controller on the motor speed, ``fmus/TwoMassPI.fmu``, on a staircase), a true T2 over
the range, white speed noise of 1e-3 pu besides; the template's estimator untouched (R: auto
from what the scenario declares). Findings, not tests.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "scenarios" / "bench.yaml"
T2N, T1 = 0.203, 0.203
OFF = {"Tq": 0, "Fc": 0, "Fv": 0, "phi_b": 0, "ripple": 0}
ENCODER = "{{encoder: {{counts_per_rev: {counts}, speed_base_rpm: 1500, angle: phi1}}, delay: {delay}}}"

# what makes the template's filters ignore a sensor the scenario declares (they take its encoder
# and delay, estimators.inputs)
NOT_TOLD = {"speed": "estimators[0].filter.speed=sampled", "delay": "estimators[0].filter.delay=0"}

# effect -> (size label, the scenario's --set lines) at two sizes; an encoder or a delay the
# sensor declares is taken by the filters, a current loop only where they are told
# (filter.torque_lag)
EFFECTS = {
    "none": [("", [])],
    "encoder": [("8192 counts/rev", ["sensors.w1=" + ENCODER.format(counts=8192, delay=0)]),
                ("2048 counts/rev", ["sensors.w1=" + ENCODER.format(counts=2048, delay=0)])],
    "encoder, filters not told": [
        ("8192 counts/rev", ["sensors.w1=" + ENCODER.format(counts=8192, delay=0), NOT_TOLD["speed"]]),
        ("2048 counts/rev", ["sensors.w1=" + ENCODER.format(counts=2048, delay=0), NOT_TOLD["speed"]])],
    "delay": [("1 sample", ["sensors.w1={delay: 1}"]), ("2 samples", ["sensors.w1={delay: 2}"])],
    "delay, filters not told": [("1 sample", ["sensors.w1={delay: 1}", NOT_TOLD["delay"]]),
                                ("2 samples", ["sensors.w1={delay: 2}", NOT_TOLD["delay"]])],
    "current loop": [("Tq 1 ms", ["plant.parameters.Tq=0.001"]), ("Tq 3 ms", ["plant.parameters.Tq=0.003"])],
    "current loop, filters told": [
        ("Tq 1 ms", ["plant.parameters.Tq=0.001", "estimators[0].filter.torque_lag=0.001"]),
        ("Tq 3 ms", ["plant.parameters.Tq=0.003", "estimators[0].filter.torque_lag=0.003"])],
    "T1 below the filters'": [("-8 %", [f"plant.parameters.T1={0.92 * T1}"]),
                              ("-15 %", [f"plant.parameters.T1={0.85 * T1}"])],
    "friction": [("Fc 0.02, Fv 0.01", ["plant.parameters.Fc=0.02", "plant.parameters.Fv=0.01"]),
                 ("Fc 0.05, Fv 0.02", ["plant.parameters.Fc=0.05", "plant.parameters.Fv=0.02"])],
    "backlash": [("2 % of the rated twist", ["plant.parameters.phi_b=0.02"]),
                 ("5 %", ["plant.parameters.phi_b=0.05"])],
    "ripple": [("2 % at the 6th harmonic", ["plant.parameters.ripple=0.02"]),
               ("5 %", ["plant.parameters.ripple=0.05"])],
}
CONTROLLERS = {
    "state": [],
    "PI": ["components=[{name: controller, fmu: ../fmus/TwoMassPI.fmu, inputs: {wRef: speed_reference, w1: w1}, "
           "outputs: {me: me}}]",
           "signals.speed_reference={type: steps, steps: [[0.1, 0.6], [1.3, -0.9], [2.5, 0.3], [3.7, 1.0], "
           "[4.9, -0.4], [6.1, 0.8], [7.3, -0.6], [8.5, 0.5], [9.7, -1.0], [10.9, 0.7], [12.1, -0.5], "
           "[13.3, 0.9], [14.5, -0.3]]}"],
}
T2_RANGE = (0.5, 1.0, 2.0, 4.0)


@dataclass(frozen=True)
class Case:
    """One bench run: the effect and its size (index into ``EFFECTS[effect]``), the controller,
    the true T2 in T2N, and optionally a change of T2 (``(time, factor)``)."""

    effect: str
    size: int
    controller: str
    T2: float
    duration: float = 8.0
    change: tuple[float, float] | None = None

    def settings(self) -> list[str]:
        sets = ["sensors={}", "noise.std={w1: 0.001}", f"duration={self.duration}",
                f"plant.parameters.T2={self.T2 * T2N}"]
        sets += [f"plant.parameters.{k}={v}" for k, v in OFF.items()]
        sets += CONTROLLERS[self.controller] + EFFECTS[self.effect][self.size][1]
        if self.change is not None:
            at, factor = self.change
            sets.append(f"plant.events=[{{time: {at}, set: {{T2: {self.T2 * factor * T2N}}}}}]")
        return sets

    def run(self, extra: list[str] = ()) -> dict:
        """The run through ``cosim.run.run_scenario`` (``extra``: more ``--set`` lines): the
        estimator's T2 trajectory (and T1, Tc where it identifies them) and the truth, the
        detections, and the end-of-run verdict (run.json's identification)."""
        from cosim.run import run_scenario

        with tempfile.TemporaryDirectory() as folder:
            result = run_scenario(BENCH, [*self.settings(), *extra], out=Path(folder) / "run", figures=False)
            identification = json.loads((Path(folder) / "run" / "run.json").read_text())["identification"]
        columns = result.columns
        return {"time": columns["time"], "T2": columns["MNEKF.T2"], "truth": columns["T2"],
                "change": columns.get("MNEKF.change"), "identification": identification,
                **{key: columns[f"MNEKF.{key}"] for key in ("T1", "Tc") if f"MNEKF.{key}" in columns}}
