"""Fuzz the MCAP take reader: truncations in every region of the file, bit flips and garbage.

Only the project's errors escape; a damaged file is never read as complete (`take info`
says ``complete: false``); salvage and recovery read what is intact and leave no empty file;
no case takes over 1 s of CPU.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from fuzz_budget import cases
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.stream_reader import StreamReader

from puppet.errors import DamagedTake, PuppetError
from puppet.rig import JointKind, JointSpec, Skeleton
from puppet.take import cli as take_cli
from puppet.take.reader import read_take
from puppet.take.recovery import recover_file
from puppet.take.rigdata import skeleton_to_dict
from puppet.take.verify import scan_take
from puppet.take.writer import TakeWriter
from puppet.types import Sample

CASE_CPU_S = 1.0
FUZZ = settings(max_examples=cases(300), suppress_health_check=[HealthCheck.too_slow])
WORK = Path(tempfile.mkdtemp(prefix="puppet-fuzz-take-"))


def _write(path: Path) -> bytes:
    sk = Skeleton(
        [
            JointSpec("pelvis", None, (0.0, 1.0, 0.0), JointKind.BALL),
            JointSpec("knee", "pelvis", (0.0, -0.5, 0.0), JointKind.HINGE, axis=(1.0, 0.0, 0.0)),
        ]
    )
    header = {"name": "fuzz", "start_time": 5.0, "rig": skeleton_to_dict(sk)}
    w = TakeWriter(path, {**header, "dofs": list(sk.dof_names), "targets": ["k"]})
    for i in range(40):
        t = 5.0 + i * 0.01
        w.raw("pad", [Sample("pad/x", float(i), t, t), Sample("pad/y", -i, None, t)], seq=2 * i)
        w.targets(t, np.array([float(i)]), i)
        w.solved(t, np.sin(t + np.arange(sk.n_dofs)), i, raw_seq=2 * i + 2, stale=[1])
        if i % 10 == 0:
            w.event(t, "marker", {"label": str(i)})
        if i % 8 == 7:
            w.sync()
    w.finish()
    return path.read_bytes()


GOOD = _write(WORK / "good.mcap")
SIZE = len(GOOD)


def _regions() -> list[tuple[str, int, int]]:
    """(record type, start, end) of every top-level record, plus both magics."""
    f = io.BytesIO(GOOD)
    out = [("magic", 0, 8)]
    pos = 8
    for record in StreamReader(f, emit_chunks=True).records:
        out.append((type(record).__name__, pos, f.tell()))
        pos = f.tell()
    return [*out, ("magic", SIZE - 8, SIZE)]


REGIONS = _regions()


@contextlib.contextmanager
def one_case() -> Iterator[None]:
    start = time.process_time()
    yield
    spent = time.process_time() - start
    assert spent < CASE_CPU_S, f"a case took {spent:.2f} s of CPU"


@st.composite
def offsets(draw: st.DrawFn) -> int:
    """An offset in a record region drawn first, so small regions (the footer) get cases."""
    _name, start, end = draw(st.sampled_from(REGIONS))
    return draw(st.integers(start, end - 1))


def _file(data: bytes, name: str = "t.mcap") -> Path:
    d = Path(tempfile.mkdtemp(dir=WORK))
    path = d / name
    path.write_bytes(data)
    return path


def _info(path: Path) -> dict[str, object]:
    """``puppet take info --json`` (its command, not the whole CLI: that scans entry points)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = take_cli.cmd_info(argparse.Namespace(take=path, json=True))
    assert code == 0
    result: dict[str, object] = json.loads(out.getvalue())
    return result


def _check_damaged(path: Path) -> None:
    """Reported incomplete, refused by default; salvage raises only project errors."""
    info = _info(path)
    assert info["complete"] is False and info["damage"]
    for d in info["damage"]:  # type: ignore[attr-defined]
        assert 0 <= d["start"] <= d["end"] <= path.stat().st_size
    try:
        read_take(path)
    except DamagedTake:
        pass
    else:
        raise AssertionError("a damaged take was read as complete")
    with contextlib.suppress(PuppetError):
        take = read_take(path, salvage=True)
        assert take.complete is False and take.q.shape[1] == len(take.dofs)


def test_the_untouched_take_is_complete() -> None:
    assert scan_take(WORK / "good.mcap").complete
    assert {name for name, _s, _e in REGIONS} >= {"Chunk", "MessageIndex", "Footer", "DataEnd"}


@FUZZ
@given(offsets())
def test_truncation_anywhere_is_incomplete(cut: int) -> None:
    path = _file(GOOD[:cut])
    with one_case():
        _check_damaged(path)
    shutil.rmtree(path.parent)


@FUZZ
@given(offsets(), st.integers(0, 7))
def test_one_bit_flip_anywhere_is_incomplete(offset: int, bit: int) -> None:
    data = bytearray(GOOD)
    data[offset] ^= 1 << bit
    path = _file(bytes(data))
    with one_case():
        _check_damaged(path)
    shutil.rmtree(path.parent)


@FUZZ
@given(st.lists(st.tuples(offsets(), st.integers(0, 7)), min_size=2, max_size=8))
def test_many_bit_flips_raise_only_project_errors(flips: list[tuple[int, int]]) -> None:
    data = bytearray(GOOD)
    for offset, bit in flips:
        data[offset] ^= 1 << bit
    path = _file(bytes(data))
    with one_case():
        if bytes(data) != GOOD:
            with contextlib.suppress(PuppetError):
                read_take(path, salvage=True)
            _info(path)
    shutil.rmtree(path.parent)


@FUZZ
@given(offsets(), st.binary(min_size=1, max_size=64))
def test_garbage_over_any_region_raises_only_project_errors(offset: int, junk: bytes) -> None:
    data = (GOOD[:offset] + junk + GOOD[offset + len(junk) :])[:SIZE]
    path = _file(data)
    with one_case():
        if data != GOOD:
            _check_damaged(path)
    shutil.rmtree(path.parent)


@FUZZ
@given(offsets())
def test_recovering_a_torn_partial_keeps_the_intact_part(cut: int) -> None:
    path = _file(GOOD[:cut], "t.mcap.partial")
    with one_case():
        try:
            result = recover_file(path)
        except PuppetError:
            result = None
        leftovers = list(path.parent.iterdir())
        assert all(p.stat().st_size > 0 for p in leftovers), "an empty file was left behind"
        if result is not None and result.path is not None:
            take = read_take(result.path)
            assert take.complete and take.header["recovered"] is True
            assert len(take.times) <= 40
    shutil.rmtree(path.parent)
