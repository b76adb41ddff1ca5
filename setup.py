"""Only what pyproject.toml cannot say: cffi's build hook for the native estimator kernel."""

from setuptools import setup

setup(cffi_modules=["estimators/native/build.py:ffibuilder"])
