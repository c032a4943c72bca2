"""The compiled build: same results as the source, the content-hash guard, a loud failure.

The compiled-equals-pure tests skip on the pure build; CI runs them again on a
``PUPPET_COMPILE=1`` build (``.ci/run``), where a missing extension fails them.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from puppet import compiled, pipeline

ROOT = Path(__file__).resolve().parents[2]

# Steps the benchmark's full rig (4 two-bone limbs, FABRIK spine, look-at, 90 filtered
# channels, FK of 40 joints) with no time budget, and prints the last pose and every
# tick's IK report.
TICKS = """
import json, math, sys
from pathlib import Path
from puppet.benchmarks.ik import full_rig_config
from puppet import compiled, pipeline
from puppet.channels import ChannelTable
from puppet.config import from_dict
from puppet.pipeline import Pipeline
from puppet.types import Sample
rig = full_rig_config()
rig["ik"]["budget_us"] = 1e9  # unlimited: the slower run must not stop iterating earlier
pipe = Pipeline(from_dict(rig, Path("<test>")), ChannelTable())
errors, iterations = [], []
for k in range(400):
    now = 1.0 + k * 0.001
    for c in range(90):
        pipe.channels.update(Sample(f"dev/c{c}", math.sin(0.01 * k + 0.37 * c), None, now))
    pipe.step(now)
    errors.append(pipe.ik_report.error)
    iterations.append(pipe.ik_report.iterations)
print(json.dumps({"compiled": compiled.is_compiled(pipeline), "q": pipe.pose.q.tolist(),
                  "world": pipe.pose.world.ravel().tolist(), "errors": errors,
                  "iterations": iterations}))
"""


def require_compiled() -> None:
    """Skip on the pure build, fail where the environment asked for the compiled one."""
    if compiled.is_compiled(pipeline):
        return
    if os.environ.get(compiled.COMPILE_ENV) == "1":
        pytest.fail("PUPPET_COMPILE=1, yet the tick's modules run as Python: " + (
            "stale: " + ", ".join(compiled.stale()) if compiled.stale() else "not built"))  # fmt: skip
    pytest.skip("the pure build (PUPPET_COMPILE=1 builds the compiled one)")


def _run_ticks(pure: bool) -> dict[str, object]:
    env = {**os.environ, compiled.PURE_ENV: "1" if pure else "0"}
    out = subprocess.run(
        [sys.executable, "-c", TICKS], env=env, cwd=ROOT, capture_output=True, text=True,
        check=True, timeout=120,
    )  # fmt: skip
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def test_compiled_ticks_equal_the_source() -> None:
    require_compiled()
    ours, source = _run_ticks(pure=False), _run_ticks(pure=True)
    assert ours["compiled"] and not source["compiled"]
    assert ours["iterations"] == source["iterations"]
    for key in ("q", "world", "errors"):
        np.testing.assert_allclose(ours[key], source[key], rtol=0, atol=1e-12)


# The benchmark's spring chains (4 × 10 bones, 10 colliders; then as VRM spring bones) on
# the plain-float path for 300 ticks at 250 Hz, printing the last pose of each.
DYNAMICS_TICKS = """
import json, math
from puppet.benchmarks.dynamics import rig
from puppet import compiled
from puppet.dynamics import kernel
from puppet.dynamics.stage import DynamicsStage
from puppet.rig import ForwardKinematics, Pose
out = {"compiled": compiled.is_compiled(kernel)}
for follow in (False, True):
    sk, section = rig(follow)
    dyn, pose, fk = DynamicsStage(section, sk, plain=True), Pose(sk), ForwardKinematics(sk)
    ry, tx = sk.dof_index["root.y"], sk.dof_index["root.tx"]
    for i in range(300):
        t = i / 250
        pose.q[ry], pose.q[tx] = 0.8 * math.sin(2 * math.pi * t), 0.1 * math.sin(3 * t)
        dyn.restore(pose.q)
        fk.compute(pose)
        dyn.step(t, pose)
    out[str(follow)] = pose.world.ravel().tolist() + pose.q.tolist()
