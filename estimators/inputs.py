"""The torque the filters' prediction takes: the logged command ``me(k)``, made to match a
measurement that comes late, a torque that follows its command through a current loop, and a
speed that is an encoder's mean over the sample.

Eq. 4's zero-order hold assumes that the torque ``me(k)`` of sample ``k`` acts over
``[t_k, t_k+1)`` and that ``y(k)`` is the motor speed at ``t_k``. Three effects of a real drive
are undone on the torque's side, where they are exact or nearly so, before the filters see it:

- **a measurement delay** of ``d`` samples (``FilterConfig.delay``): ``y(k) = w1(k - d)``.
  The prediction of sample ``k`` takes ``me(k - d)`` from a ring of the last ``d`` torques,
  which pairs each speed with the torque of its own sample: Eq. 4 holds again, exactly, and
  the estimate of sample ``k`` is the drive's state at ``k - d``;
- **a current loop** of time constant ``Tq`` (``FilterConfig.torque_lag``): the motor's torque
  ``m`` follows the command as ``Tq dm/dt = me - m``. Over a sample with ``me`` held,
  ``m(t) = me + (m(t_k) - me) exp(-(t - t_k)/Tq)``; the filters take its mean over the sample,

      m_mean(k) = me + (m(t_k) - me) Tq/Ts (1 - a),     m(t_k+1) = me + (m(t_k) - me) a,

  with ``a = exp(-Ts/Tq)``, which makes the motor speed's increment over the sample exact
  (``w1`` integrates the torque) and leaves the torque's timing inside the sample, an error
  of second order in ``Ts`` in the shaft torque (``tests/test_measurement_delay.py`` measures
  it on the bench plant, whose current loop is this lag);
- **an averaged speed** (``FilterConfig.speed = "averaged"``): an incremental encoder's count
  difference over the sample is the speed's mean over ``[t_k-1, t_k]``. The drive from torque
  to speed is linear for a given T2, and the mean over a window of its output is its output
  for the input averaged over the same window: the encoder's speed at ``t_k`` is the speed the
  drive would have at ``t_k`` under the torque's moving mean over one sample, which over the
  sample ``[t_k, t_k+1)`` rises linearly from ``me(k-1)`` to ``me(k)``. The filters take that
  ramp's mean,

      m_mean(k) = (m(k-1) + m(k)) / 2,

  which makes the speed's increment exact again, its timing inside the sample left (second
  order in ``Ts``, as for the current loop).

The delay comes first, then the current loop's lag of the torque of the sample the filters are
at, then the mean of two such torques. The first sample fills the line with its own torque and
starts the lag and the mean there (a drive at rest before the log, as a logger's buffer starts
full). The state is the layout's ``mnekf_inputs``
(:mod:`estimators.layout`); the kernel's ``applied_torque`` (``estimators/native/kernel.c``)
is the same computation.
"""

from __future__ import annotations

import math

import numpy as np

from .layout import allocate


def torque_state(config, runs: int) -> dict[str, np.ndarray] | None:
    """Fresh arrays of ``mnekf_inputs`` for ``runs`` runs, or None when the filters take the
    logged torque as it is (no delay, no current loop, a sampled speed)."""
    if not config.adjusts_torque:
        return None
    return allocate("mnekf_inputs", {"runs": runs, "delay": config.delay})


def applied_torque(config, state: dict[str, np.ndarray] | None, sample: int, u: np.ndarray) -> np.ndarray:
    """The torques the prediction of ``sample`` takes, one per run, for the logged ``u``
    (advancing ``state``, from :func:`torque_state`)."""
    if state is None:
        return u
    torque = u
    if config.delay:
        past = state["past"]
        if sample == 0:
            past[:] = torque[:, None]
        slot = sample % config.delay  # a ring: the slot of sample k - d is that of sample k
        oldest = past[:, slot].copy()
        past[:, slot] = torque
        torque = oldest
    if config.torque_lag:
        lagged = state["lagged"]
        if sample == 0:
            lagged[:] = torque
        a = math.exp(-config.Ts / config.torque_lag)
        offset = lagged - torque
        lagged[:] = torque + offset * a
        torque = torque + offset * (config.torque_lag / config.Ts * (1.0 - a))
    if config.speed == "averaged":
        previous = state["previous"]
        if sample == 0:
            previous[:] = torque
        torque, previous[:] = 0.5 * (previous + torque), torque
    return torque
