"""The import layers of docs/architecture.md, checked on the source (function-level imports count).

A module may import from its own layer and the layers below it, never above;
no modules import each other in a circle; drivers and mocks import only the
plugin API; the core reaches drivers and mocks only through the registry.
A new module needs a row in ``LAYERS`` (the failure says so).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("puppet", "drivers", "mocks")
# drivers/ and mocks/ install inside the package (puppet/drivers, puppet/mocks are links)
PLUGINS = ("puppet.drivers", "puppet.mocks")
INSTALLED_AS = {"drivers": "puppet.drivers", "mocks": "puppet.mocks"}

# Lowest first. An entry names a module or a package (and everything in it); the
# longest matching entry places a module.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("puppet.errors", "puppet.types", "puppet.clock", "puppet.compiled",
              "puppet.threads", "puppet.registry", "puppet.mockhub", "puppet.machine",
              "puppet.channels", "puppet.anim", "puppet.maths", "puppet.humanoid",
              "puppet.frames", "puppet.progress")),
    ("schema", ("puppet.config.schema",)),
    ("contract", ("puppet.driver", "puppet.health", "puppet.outputs.safety",
                  "puppet.network")),  # the station wire: keys, codec, session, clock
    ("rig", ("puppet.rig", "puppet.deform.lattice")),
    ("files", ("puppet.io", "puppet.take", "puppet.character")),
    ("config", ("puppet.config", "puppet.character.rig", "puppet.calibrate.writeback")),  # a character file as a rig config
    ("stages", ("puppet.mapping", "puppet.ik", "puppet.calibrate.capture",
                "puppet.calibrate.propose", "puppet.deform", "puppet.dynamics",
                "puppet.view.config",
                "puppet.view.camera", "puppet.view.interp", "puppet.view.mesh",
                "puppet.take.retarget_contacts")),  # contacts are kept by the IK
    ("sinks", ("puppet.sink",)),  # a sink is handed the built config and skeleton
    ("pipeline", ("puppet.pipeline",)),
    ("runtime", ("puppet.loop", "puppet.pump", "puppet.status", "puppet.outputs", "puppet.view",
                 "puppet.take.resolve", "puppet.take.recorder", "puppet.discover",
                 "puppet.take.merge",  # merge re-solves
                 "puppet.network.pose", "puppet.network.control")),  # sinks on the wire
    ("daemon", ("puppet.daemon",)),
    ("onboarding", ("puppet.starter", "puppet.monitor")),  # they run a daemon on the devices
    ("cli", ("puppet.cli", "puppet.__main__", "puppet.take.cli", "puppet.take.play_cli",
             "puppet.view.cli", "puppet.character.cli", "puppet.onboard_cli",
             "puppet.take.retarget_cli", "puppet.calibrate",
             "puppet.network.show", "puppet.network.remote")),  # show, record/view --stage
)  # fmt: skip
ROOT_PACKAGE_LAYER = "base"  # puppet/__init__.py itself

# What drivers/ and mocks/ may import from puppet: the driver and sink contracts and their types.
PLUGIN_API = frozenset({
    "puppet", "puppet.driver", "puppet.sink", "puppet.types", "puppet.config.schema",
    "puppet.errors", "puppet.clock", "puppet.threads", "puppet.mockhub", "puppet.compiled",
    "puppet.outputs.safety", "puppet.health",
    "puppet.anim.quat", "puppet.maths.rot", "puppet.humanoid",  # maths and the humanoid bone names
    # the station wire: drivers/station speaks the keys, codec and clock the station output does
    "puppet.network", "puppet.network.keys", "puppet.network.codec", "puppet.network.session",
    "puppet.network.section", "puppet.network.clock",
})  # fmt: skip


def modules(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Dotted module name → source file, for every ``.py`` under the packages."""
    found: dict[str, Path] = {}
    for package in packages:
        top = root / package
        for path in sorted(top.rglob("*.py")):
            inner = path.relative_to(top)
            if (top / inner.parts[0]).is_symlink():  # a plugin folder, walked as itself
                continue
            parts = [*INSTALLED_AS.get(package, package).split("."), *inner.with_suffix("").parts]
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _resolve(name: str, known: Mapping[str, Path]) -> str | None:
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def import_graph(known: Mapping[str, Path]) -> dict[str, set[str]]:
    """Module → the known modules it imports anywhere in its body (functions included)."""
    graph: dict[str, set[str]] = {}
    for module, path in known.items():
        deps: set[str] = set()
        package = module if path.name == "__init__.py" else module.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    base = f"{anchor}.{base}" if base else anchor
                # ``from pkg import submodule`` imports the submodule
                names = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in known]
                names = names or [base]
            else:
                continue
            deps.update(r for n in names if (r := _resolve(n, known)) is not None)
        deps.discard(module)
        graph[module] = deps
    return graph


