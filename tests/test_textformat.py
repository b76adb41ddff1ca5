"""The CSV formatter in C writes exactly what Python's ``"%.17g" % value`` writes.

The reference is Python's own float formatting (David Gay's correctly rounded dtoa), the
formatter's fast path is exact 128-bit integer rounding and its fallback the C library's
printf; the comparison is byte for byte over doubles of every range: random bit patterns
(subnormals, NaN and infinities included), values of every decade, the values just beside
each power of ten, and exact ties at the 17th digit (x = m / 2^j with an 18-digit decimal
expansion ending in 5), where rounding to even decides.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, hiding
from cosim.run import textformat

pytestmark = pytest.mark.numerics_free  # messages, files and documents: run once by .ci/run


def test_the_extension_is_built():
    assert textformat.available(), "cosim.run.textformat._rows is not built (pip install -e . with a C compiler)"


def values_of_every_kind(seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    m = rng.integers(2**52, 2**53, 50_000).astype(float)
    powers = 10.0 ** np.arange(-9, 18)
    return {
        "bit patterns": rng.integers(0, 2**64, 300_000, dtype=np.uint64).view(np.float64),
        "every decade": (rng.random(300_000) - 0.5) * 10.0 ** rng.integers(-9, 18, 300_000),
        "ties at the 17th digit": np.concatenate([m / 2**j for j in range(1, 8)]),
        "beside powers of ten": np.concatenate([powers, np.nextafter(powers, 0), np.nextafter(powers, np.inf), -powers]),
        "special": np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, 2.2250738585072014e-308,
                             1.7976931348623157e308, 0.1, 1 / 3, 2 / 3, 1e-6, 1e-5, 1e-4, 1e15, 1e16, 1e17]),
    }


@pytest.mark.parametrize("kind", list(values_of_every_kind(0)))
def test_c_formatting_equals_pythons_percent_17g(kind):
    values = values_of_every_kind(7)[kind]
    block = values.reshape(-1, 1)
    assert textformat.csv_rows(block) == textformat.python_rows(block)


def test_rows_columns_and_missing_values():
    block = np.array([[0.0, np.nan, 1.5], [-2.25e-7, 3600.0, np.nan]])
    expected = b"0,,1.5\n-2.2499999999999999e-07,3600,\n"
    assert textformat.csv_rows(block) == expected == textformat.python_rows(block)
    assert textformat.csv_rows(np.empty((0, 3))) == b""


def test_without_the_extension_the_same_bytes_are_written(tmp_path):
    """The fallback of an install without a C compiler: a run's timeseries.csv is the same file."""
    hide = hiding("cosim.run.textformat._rows") + "from cosim.run import run_scenario, textformat\n" \
        "assert not textformat.available()\n"
    for name, prefix in (("native", "from cosim.run import run_scenario\n"), ("python", hide)):
        code = prefix + (f"run_scenario({str(ROOT / 'scenarios' / 'test1.yaml')!r}, ['duration=1.0', "
                         f"'outputs.figures=false', 'outputs.formats=[csv]'], out={str(tmp_path / name)!r})")
        completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert completed.returncode == 0, completed.stderr
    assert (tmp_path / "native" / "timeseries.csv").read_bytes() == (tmp_path / "python" / "timeseries.csv").read_bytes()
