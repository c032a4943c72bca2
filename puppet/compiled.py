"""The optional compiled build of the tick's hot modules, and the guard that keeps it honest.

Pure Python is the reference build: ``pip install -e .`` compiles nothing.
``PUPPET_COMPILE=1 pip install …`` is the production build: ``setup.py``
compiles the modules in :data:`MODULES` with mypyc (the same typed source, as C
extensions beside the ``.py`` files) and records the SHA-256 of each source it
compiled in :data:`MANIFEST` next to them. At this project's sizes a tick is
Python bookkeeping around small numpy calls; compiled it takes less time
(``puppet bench ik`` prints both builds' figures, named).

Python imports an extension in preference to the source beside it, so an
extension built from another version of its source would run stale code after
an edit or a ``git pull``. :func:`guard` (called when ``puppet`` is imported)
compares the sources' hashes with the manifest: on any difference, or with
``PUPPET_PURE=1`` set, Python imports the sources of all of them (they were
compiled together and call one another directly). Only the standard library is
imported here: ``setup.py`` reads this file before anything is installed.
"""

from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import logging
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

# The modules a tick runs through, and the Dynamixel reply check. None of their classes
# is subclassed elsewhere: a compiled class cannot be subclassed from Python, nor a
# method replaced on an instance (so ``puppet.channels``, whose table the take
# re-solver extends, stays Python).
MODULES = (
    "puppet.pipeline",
    "puppet.mapping.bindings",
    "puppet.mapping.smoothing",
    "puppet.mapping.stages",
    "puppet.rig.fk",
    "puppet.rig.subtree",
    "puppet.maths.rot",
    "puppet.ik.kin",
    "puppet.ik.two_bone",
    "puppet.ik.fabrik",
    "puppet.ik.dls",
    "puppet.ik.constraints",
    "puppet.ik.goals",
    "puppet.ik.items",
    "puppet.ik.schedule",
    "puppet.ik.stage",
    "puppet.dynamics.kernel",
)

PURE_ENV = "PUPPET_PURE"  # "1": run every module in MODULES from its source
COMPILE_ENV = "PUPPET_COMPILE"  # "1" at install time: build the compiled extensions
MANIFEST = "compiled_sources.json"  # beside puppet/compiled.py: module -> source SHA-256

_ROOT = Path(__file__).resolve().parent.parent
log = logging.getLogger("puppet.compiled")


def source(module: str, root: Path | None = None) -> Path:
    return (root or _ROOT).joinpath(*module.split(".")).with_suffix(".py")


def manifest_path(root: Path | None = None) -> Path:
    return (root or _ROOT) / "puppet" / MANIFEST


def extension(module: str) -> Path | None:
    """The compiled extension beside ``module``'s source, if there is one."""
    src = source(module)
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = src.with_suffix(suffix)
        if path.exists():
            return path
    return None


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def hashes(modules: Sequence[str] = MODULES, root: Path | None = None) -> dict[str, str]:
    """Each module's source SHA-256 (what ``setup.py`` records at build time)."""
    return {m: digest(source(m, root)) for m in modules}


def write_manifest(directory: Path, recorded: Mapping[str, str]) -> Path:
    """Record the compiled sources' hashes in ``directory`` (the built ``puppet`` package)."""
    path = directory / MANIFEST
    path.write_text(json.dumps(dict(recorded), indent=1, sort_keys=True) + "\n")
    return path


def recorded() -> dict[str, str]:
    """The hashes recorded by the build, empty when there is no readable manifest."""
    try:
        data = json.loads(manifest_path().read_text())
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def stale(modules: Sequence[str] = MODULES) -> list[str]:
    """Modules whose source is not the one their extension was built from."""
    built = recorded()
    out = []
    for m in modules:
        try:
            now = digest(source(m))
        except OSError:
            now = ""
        if built.get(m) != now:
            out.append(m)
    return out


def is_compiled(module: ModuleType) -> bool:
    """Whether ``module`` was loaded from an extension (not from its source)."""
    return not str(getattr(module, "__file__", "")).endswith(".py")


class _SourceFirst(importlib.abc.MetaPathFinder):
    """Finds the listed modules' sources ahead of Python's own finders."""

    def __init__(self, modules: Sequence[str]) -> None:
        self.modules = frozenset(modules)

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.modules:
            return None
        return importlib.util.spec_from_file_location(fullname, source(fullname))


def guard() -> list[str]:
    """Import the sources instead of the extensions when one is stale or under
    ``PUPPET_PURE=1``; returns the modules redirected."""
    if any(isinstance(f, _SourceFirst) for f in sys.meta_path):
        return []
    present = [m for m in MODULES if extension(m) is not None]
    if not present:
        return []
    pure = os.environ.get(PURE_ENV) == "1"
    old = [] if pure else stale(present)
    if not (pure or old):
        return []
    # All or none: compiled together, they import one another inside their shared
    # library, past any finder, so one stale module takes the others with it.
    sys.meta_path.insert(0, _SourceFirst(present))
    if old:
        log.warning(
            "puppet: the compiled modules were built from other sources than these (%s), "
            "so all of them run as Python; `PUPPET_COMPILE=1 pip install -e .` compiles "
            "them again",
            ", ".join(old),
        )
    return present
