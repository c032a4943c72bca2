"""puppet: a puppetry device bridge daemon.

Data flows one way: drivers → pump → loop → sinks. The core never imports
``drivers`` or ``mocks``; it reaches them by name through :mod:`puppet.registry`.
"""

from importlib.metadata import PackageNotFoundError, version

from puppet import compiled

compiled.guard()  # before any compiled module loads: one stale extension → all run from source

try:
    __version__ = version("puppet")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+src"

__all__ = ["__version__"]
