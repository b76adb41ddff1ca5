"""The cffi build of the native kernel (API, out-of-line mode).

Run by the setuptools build at ``pip install`` (``cffi_modules`` in ``setup.py``); it
compiles ``kernel.c`` into the extension ``estimators.native._kernel``. Without a C
compiler the install still succeeds and the estimators fall back to numpy, saying so
once (see :mod:`estimators.native`).
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
# -O3 vectorises the small matrix loops (GCC keeps the order of floating-point sums
# without -ffast-math); no contraction into fused multiply-adds, so the kernel rounds
# like its numpy reference. MNEKF_CFLAGS adds flags after these (CI's second pass builds
# with contraction, -ffp-contract=fast -mfma, to show that no test depends on the rounding
# of one build); the estimator FMU takes the same flags (cosim.export.estimator_fmu).
COMPILE_ARGS = ["-O3", "-std=c99", "-ffp-contract=off", *shlex.split(os.environ.get("MNEKF_CFLAGS", ""))]


def declarations() -> str:
    """layout.h and kernel.h as cffi's cdef reads them: the declarations without the include
    guards and includes."""
    text = (HERE / "layout.h").read_text() + (HERE / "kernel.h").read_text()
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    # the extension's number type is real.h's default (the arrays it hands over are float64)
    text = "typedef double mnekf_real;\n" + text
    return "\n".join(line for line in text.splitlines()
                     if not line.startswith("#") or re.match(r"#define \w+ \d+$", line))


ffibuilder = FFI()
ffibuilder.cdef(declarations())
ffibuilder.set_source(
    "estimators.native._kernel",
    '#include "kernel.h"',
    sources=[os.path.relpath(HERE / "kernel.c")],
    include_dirs=[os.path.relpath(HERE)],
    extra_compile_args=COMPILE_ARGS,
    optional=True,  # a failed compilation warns; the install goes on and numpy is used
)

if __name__ == "__main__":  # a build in place, for development: python estimators/native/build.py
    ffibuilder.compile(tmpdir=str(HERE.parents[1]), verbose=True)
