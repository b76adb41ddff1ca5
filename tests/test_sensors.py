"""Sensor models in the master (``sensors:``, ``cosim.run.sensors``): an encoder's quantized mean
speed, a delay of whole samples, white noise; declared only for a recording."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import ROOT
from scenario_support import write
from cosim.run import run_scenario
from cosim.scenario import ScenarioError

TEMPLATE = ROOT / "scenarios" / "identify.yaml"
TS = 0.005
BENCH = ["plant.fmu=../fmus/TwoMassBench.fmu", "plant.outputs={w1: w1, w2: w2, ms: ms, phi1: phi1}", "noise.std={}"]


def run(tmp_path, *changes, name="run"):
    result = run_scenario(TEMPLATE, [*BENCH, *changes], out=tmp_path / name, figures=False)
    return result.columns, json.loads((tmp_path / name / "run.json").read_text())


@pytest.mark.parametrize("angle", ["phi1", None], ids=["counting the plant's angle", "counting the integrated speed"])
def test_an_encoders_speed_is_the_mean_speed_over_the_sample_on_its_quantum(tmp_path, angle):
    counts, rpm = 2048, 1500
    encoder = f"{{counts_per_rev: {counts}, speed_base_rpm: {rpm}{'' if angle is None else ', angle: ' + angle}}}"
    columns, status = run(tmp_path, f"sensors={{w1: {{encoder: {encoder}}}}}")
    w_base = 2 * math.pi * rpm / 60
    quantum = 2 * math.pi / (counts * TS * w_base)
    measured, true = columns["w1_measured"], columns["w1"]
    steps = measured / quantum
    assert np.abs(steps - np.round(steps)).max() < 1e-9  # whole counts
    # their sum rebuilds the counted angle: within one count of the true one (from the seeded
    # offset's count on); the angle counted is the plant's, or the speed integrated
    turned = np.cumsum(measured) * TS * w_base
    if angle is None:
        angle_true = np.concatenate([[0.0], np.cumsum(0.5 * (true[1:] + true[:-1]) * TS * w_base)])
    else:
        angle_true = columns["phi1"]
    count = 2 * math.pi / counts
    assert np.abs(turned - (angle_true - angle_true[0])).max() <= count * (1 + 1e-9)
    # the mean speed over each sample, quantized: within a count of it per sample
    mean = np.diff(angle_true) / (TS * w_base)
    assert np.abs(measured[1:] - mean).max() <= quantum * (1 + 1e-9)
    assert np.abs(measured - true).max() > quantum  # not the instantaneous speed
    assert status["sensors"]["w1"]["applied"] is True and status["sensors"]["w1"]["encoder"]["counts_per_rev"] == counts


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_a_delay_shifts_the_measurement_by_whole_samples(tmp_path, delay):
    plain, _ = run(tmp_path, "sensors={w1: {noise: 0.001}}", name="plain")
    late, _ = run(tmp_path, f"sensors={{w1: {{noise: 0.001, delay: {delay}}}}}", name="late")
    np.testing.assert_array_equal(late["w1_measured"][delay:], plain["w1_measured"][:-delay])
    np.testing.assert_array_equal(late["w1_measured"][:delay], plain["w1_measured"][0])  # the first reading, held
    np.testing.assert_array_equal(late["w1"], plain["w1"])  # the truth is the truth


def test_the_sensors_noise_is_white_of_its_deviation_and_adds_to_the_declared_one(tmp_path):
    columns, _ = run(tmp_path, "sensors={w1: {noise: 0.003}}", "noise.std={w1: 0.004}")
    noise = columns["w1_measured"] - columns["w1"]
    # 1601 samples: the sample standard deviation within 4 of its own deviations (sigma / sqrt(2 N))
    assert noise.std() == pytest.approx(0.005, rel=4 / math.sqrt(2 * len(noise)))
    lag1 = np.corrcoef(noise[1:], noise[:-1])[0, 1]
    assert abs(lag1) < 4 / math.sqrt(len(noise))


def test_without_sensors_a_run_is_as_before(tmp_path):
    """The sensors draw from a stream of their own: a scenario without them, or with a sensor that
    only delays, keeps the noise draws it had."""
    before, _ = run(tmp_path, "noise.std={w1: 0.002}", name="before")
    again, _ = run(tmp_path, "noise.std={w1: 0.002}", "sensors={}", name="again")
    np.testing.assert_array_equal(before["w1_measured"], again["w1_measured"])


def test_R_auto_counts_the_sensors_noise_and_the_encoders_quantization(tmp_path):
    from cosim.scenario import load_scenario

    scenario, _ = load_scenario(TEMPLATE, [*BENCH, "sensors={w1: {noise: 0.002, encoder: {counts_per_rev: 8192, "
                                                   "speed_base_rpm: 1500}}}", "noise.std={w1: 0.001}"])
    quantum = 2 * math.pi / (8192 * TS * 2 * math.pi * 1500 / 60)
    assert scenario.estimators[0].filter.R == pytest.approx(0.001**2 + 0.002**2 + quantum**2 / 6, rel=1e-12)


def test_R_auto_on_an_encoders_recording_is_at_least_its_quantization(tmp_path):
    """A recorded count difference at a steady speed varies by whole quanta or not at all: the
    noise read off it may be nothing, the quantization is there all the same."""
    from cosim.scenario import load_scenario

    counts = 2048
    encoder = f"{{counts_per_rev: {counts}, speed_base_rpm: 1500}}"
    columns, _ = run(tmp_path, f"sensors={{w1: {{encoder: {encoder}}}}}",
                     "signals.speed_reference={type: constant, value: 0.5}", "signals.load_torque={type: constant, value: 0}")
    log = tmp_path / "log.csv"
    keep = ("time", "me", "w1_measured")
    log.write_text("time,me,w1\n" + "\n".join(",".join(repr(float(columns[c][k])) for c in keep)
                                              for k in range(len(columns["time"]))))
    document = {"name": "log", "step": TS, "plant": {"recording": "log.csv"},
                "sensors": {"w1": {"encoder": {"counts_per_rev": counts, "speed_base_rpm": 1500}}},
                "estimators": [{"name": "MNEKF", "type": "MNEKF", "initial_T2": ["6.5 T2N", "2 T2N", "0.5 T2N"]}]}
    scenario, _ = load_scenario(write(tmp_path / "log.yaml", document))
    quantum = 2 * math.pi / (counts * TS * 2 * math.pi * 1500 / 60)
    assert scenario.estimators[0].filter.R >= quantum**2 / 6 * (1 - 1e-12)
    assert scenario.estimators[0].filter.speed == "averaged"


def test_a_recording_declares_its_sensor_and_nothing_is_applied(tmp_path):
    recording = ROOT / "scenarios" / "identify_recording.yaml"
    sensor = "sensors={w1: {encoder: {counts_per_rev: 8192, speed_base_rpm: 1500}, delay: 1}}"
    plain = run_scenario(recording, [], out=tmp_path / "plain", figures=False)
    declared = run_scenario(recording, [sensor], out=tmp_path / "declared", figures=False)
    np.testing.assert_array_equal(plain.columns["w1_measured"], declared.columns["w1_measured"])
    status = json.loads((tmp_path / "declared" / "run.json").read_text())
    assert status["sensors"]["w1"]["applied"] is False and status["sensors"]["w1"]["delay"] == 1


@pytest.mark.parametrize("change, key, expected", [
    ("sensors={speed: {delay: 1}}", "sensors.speed", "expected a signal the estimators see"),
    ("sensors={w1: {delay: -1}}", "sensors.w1.delay", "greater than or equal to 0"),
    ("sensors={w1: {encoder: {counts_per_rev: 0, speed_base_rpm: 1500}}}", "sensors.w1.encoder.counts_per_rev",
     "greater than or equal to 1"),
    ("sensors={w1: {encoder: {counts_per_rev: 8192, speed_base_rpm: 1500, angle: theta}}}",
     "sensors.w1.encoder.angle", "expected a bus signal of the motor angle"),
    ("sensors={w1: {encodr: {}}}", "sensors.w1", "did you mean 'encoder'"),
])
def test_a_wrong_sensor_is_one_line_at_its_key(tmp_path, change, key, expected):
    with pytest.raises(ScenarioError) as info:
        run_scenario(TEMPLATE, [*BENCH, change], out=tmp_path / "run", figures=False)
    message = str(info.value)
    assert key in message and expected in message and "\n" not in message, message
