"""The closed-form zero-order hold against scipy's expm of Van Loan's block matrix."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from estimators import FilterConfig
from estimators.zoh_closed_form import zoh_blocks


def van_loan(theta: float, T1: float, Tc: float, t: float):
    M = np.zeros((5, 5))
    M[0, 2], M[0, 4] = -1 / T1, 1 / T1
    M[1, 2], M[1, 3] = theta, -theta
    M[2, 0], M[2, 1] = 1 / Tc, -1 / Tc
    dM = np.zeros((5, 5))
    dM[1, 2], dM[1, 3] = 1.0, -1.0
    block = np.block([[M, dM], [np.zeros((5, 5)), M]]) * t
    E = scipy.linalg.expm(block)
    return E[:3, :5], E[:3, 5:][:, :5]


@pytest.mark.parametrize("T2", [0.02, 0.1, 0.203, 1.3, 20.0])
@pytest.mark.parametrize("t", [0.001, 0.005, 0.02])
def test_closed_form_equals_expm(T2, t):
    phi, dphi = zoh_blocks(np.array([1 / T2]), 0.203, 0.0026, t)
    ref_phi, ref_dphi = van_loan(1 / T2, 0.203, 0.0026, t)
    assert np.allclose(phi[0], ref_phi, rtol=1e-10, atol=1e-12)
    assert np.allclose(dphi[0], ref_dphi, rtol=1e-8, atol=1e-12 * max(1.0, np.abs(ref_dphi).max()))


@pytest.mark.parametrize("discretisation", ["euler", "substeps", "zoh"])
def test_each_discretisations_jacobian_matches_finite_differences(discretisation):
    model = FilterConfig(discretisation=discretisation).model
    x = np.array([0.3, 0.2, 0.7, 0.4, 1 / 0.5])
    _, F = model.transition(x, 1.2)
    numeric = np.empty((5, 5))
    for j in range(5):
        e = np.zeros(5)
        e[j] = 1e-6
        numeric[:, j] = (model.transition(x + e, 1.2)[0] - model.transition(x - e, 1.2)[0]) / 2e-6
    assert np.allclose(F, numeric, rtol=1e-6, atol=1e-9)
