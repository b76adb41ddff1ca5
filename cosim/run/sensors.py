"""How the estimators' copy of a signal is measured: an encoder's count, a delay, white noise.

A drive's speed is rarely the instantaneous speed with white noise that the filters assume.
The scenario's ``sensors:`` key says, per bus signal the estimators see, how it was measured;
with an FMU plant the master makes the estimators' copy that way from the true signal, each
sample ``k`` (``Ts`` the sample time):

- **encoder** (``counts_per_rev``, ``speed_base_rpm``): an incremental encoder counts the motor
  angle ``phi`` (rad): ``n(k) = floor((phi(k) + phi0) N / 2 pi)`` for ``N`` counts per
  revolution, ``phi0`` a seeded offset (where the shaft stood when the count was zeroed). The
  speed is the count difference over the sample,

      w(k) = (n(k) - n(k-1)) 2 pi / (N Ts wBase),    wBase = 2 pi speed_base_rpm / 60,

  the mean speed over ``[t_k-1, t_k]`` quantized: its values are whole multiples of the
  quantum ``q = 2 pi / (N Ts wBase)`` and their sum rebuilds the counted angle exactly. The angle
  is the plant's angle output where the sensor names one (``angle``), else the signal itself
  (a speed in pu) integrated by the trapezoidal rule;
- **noise** (pu): white, seeded, added to the reading (with the scenario's ``noise.std`` of
  the same signal both apply, independently, before the delay);
- **delay** (samples): the estimators see the reading of ``d`` samples before; for the first
  ``d`` samples the first reading (a logger's buffer starts full of it).

For a recording nothing is applied: the sensor declares how the recorded measurement was made,
for the filters to know (and ``run.json`` to tell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SENSOR_STREAM = 1  # the sensors' random numbers: a stream of their own beside the noise's (noise.seed)


@dataclass
class Encoder:
    """An incremental encoder of ``counts`` per revolution on a speed of base ``w_base`` rad/s;
    ``quantum`` the speed of one count per sample (pu, ``EncoderSpec.quantum``)."""

    counts: int
    w_base: float
    Ts: float
    quantum: float
    offset: float  # rad
    angle_slot: int | None  # the bus slot of the angle it counts, or None: the speed integrated

    def __post_init__(self):
        self._angle = 0.0  # the integrated speed's angle (rad), without an angle output
        self._speed = None
        self._count = None

    def read(self, speed: float, values: np.ndarray) -> float:
        """The speed from the count difference, for this sample's true ``speed`` (pu) and bus."""
        if self.angle_slot is not None:
            angle = values[self.angle_slot]
        else:  # the trapezoidal rule: exact for a speed that is linear over the sample
            if self._speed is not None:
                self._angle += 0.5 * (self._speed + speed) * self.w_base * self.Ts
            self._speed = speed
            angle = self._angle
        count = math.floor((angle + self.offset) * self.counts / (2 * math.pi))
        previous = count if self._count is None else self._count
        self._count = count
        return (count - previous) * self.quantum


@dataclass
class Sensor:
    """One signal's measurement: an optional encoder, white noise of ``noise`` pu, a delay of
    ``delay`` samples."""

    encoder: Encoder | None
    noise: float
    delay: int
    rng: np.random.Generator

    def __post_init__(self):
        self._history: list[float] = []

    def measure(self, value: float, values: np.ndarray, added: float) -> float:
        """The estimators' copy of this sample: ``value`` the true signal, ``added`` the
        scenario's ``noise.std`` drawn for it."""
        reading = value if self.encoder is None else self.encoder.read(value, values)
        reading += added + (self.noise * self.rng.standard_normal() if self.noise > 0 else 0.0)
        if not self.delay:
            return reading
        if not self._history:
            self._history = [reading] * self.delay
        self._history.append(reading)
        return self._history.pop(0)


def sensor_seed(seed: int) -> np.random.Generator:
    """The sensors' generator for the scenario's noise seed (a stream of its own)."""
    return np.random.default_rng([seed, SENSOR_STREAM])
