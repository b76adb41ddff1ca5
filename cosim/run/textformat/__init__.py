"""Recorded rows as CSV text: every value as Python's ``"%.17g" % value`` (17 significant
digits, round-trip exact), a NaN as an empty field, lines ending in ``\\n``.

:func:`csv_rows` formats in C (``rows.c``, built by ``pip install``) when the extension is
built and in Python otherwise; both give the same bytes (``tests/test_textformat.py``
compares them over every range of doubles). The C formatter is what lets an hour of test
4 (26 million values) be written in about a second instead of a quarter of a minute.
"""

from __future__ import annotations

import numpy as np

try:
    from ._rows import ffi, lib
except ImportError:  # not built (no C compiler at install time)
    ffi = lib = None
else:
    _uncleared = ffi.new_allocator(should_clear_after_alloc=False)  # every byte read back is written first


def available() -> bool:
    return lib is not None


def csv_rows(block: np.ndarray, native: bool | None = None) -> bytes:
    """The rows of the 2-D float array ``block`` as CSV lines (bytes, ASCII).

    ``native``: ``None`` uses the C formatter when it is built; ``False`` formats in Python.
    """
    block = np.ascontiguousarray(block, dtype=np.float64)
    rows, cols = block.shape
    if not rows:
        return b""
    if native is False or lib is None or not cols:
        return python_rows(block)
    out = _uncleared("char[]", rows * cols * lib.CSV_VALUE_BYTES + rows + 32)
    size = lib.csv_format_rows(ffi.cast("const double *", block.ctypes.data), rows, cols, out)
    return ffi.buffer(out, size)[:]


def python_rows(block: np.ndarray) -> bytes:
    """The reference: Python's own ``%`` formatting, row by row."""
    lines = [",".join(["%.17g" % value for value in row]) for row in block.tolist()]
    return ("\n".join(lines) + "\n").replace("nan", "").encode("ascii")
