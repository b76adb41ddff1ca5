"""The cffi build of the CSV formatter (API, out-of-line mode), run by ``pip install``
(``cffi_modules`` in ``setup.py``). Without a C compiler the install goes on and
:mod:`cosim.run.textformat` formats in Python, to the same bytes."""

from __future__ import annotations

import os
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent

ffibuilder = FFI()
ffibuilder.cdef("#define CSV_VALUE_BYTES 25\nsize_t csv_format_rows(const double *values, size_t rows, size_t cols, "
                "char *out);")
ffibuilder.set_source(
    "cosim.run.textformat._rows",
    '#include "rows.h"',
    sources=[os.path.relpath(HERE / "rows.c")],
    include_dirs=[os.path.relpath(HERE)],
    extra_compile_args=["-O2", "-std=c99"],
    libraries=["m"],
    optional=True,
)

if __name__ == "__main__":  # a build in place, for development: python cosim/run/textformat/build.py
    ffibuilder.compile(tmpdir=str(HERE.parents[2]), verbose=True)
