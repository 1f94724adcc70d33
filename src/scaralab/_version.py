"""The package version, readable by every layer without importing the package root."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("scaralab")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"
