"""The native kernel against the numpy reference, its fallback, its memory and its guards.

Agreement is measured per array as ``max |native - numpy| / max |numpy|`` (a relative
error on the array's scale: states pass through zero, where an element-wise relative
error means nothing), against a bound derived from the computation itself
(:mod:`numerics`: the reference's response to one-ulp perturbations of its inputs, times
the roundings of one step), so that it holds on any CPU, BLAS and compiler flags.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import psutil
import pytest

import estimators.native as native
from estimators import IMM, MMAE, MNEKF, NEKF, FilterConfig, FilterDivergedError, Reset
from conftest import ROOT, T2N, hiding
from numerics import assert_agree, reference_and_bounds, scale_error

# the module's fixtures are built once, in the worker that runs all of its tests (pytest-xdist)
pytestmark = pytest.mark.xdist_group("native")

FIELDS = ("x", "T2", "members", "P_diag", "weights", "scores", "innovations")


def test_the_extension_is_built():
    assert native.available(), native.UNAVAILABLE


@pytest.fixture(scope="module")
def paper_data():
    """me and the measured w1 of the paper's tests 1-4 (one plant run each, our FMU)."""
    from cosim.studies.sweep import simulate_trajectory

    data = {}
    for test in ("test1", "test2", "test3", "test4"):
        columns = simulate_trajectory(str(ROOT / "scenarios" / f"{test}.yaml"), {})
        data[test] = (columns["me"], columns["w1_measured"])
    return data


def agree(make, me, w1, what: str):
    """``make(backend)`` run on (me, w1) natively and in numpy agree within the derived
    bounds; returns the numpy run."""
    reference, bounds = reference_and_bounds(lambda u, y: make("numpy").run(u, y), (me, w1), FIELDS)
    assert_agree(make("native").run(me, w1), reference, bounds, what)
    return reference


@pytest.mark.heavy
@pytest.mark.parametrize("discretisation", ["euler", "substeps", "zoh"])
def test_native_equals_numpy_on_the_papers_data_with_resets_and_clipping(paper_data, discretisation):
    resets = (Reset(2.0, (1, 3)), Reset(6.0, (2,)))
    settings = {
        # test4's filter settings
        "paper": (FilterConfig(discretisation=discretisation, R=0.1, Q=[1e-8, 1e-8, 1e-4, 1e-5, 1e-8],
                               P0=[1, 1, 1, 1, 0.003]), np.array([6.5, 0.5, 3.5]) * T2N),
        # fast filters whose 1/T2 runs into tight bounds (true T2 = 2 T2N lies outside them)
        "clipped": (FilterConfig(discretisation=discretisation, R=4e-6, inv_T2_bounds=(1 / (6.6 * T2N), 1 / (2.5 * T2N))),
                    np.array([6.5, 3.5, 2.6]) * T2N),
    }
    for test, (me, w1) in paper_data.items():
        for label, (config, initial) in settings.items():
            b = agree(lambda backend: MNEKF(config, initial, resets=resets, backend=backend), me, w1,
                      f"{test}, {label}")
            if label == "clipped":  # the bound was really hit
                assert np.any(b.members[..., 4] == config.inv_T2_bounds[1])


def test_online_native_equals_numpy_states_and_covariances(paper_data):
    me, w1 = paper_data["test4"]
    config = FilterConfig(discretisation="zoh", R=0.1, Q=[1e-8, 1e-8, 1e-4, 1e-5, 1e-8], P0=[1, 1, 1, 1, 0.003])

    def make(backend):
        return MNEKF(config, np.array([6.5, 0.5, 3.5]) * T2N, resets=(Reset(3.0, (1,)),), backend=backend)

    # the bounds of the whole run hold at every sample of it (the errors of a field are
    # measured on the whole run's scale)
    whole, bounds = reference_and_bounds(lambda u, y: make("numpy").run(u, y), (me, w1), FIELDS)
    pair = [make(b) for b in ("native", "numpy")]
    for k in range(len(me)):
        a, b = (estimator.step(me[k], w1[k]) for estimator in pair)
        if k % 600 == 0:
            for field in FIELDS:
                scale = max(np.abs(getattr(whole, field)).max(), 1e-300)
                error = np.abs(np.asarray(getattr(a, field)) - np.asarray(getattr(b, field))).max() / scale
                assert error <= bounds[field], (k, field, error, bounds[field])
    assert scale_error(pair[0].states, pair[1].states) <= max(bounds["members"], bounds["x"])
    assert scale_error(np.diagonal(pair[0].covariances, axis1=-2, axis2=-1),
                       np.diagonal(pair[1].covariances, axis1=-2, axis2=-1)) <= bounds["P_diag"]


