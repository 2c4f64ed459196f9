"""gaiarel job service: a FastAPI app over the numerical package `core` (which it never reimplements)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("gaiarel")
except PackageNotFoundError:  # a source tree that was not pip-installed
    __version__ = "0+unknown"
