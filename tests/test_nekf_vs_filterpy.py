"""The NEKF against FilterPy's ExtendedKalmanFilter, sample by sample (acceptance 1).

FilterPy is given a model written here independently of ours: the transition straight
from Eq. (5) (Euler, sub-stepped Euler, or scipy's ``expm`` of the model matrix for the
zero-order hold) and its Jacobian by the complex-step derivative of that transition
(exact to round-off, no finite-difference error), the same clipping of 1/T2 into its
physical interval and the same data; its own update (Joseph form) and prediction
``F P F^T + Q`` do the Kalman arithmetic. (Our filter also symmetrises P after each
update; that changes P by round-off only.)
"""

from __future__ import annotations

import numpy as np
import pytest

from estimators import NEKF, FilterConfig, MNEKF
from numerics import derived_bounds, scale_error
from synthetic import T2N, simulate

filterpy = pytest.importorskip("filterpy.kalman")


def independent_transition(config: FilterConfig, x: np.ndarray, u: float) -> np.ndarray:
    """x(k+1) from x(k) and u held over Ts, from Eq. (5) alone; works on complex x."""
    import scipy.linalg

    T1, Tc, Ts = config.T1, config.Tc, config.Ts

    def euler(x, h):
        w1, w2, ms, mL, theta = x
        return np.array([w1 + h * (u - ms) / T1, w2 + h * theta * (ms - mL), ms + h * (w1 - w2) / Tc, mL, theta])

    if config.discretisation == "euler":
        return euler(x, Ts)
    if config.discretisation == "substeps":
        for _ in range(config.substeps):
            x = euler(x, Ts / config.substeps)
        return x
    theta = x[4]
    M = np.zeros((5, 5), dtype=complex)
    M[0, 2], M[0, 4] = -1 / T1, 1 / T1
    M[1, 2], M[1, 3] = theta, -theta
    M[2, 0], M[2, 1] = 1 / Tc, -1 / Tc
    z = np.array([x[0], x[1], x[2], x[3], u], dtype=complex)
    return np.concatenate([(scipy.linalg.expm(M * Ts) @ z)[:3], x[3:]])


def independent_jacobian(config: FilterConfig, x: np.ndarray, u: float) -> np.ndarray:
    """d x(k+1) / d x(k) by the complex step: Im f(x + i h e_j) / h."""
    h = 1e-30
    F = np.empty((5, 5))
    for j in range(5):
        step = np.array(x, dtype=complex)
        step[j] += 1j * h
        F[:, j] = independent_transition(config, step, u).imag / h
    return F


def filterpy_run(config: FilterConfig, x0: np.ndarray, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    ekf = filterpy.ExtendedKalmanFilter(dim_x=5, dim_z=1)
    ekf.x = x0.copy()
    ekf.P = np.array(config.P0)
    ekf.Q = np.array(config.Q)
    ekf.R = np.array([[config.R]])
    H = np.array([[1.0, 0, 0, 0, 0]])
    lo, hi = config.inv_T2_bounds
    states, covariances = [], []
    for k in range(len(u)):
        ekf.update(np.array([y[k]]), HJacobian=lambda x: H, Hx=lambda x: x[:1])
        ekf.x[4] = min(max(ekf.x[4], lo), hi)
        states.append(ekf.x.copy())
        covariances.append(np.diag(ekf.P).copy())
        x_next = independent_transition(config, ekf.x, u[k]).real
        ekf.F = independent_jacobian(config, ekf.x, u[k])

        x_next[4] = min(max(x_next[4], lo), hi)

        def predict_x(_u=0, x_next=x_next):
            ekf.x = x_next

        ekf.predict_x = predict_x
        ekf.predict()
    return np.array(states), np.array(covariances)


BACKENDS = pytest.mark.parametrize("backend", ["numpy", "native"])


@BACKENDS
@pytest.mark.parametrize("discretisation", ["euler", "substeps", "zoh"])
def test_nekf_matches_filterpy(discretisation, backend):
    data = simulate(2 * T2N, 4.0)
    y = data.measured_w1(0.002, seed=7)
    config = FilterConfig(R=4e-6, discretisation=discretisation)
    ours = NEKF(config, 0.5 * T2N, backend=backend).run(data.me, y)
    x0 = np.array([0, 0, 0, 0, 1 / (0.5 * T2N)])
    states, variances = filterpy_run(config, x0, data.me, y)
    assert np.abs(ours.x - states).max() <= 1e-10
    assert np.abs(ours.P_diag[:, 0, :] - variances).max() <= 1e-10 * max(1.0, variances.max())
    # a real run: the filter moved far from its initial T2
    assert abs(ours.T2[-1] - 0.5 * T2N) > 0.1


@BACKENDS
def test_bank_of_one_equals_nekf_and_bank_equals_separate_filters(backend):
    """The batched bank against the plain-matrix NEKF (acceptance 2)."""
    data = simulate(3 * T2N, 3.0)
    y = data.measured_w1(0.002, seed=3)
    config = FilterConfig(R=4e-6)
    initial = [6.5 * T2N, 0.5 * T2N, 3.5 * T2N, 1.7 * T2N]
    single = NEKF(config, initial[0], backend=backend).run(data.me, y)
    bank_of_one = MNEKF(config, initial[:1], backend=backend).run(data.me, y)
    bank = MNEKF(config, initial, backend=backend).run(data.me, y)
    for i, T2 in enumerate(initial):
        # batched and plain arithmetic round differently: bounds from the filter's conditioning
        bound = derived_bounds(lambda u, z: NEKF(config, T2, backend=backend).run(u, z), (data.me, y), ("x", "P_diag"))
        separate = single if i == 0 else NEKF(config, T2, backend=backend).run(data.me, y)
        if i == 0:
            assert scale_error(bank_of_one.members[:, 0], single.x) <= bound["x"]
            assert scale_error(bank_of_one.x, single.x) <= bound["x"]
        assert scale_error(bank.members[:, i], separate.x) <= bound["x"]
        assert scale_error(bank.P_diag[:, i], separate.P_diag[:, 0]) <= bound["P_diag"]


@BACKENDS
def test_replay_batched_over_runs_equals_runs_one_by_one(backend):
    config = FilterConfig(R=4e-6)
    runs = [simulate(f * T2N, 2.0) for f in (1.0, 4.0)]
    u = np.stack([r.me for r in runs], axis=1)
    y = np.stack([r.measured_w1(0.002, seed=i) for i, r in enumerate(runs)], axis=1)
    estimator = MNEKF(config, [6.5 * T2N, 0.5 * T2N], backend=backend)
    batched = estimator.run(u, y)
    for r in range(2):
        alone = estimator.run(u[:, r], y[:, r])
        bound = derived_bounds(estimator.run, (u[:, r], y[:, r]), ("T2", "weights"))
        assert scale_error(batched.T2[:, r], alone.T2) <= bound["T2"]
        assert scale_error(batched.weights[:, r], alone.weights) <= bound["weights"]


@BACKENDS
def test_online_step_equals_replay(backend):
    data = simulate(3 * T2N, 1.0)
    y = data.measured_w1(0.002, seed=5)
    config = FilterConfig(R=4e-6)
    estimator = MNEKF(config, [6.5 * T2N, 0.5 * T2N, 2 * T2N], backend=backend)
    replay = estimator.run(data.me, y)
    online = [estimator.step(u, m) for u, m in zip(data.me, y)]
    assert np.array_equal(np.array([e.T2 for e in online]), replay.T2)
    assert np.array_equal(np.array([e.weights for e in online]), replay.weights)