@pytest.mark.parametrize("kind", [MMAE, IMM])
def test_baselines_on_the_native_bank_equal_numpy(paper_data, kind):
    me, w1 = paper_data["test1"]
    config = FilterConfig(discretisation="zoh", R=0.002**2)  # R: the data's speed noise
    agree(lambda backend: kind(config, np.array([6.5, 0.5, 3.5]) * T2N, backend=backend), me, w1, kind.__name__)


def test_single_nekf_native_equals_numpy(paper_data):
    me, w1 = paper_data["test2"]
    for discretisation in ("euler", "substeps", "zoh"):
        config = FilterConfig(discretisation=discretisation)
        agree(lambda backend: NEKF(config, 0.5 * T2N, backend=backend), me, w1, f"NEKF {discretisation}")


@pytest.mark.parametrize("estimator", [
    lambda config, backend: MNEKF(config, [6.5 * T2N, 0.5 * T2N], backend=backend),
    lambda config, backend: NEKF(config, 0.5 * T2N, backend=backend),
], ids=["MNEKF", "NEKF"])
def test_a_nan_measurement_diverges_at_the_same_sample_in_both(paper_data, estimator):
    me, w1 = paper_data["test1"]
    y = w1[:400].copy()
    y[317] = np.nan
    errors = []
    for backend in ("native", "numpy"):
        with pytest.raises(FilterDivergedError) as info:
            with np.errstate(invalid="ignore", over="ignore"):
                estimator(FilterConfig(discretisation="zoh"), backend).run(me[:400], y)
        errors.append(info.value)
    assert [(e.filter, e.sample, e.reason) for e in errors][0] == [(e.filter, e.sample, e.reason) for e in errors][1]
    assert errors[0].sample == 317 and "not finite" in errors[0].reason
    assert len(errors[0].partial) == len(errors[1].partial) == 317


def test_a_covariance_that_is_not_positive_definite_is_caught_by_both_checks():
    from estimators import FilterBank
    from estimators.native.bank import NativeFilterBank

    config = FilterConfig()
    states = np.tile([0, 0, 0, 0, 1 / T2N], (3, 1))
    indefinite = np.eye(5)
    indefinite[0, 1] = indefinite[1, 0] = 1.5  # symmetric, finite, eigenvalues 2.5 and -0.5
    messages = []
    for Bank in (NativeFilterBank, FilterBank):
        bank = Bank(config, states)
        bank.P[2] = indefinite
        with pytest.raises(FilterDivergedError) as info:
            bank.check(42)
        messages.append(str(info.value))
    assert messages[0] == messages[1] == "NEKF3 diverged at sample 42 (t = 0.21 s): covariance P is no longer positive definite"


def test_a_million_steps_leave_the_memory_as_it_was():
    estimator = MNEKF(FilterConfig(discretisation="zoh"), [6.5 * T2N, 0.5 * T2N, 3.5 * T2N], backend="native")
    out = np.zeros(len(estimator.columns))
    write = estimator.row_writer(out)
    u = np.repeat(np.random.default_rng(0).uniform(-1, 1, 400), 250)
    process = psutil.Process()
    for k in range(100_000):  # warm-up: allocator pools and caches settle
        estimator.step(u[k], 0.0)
    before = process.memory_info().rss
    for k in range(1_000_000):
        if k % 2:
            estimator.step(u[k % 100_000], 1e-3 * (k % 7))
        else:
            write(u[k % 100_000], 1e-3 * (k % 7))
    growth = process.memory_info().rss - before
    assert growth < 1 << 20, f"{growth / 1024:.0f} KiB more after 10^6 steps"


