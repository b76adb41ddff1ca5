"""Only what pyproject.toml cannot say: cffi's build hooks for the native estimator kernel and
the CSV formatter."""

from setuptools import setup

setup(cffi_modules=["estimators/native/build.py:ffibuilder", "cosim/run/textformat/build.py:ffibuilder"])