def layer_of(module: str) -> str | None:
    if module in PACKAGES:
        return ROOT_PACKAGE_LAYER if module == "puppet" else None
    best: tuple[int, str] | None = None
    for layer, entries in LAYERS:
        for entry in entries:
            if (module == entry or module.startswith(entry + ".")) and (
                best is None or len(entry) > best[0]
            ):
                best = (len(entry), layer)
    return best[1] if best else None


def back_edges(graph: Mapping[str, Iterable[str]]) -> list[str]:
    """Imports from a lower layer into a higher one (core modules only)."""
    rank = {name: i for i, (name, _) in enumerate(LAYERS)}
    found = []
    for module, deps in graph.items():
        low = layer_of(module)
        if low is None or not module.startswith("puppet"):
            continue
        for dep in deps:
            high = layer_of(dep)
            if high is not None and rank[high] > rank[low]:
                found.append(f"{module} ({low}) imports {dep} ({high})")
    return sorted(found)


def cycles(graph: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def plugin_violations(graph: Mapping[str, Iterable[str]]) -> list[str]:
    found = []
    for module, deps in graph.items():
        core = not module.startswith(PLUGINS)
        for dep in deps:
            if core and dep.startswith(PLUGINS):
                found.append(f"{module} imports {dep} (reach plugins through puppet.registry)")
            if not core and not dep.startswith(PLUGINS) and dep not in PLUGIN_API:
                found.append(f"{module} imports {dep} (not part of the plugin API)")
            if module.startswith("puppet.drivers") and dep.startswith("puppet.mocks"):
                found.append(f"{module} imports {dep} (drivers never depend on mocks)")
    return sorted(found)


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(modules(ROOT, PACKAGES))


def test_every_core_module_has_a_layer(graph: dict[str, set[str]]) -> None:
    missing = [m for m in graph if not m.startswith(PLUGINS) and layer_of(m) is None]
    assert not missing, f"add these modules to LAYERS in {Path(__file__).name}: {missing}"


def test_no_import_reaches_up_a_layer(graph: dict[str, set[str]]) -> None:
    assert back_edges(graph) == []


def test_no_import_circles(graph: dict[str, set[str]]) -> None:
    assert cycles(graph) == []


def test_drivers_and_mocks_use_only_the_plugin_api(graph: dict[str, set[str]]) -> None:
    assert plugin_violations(graph) == []


def test_the_schema_toolkit_imports_nothing_else() -> None:
    code = (
        "import sys, puppet.config.schema; "
        "print(' '.join(sorted(m for m in sys.modules if m.split('.')[0] == 'puppet')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    ).stdout.split()
    assert set(out) <= {"puppet", "puppet.compiled", "puppet.config", "puppet.config.schema",
                        "puppet.errors"}, out  # fmt: skip


# --- the checker itself can fail ----------------------------------------------


def _write(root: Path, files: Mapping[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_a_function_level_back_edge_is_found(tmp_path: Path) -> None:
    _write(tmp_path, {
        "puppet/__init__.py": "",
        "puppet/config/__init__.py": "",
        "puppet/config/loader.py": "def f():\n    from puppet.pipeline import Pipeline\n",
        "puppet/pipeline.py": "from puppet.config import loader\n",
    })  # fmt: skip
    g = import_graph(modules(tmp_path, ["puppet"]))
    assert g["puppet.config.loader"] == {"puppet.pipeline"}
    assert g["puppet.pipeline"] == {"puppet.config.loader"}
    assert back_edges(g) == ["puppet.config.loader (config) imports puppet.pipeline (pipeline)"]
    assert cycles(g) == [["puppet.config.loader", "puppet.pipeline"]]


def test_relative_and_type_checking_imports_count(tmp_path: Path) -> None:
    _write(tmp_path, {
        "puppet/__init__.py": "",
        "puppet/rig/__init__.py": "from .fk import x\n",
        "puppet/rig/fk.py": "from typing import TYPE_CHECKING\n"
                            "if TYPE_CHECKING:\n    from ..daemon import Daemon\n",
        "puppet/daemon.py": "",
    })  # fmt: skip
    g = import_graph(modules(tmp_path, ["puppet"]))
    assert g["puppet.rig"] == {"puppet.rig.fk"}
    assert back_edges(g) == ["puppet.rig.fk (rig) imports puppet.daemon (daemon)"]


def test_plugins_reaching_into_the_core_are_found() -> None:
    g = {
        "puppet.drivers.x.driver": {"puppet.driver", "puppet.pipeline"},
        "puppet.daemon": {"puppet.mocks.y"},
    }
    assert plugin_violations(g) == [
        "puppet.daemon imports puppet.mocks.y (reach plugins through puppet.registry)",
        "puppet.drivers.x.driver imports puppet.pipeline (not part of the plugin API)",
    ]