def test_wrong_arrays_are_errors_never_memory_corruption():
    from estimators.native.binding import buffer

    estimator = MNEKF(FilterConfig(), [6.5 * T2N, 0.5 * T2N], backend="native")
    with pytest.raises(ValueError, match="shape"):
        estimator.row_writer(np.zeros(3))
    with pytest.raises(ValueError, match="float64"):
        estimator.row_writer(np.zeros(len(estimator.columns), dtype=np.float32))
    with pytest.raises(ValueError, match="contiguous"):
        estimator.row_writer(np.zeros(2 * len(estimator.columns))[::2])
    with pytest.raises(ValueError, match="float64"):
        buffer("x", [0.0] * 5, (5,))
    with pytest.raises(ValueError, match="writable"):
        readonly = np.zeros(5)
        readonly.setflags(write=False)
        buffer("x", readonly, (5,))
    from estimators import EstimatorConfigError

    with pytest.raises(EstimatorConfigError, match="same shape"):
        estimator.run(np.zeros((10, 2)), np.zeros((10, 3)))
    with pytest.raises(EstimatorConfigError, match="backend"):
        MNEKF(FilterConfig(), [T2N], backend="fortran")


HIDE_KERNEL = hiding("estimators.native._kernel")


def test_without_the_extension_auto_falls_back_to_numpy_once_and_native_is_refused(tmp_path):
    script = HIDE_KERNEL + """
import json, warnings
import numpy as np
from estimators import MNEKF, FilterConfig, EstimatorConfigError
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    a = MNEKF(FilterConfig(), [1.0, 0.1])
    b = MNEKF(FilterConfig(), [1.0, 0.1])
try:
    MNEKF(FilterConfig(), [1.0], backend="native")
    refused = None
except EstimatorConfigError as exc:
    refused = str(exc)
T2 = a.run(np.ones(50), np.linspace(0, 0.1, 50)).T2[-1]
print(json.dumps({"backends": [a.backend, b.backend], "warnings": [str(w.message) for w in caught],
                  "refused": refused, "T2": T2}))
"""
    completed = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    report = json.loads(completed.stdout)
    assert report["backends"] == ["numpy", "numpy"]
    assert len(report["warnings"]) == 1 and "not built" in report["warnings"][0]
    assert report["refused"] and "not built" in report["refused"]
    reference = MNEKF(FilterConfig(), [1.0, 0.1], backend="numpy").run(np.ones(50), np.linspace(0, 0.1, 50)).T2[-1]
    assert report["T2"] == reference


def test_a_run_records_its_backend(tmp_path):
    from scenario_support import base_scenario, cosim, write

    path = write(tmp_path / "s.yaml", base_scenario())
    completed = cosim("run", path, "--out", tmp_path / "out")
    assert completed.returncode == 0, completed.stderr
    status = json.loads((tmp_path / "out" / "run.json").read_text())
    assert status["estimators"] == {"MNEKF": {"kind": "MNEKF", "backend": "native"},
                                    "NEKF": {"kind": "NEKF", "backend": "native"}}


@pytest.mark.heavy  # 20 s of sympy; the layout and constants, which change with every feature, are checked by
# tests/test_one_core.py in the default tier
def test_the_generated_zoh_blocks_are_the_committed_ones():
    """numpy and C closed forms come from one sympy derivation: regenerating changes nothing."""
    pytest.importorskip("sympy")
    from estimators.native import generate

    for path, text in generate.generated().items():
        assert Path(path).read_text() == text, f"{path} is stale: run python -m estimators.native.generate"
