"""mnekf-cosim: co-simulation of two-mass drive FMUs with NEKF/MNEKF estimators."""

from importlib import metadata

try:
    __version__ = metadata.version("mnekf-cosim")
except metadata.PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"
