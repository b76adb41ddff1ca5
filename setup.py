"""Only what pyproject.toml cannot say: cffi's build hooks for the native estimator kernel,
the CSV formatter and the FMI calls' declarations."""

from setuptools import setup

setup(cffi_modules=["estimators/native/build.py:ffibuilder", "cosim/run/textformat/build.py:ffibuilder",
                      "cosim/fmi/fast_calls_build.py:ffibuilder"])
