"""The estimator core is one of each: one state layout (generated into the kernel's structs and
the estimator FMU's variables), C entry points that take structs, one GLR computation."""

from __future__ import annotations

import re
from math import prod

import numpy as np
import pytest

from conftest import ROOT
from estimators import ChangeDetection, FilterConfig, LoadSteps, layout
from estimators.glr import SignatureBank, _inverse

C_SOURCES = (ROOT / "estimators" / "native" / "kernel.c", ROOT / "estimators" / "native" / "kernel.h",
             ROOT / "cosim" / "export" / "c" / "estimator.c")
KEYWORDS = {"if", "for", "while", "switch", "return", "sizeof", "defined"}


def c_functions(text: str) -> dict[str, int]:
    """Every function defined or declared in C ``text``: its name and how many parameters it takes."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    text = re.sub(r"^\s*#.*$", "", text, flags=re.M)
    found = {}
    for match in re.finditer(r"^[A-Za-z_][\w \t\*]*?\b(\w+)\s*\(([^()]*)\)\s*(\{|;)", text, flags=re.M):
        name, parameters = match.group(1), match.group(2).strip()
        if name in KEYWORDS or match.group(0).lstrip().startswith(("return", "else")):
            continue
        found[name] = 0 if parameters in ("", "void") else parameters.count(",") + 1
    return found


def test_no_kernel_function_takes_more_than_eight_parameters():
    functions = {}
    for path in C_SOURCES:
        functions.update(c_functions(path.read_text()))
    assert {"mnekf_sample", "mnekf_run", "glr_accumulate", "update_n", "model_step"} <= set(functions)
    long = {name: count for name, count in functions.items() if count > 8}
    assert not long, f"take a struct instead: {long}"


def test_the_parameter_count_reader_counts():
    text = "static int f(int a,\n    double *b, const x *c)\n{\n}\nvoid g(void);\nPER_SIZE void h(int a)\n{ if (a) { } }\n"
    assert c_functions(text) == {"f": 3, "g": 0, "h": 1}


def test_the_kernels_state_structs_and_constants_are_generated():
    from estimators.native import generate

    for path, text in generate.generated(layout_only=True).items():  # layout.h, constants.h
        assert path.read_text() == text, f"{path} is stale: run python -m estimators.native.generate"


def test_the_estimator_fmus_state_is_the_layout():
    """Every array the layout declares has its value reference in the FMU, in declaration order,
    each as many reals as its shape."""
    from cosim.export.estimator_fmu import EstimatorSettings, state_constant, state_parts, variables

    config = FilterConfig(identify=("T2", "Tc"))
    settings = EstimatorSettings(name="M", Ts=0.005, T1=0.203, Tc=0.0026, R=1e-6, gamma=1e5, beta=10.0,
                                 error_floor=1e-12, posterior=True, discretisation="zoh", substeps=10,
                                 T2_bounds=(0.02, 20.0), Q=tuple(np.diag(config.Q)), P0=tuple(np.diag(config.P0)),
                                 initial_T2=(3.0, 1.0, 0.2), joint=True, initial_Tc=(0.0026,) * 3,
                                 changes=ChangeDetection(), load_steps=LoadSteps(), delay=2)
    _, constants, total = variables(settings)
    parts = state_parts(settings)
    assert [p[0] for p in parts] == ["mnekf_bank", "mnekf_detector", "mnekf_loads", "mnekf_inputs"]
    position = constants[state_constant(parts[0][1], "x")]
    for struct, prefix, dims in parts:
        for path, _, shape in layout.leaves(struct, dims):
            assert constants[state_constant(prefix, path)] == position, path
            position += prod(shape)
    assert position == total


def test_the_glr_statistic_is_the_profile_likelihood_ratio():
    """lambda of the tested column with the others nuisances, from the bank's LDL^T, against the
    least-squares fits it is the difference of: a^T J^-1 a - a_N^T J_NN^-1 a_N."""
    rng = np.random.default_rng(3)
    bank = SignatureBank(filters=2, slots=3, columns=4, states=5, ring=0)
    for q in (1, 2, 3, 4):
        A = rng.normal(size=(2, 3, q + 5, q))
        bank.J[:, :, :q, :q] = np.einsum("fhki,fhkj->fhij", A, A)
        bank.a[:, :, :q] = rng.normal(size=(2, 3, q))
        bank.used[:] = q
        for tested in range(q):
            got = bank.statistic(tested)
            for f in range(2):
                for h in range(3):
                    J, a = bank.J[f, h, :q, :q], bank.a[f, h, :q]
                    others = [c for c in range(q) if c != tested]
                    nuisance = a[others] @ np.linalg.solve(J[np.ix_(others, others)], a[others]) if others else 0.0
                    expected = a @ np.linalg.solve(J, a) - nuisance
                    # LDL^T of a well-conditioned 4 x 4: a few roundings of the sums
                    assert got[f, h] == pytest.approx(expected, rel=1e-12)
        beta, cov = _inverse(bank.J[0, 0, :q, :q], bank.a[0, 0, :q])
        np.testing.assert_allclose(cov, np.linalg.inv(bank.J[0, 0, :q, :q]), rtol=1e-10)
        np.testing.assert_allclose(beta, np.linalg.solve(bank.J[0, 0, :q, :q], bank.a[0, 0, :q]), rtol=1e-10)
