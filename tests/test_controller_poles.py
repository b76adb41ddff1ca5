"""Closed-loop poles of Drive at the design T2 equal the pole-placement target (acceptance 6).

Target: the double pole pair of (s^2 + 2 xi w0 s + w0^2)^2, w0 = 40 rad/s, xi = 0.7. The
Jacobian is taken twice, independently: by central differences of the compiled FMU's
derivatives, and symbolically from rumoca's flat equations. A double pole is sensitive to
perturbation (an error eps in A moves it by ~sqrt(eps)), so the comparison is made on the
characteristic polynomial (relative 1e-6) and on the poles (relative 1e-4).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from conftest import MODELICA, T2N
from fmu_support import LoggedFMU

OMEGA0, XI = 40.0, 0.7
STATES = ["plant.w1", "plant.w2", "plant.ms", "controller.mI"]
TARGET_POLY = np.poly(
    np.repeat(np.roots([1.0, 2 * XI * OMEGA0, OMEGA0**2]), 2)
).real


def fmu_derivatives(fmu, x, parameters):
    slave = fmu.slave()
    for name, value in parameters.items():
        slave.setReal([fmu.vr[name]], [value])
    slave.setReal([fmu.vr[s] for s in STATES], list(x))
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    dx = slave.getReal([fmu.vr[f"der({s})"] for s in STATES])
    slave.freeInstance()
    return np.array(dx)


def check(A):
    poly = np.poly(A)
    assert np.allclose(poly, TARGET_POLY, rtol=1e-6, atol=0), (poly, TARGET_POLY)
    poles = np.linalg.eigvals(A)
    target = np.roots([1.0, 2 * XI * OMEGA0, OMEGA0**2])
    distance = np.abs(poles[:, None] - target[None, :]).min(axis=1)
    assert np.all(distance <= 1e-4 * OMEGA0), (poles, target)
    # two poles at each target (a double pair)
    nearest = np.abs(poles[:, None] - target[None, :]).argmin(axis=1)
    assert sorted(nearest) == [0, 0, 1, 1]


@pytest.mark.parametrize("design", [T2N, 3 * T2N])
def test_fmu_linearisation_matches_target(drive_fmu, design):
    """Plant and controller at the same T2 (the design point) give the target poles."""
    fmu = LoggedFMU(drive_fmu)
    parameters = {"T2": design, "T2Design": design}
    eps = 1e-6
    A = np.empty((4, 4))
    try:
        for j in range(4):
            e = np.zeros(4)
            e[j] = eps
            A[:, j] = (fmu_derivatives(fmu, e, parameters) - fmu_derivatives(fmu, -e, parameters)) / (2 * eps)
    finally:
        fmu.close()
    check(A)


def test_symbolic_linearisation_of_flat_equations_matches_target():
    pytest.importorskip("rumoca")
    from cosim.compiler.causalize import causalize
    from cosim.compiler.flat import load_flat_model

    flat = load_flat_model(MODELICA / "TwoMassDrive" / "package.mo", "TwoMassDrive.Drive", [MODELICA])
    system = causalize(flat)
    solved = {}
    for unknown, expression in system.assignments:
        solved[unknown] = expression.xreplace(solved)
    values = {v.symbol: system.parameter_values[v.name] for v in system.parameters}
    calculated = {var.symbol: expr.xreplace(values) for var, expr in system.calculated}
    states = [flat.variables[s].symbol for s in STATES]
    rhs = sp.Matrix([solved[flat.der(s)] for s in STATES]).xreplace(calculated)
    at_rest = {s: 0 for s in states}
    at_rest.update({v.symbol: 0 for v in system.inputs})
    # sympy differentiates the limiter's min/max into Heaviside steps, all 1 at rest
    A = np.array(rhs.jacobian(states).xreplace(at_rest).evalf(), dtype=float)
    check(A)