print(json.dumps(out))
"""


def test_compiled_spring_chains_move_bit_for_bit_as_the_source() -> None:
    # Chaotic chains amplify any rounding difference, so equality here means the compiled
    # kernel runs the very same float operations as its source.
    require_compiled()
    runs = []
    for pure in (False, True):
        env = {**os.environ, compiled.PURE_ENV: "1" if pure else "0"}
        out = subprocess.run(
            [sys.executable, "-c", DYNAMICS_TICKS], env=env, cwd=ROOT, capture_output=True,
            text=True, check=True, timeout=120,
        )  # fmt: skip
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    ours, source = runs
    assert ours["compiled"] and not source["compiled"]
    assert ours["False"] == source["False"] and ours["True"] == source["True"]


def test_a_source_edited_since_the_build_is_stale_whatever_its_mtime(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(compiled, "_ROOT", tmp_path)
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (tmp_path / "puppet").mkdir()
    for name in ("fresh", "edited"):
        (pkg / f"{name}.py").write_text(f"X = {name!r}\n")
    modules = ["pkg.fresh", "pkg.edited", "pkg.missing"]
    compiled.write_manifest(tmp_path / "puppet", compiled.hashes(modules[:2]))
    assert compiled.stale(modules) == ["pkg.missing"]
    edited = pkg / "edited.py"
    mtime = edited.stat().st_mtime
    edited.write_text("X = 'changed'\n")
    os.utime(edited, (mtime, mtime))  # an old mtime, as a checkout or a copy may leave
    assert compiled.stale(modules) == ["pkg.edited", "pkg.missing"]
    compiled.manifest_path().unlink()
    assert compiled.stale(modules[:1]) == ["pkg.fresh"]  # no record: nothing is trusted


def test_pure_mode_imports_every_module_from_source() -> None:
    code = (
        "import importlib, json; from puppet import compiled; "
        "print(json.dumps([importlib.import_module(m).__file__ for m in compiled.MODULES]))"
    )
    env = {**os.environ, compiled.PURE_ENV: "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True,
        check=True, timeout=60,
    )  # fmt: skip
    files = json.loads(out.stdout)
    assert all(f.endswith(".py") for f in files), files


def _mini_project(tmp_path: Path, body: str) -> Path:
    """A project with this setup.py and compiled.py whose MODULES is one module ``body``."""
    (tmp_path / "puppet").mkdir()
    (tmp_path / "puppet" / "__init__.py").write_text("")
    text = (ROOT / "puppet" / "compiled.py").read_text()
    start = text.index("MODULES = (")
    end = text.index("\n)\n", start) + 3
    text = text[:start] + 'MODULES = ("puppet.tiny",)\n' + text[end:]
    (tmp_path / "puppet" / "compiled.py").write_text(text)
    (tmp_path / "puppet" / "tiny.py").write_text(body)
    (tmp_path / "setup.py").write_text((ROOT / "setup.py").read_text())
    return tmp_path


def _build(project: Path, *where: str) -> subprocess.CompletedProcess[str]:
    """``build_ext --inplace`` (what an editable install runs) or ``build_ext`` (a wheel's)."""
    env = {**os.environ, compiled.COMPILE_ENV: "1"}
    env.pop(compiled.PURE_ENV, None)
    return subprocess.run(
        [sys.executable, "setup.py", "-q", "build_ext", *(where or ("--inplace",))],
        cwd=project, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


needs_mypyc = pytest.mark.skipif(
    importlib.util.find_spec("mypyc") is None, reason="mypyc (from mypy) is not installed"
)
needs_cc = pytest.mark.skipif(
    not any(shutil.which(cc) for cc in ("cc", "gcc", "clang")), reason="no C compiler"
)


@pytest.mark.slow
@needs_mypyc
def test_a_type_error_fails_the_compiled_build_loudly(tmp_path: Path) -> None:
    project = _mini_project(tmp_path, 'def f() -> int:\n    return "not an int"\n')
    out = _build(project)
    assert out.returncode != 0
    assert "PUPPET_COMPILE=1 build failed: mypyc found errors" in out.stderr, out.stderr
    assert not list(project.glob("puppet/tiny.*.so"))


@pytest.mark.slow
@needs_mypyc
@needs_cc
def test_the_compiled_build_records_its_sources_and_the_guard_checks_them(tmp_path: Path) -> None:
    project = _mini_project(tmp_path, "def f(x: int) -> int:\n    return x + 1\n")
    out = _build(project)
    assert out.returncode == 0, out.stderr
    assert json.loads((project / "puppet" / compiled.MANIFEST).read_text()) == {
        "puppet.tiny": compiled.digest(project / "puppet" / "tiny.py")
    }
    code = (
        "import json, puppet.compiled as c; redirected = c.guard(); import puppet.tiny as t; "
        "print(json.dumps([redirected, c.is_compiled(t)]))"
    )
    env = {k: v for k, v in os.environ.items() if k not in (compiled.PURE_ENV, "PYTHONPATH")}

    def load() -> list[object]:
        run = subprocess.run(
            [sys.executable, "-c", code], cwd=project, env=env, capture_output=True, text=True,
            check=True, timeout=60,
        )  # fmt: skip
        result: list[object] = json.loads(run.stdout)
        return result

    assert load() == [[], True]
    tiny = project / "puppet" / "tiny.py"
    mtime = tiny.stat().st_mtime
    tiny.write_text("def f(x: int) -> int:\n    return x + 2\n")
    os.utime(tiny, (mtime - 60, mtime - 60))  # older than the extension: mtimes cannot tell
    assert load() == [["puppet.tiny"], False]


@pytest.mark.slow
@needs_mypyc
@needs_cc
def test_a_wheel_build_records_the_sources_beside_its_extensions(tmp_path: Path) -> None:
    project = _mini_project(tmp_path, "def f(x: int) -> int:\n    return x + 1\n")
    out = _build(project, "--build-lib", "wheel-tree")
    assert out.returncode == 0, out.stderr
    built = project / "wheel-tree" / "puppet"
    assert list(built.glob("tiny.*.so"))
    assert json.loads((built / compiled.MANIFEST).read_text()) == {
        "puppet.tiny": compiled.digest(project / "puppet" / "tiny.py")
    }
    assert not (project / "puppet" / compiled.MANIFEST).exists()  # the source tree is untouched
