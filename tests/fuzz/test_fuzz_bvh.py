"""Fuzz the BVH reader: generated clips parse and round-trip; damaged text, arbitrary text and
arbitrary bytes raise only the project's errors (BvhError); no case takes over 1 s of CPU."""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from fuzz_budget import cases
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from puppet.errors import PuppetError
from puppet.io.bvh import (
    MAX_FRAME_TIME_S,
    MIN_FRAME_TIME_S,
    BvhClip,
    clip_to_rig,
    format_bvh,
    is_close,
    parse_bvh,
    read_bvh,
)

CASE_CPU_S = 1.0
ROT = ["Xrotation", "Yrotation", "Zrotation"]
POS = ["Xposition", "Yposition", "Zposition"]
FUZZ = settings(max_examples=cases(300), suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@contextmanager
def one_case() -> Iterator[None]:
    """CPU time, not wall time: the machine is shared, a case must still be cheap."""
    start = time.process_time()
    yield
    spent = time.process_time() - start
    assert spent < CASE_CPU_S, f"a case took {spent:.2f} s of CPU"


@st.composite
def clips(draw: st.DrawFn) -> str:
    """A valid BVH text: a random tree, channel sets, offsets and frames."""
    n = draw(st.integers(1, 8))
    parents = [None] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    children: dict[int, list[int]] = {i: [] for i in range(n)}
    for i, p in enumerate(parents):
        if p is not None:
            children[p].append(i)
    channels: list[list[str]] = []
    for i in range(n):
        rot = draw(st.permutations(ROT))[: draw(st.integers(0 if i else 1, 3))]
        pos = POS if draw(st.booleans()) or i == 0 else []
        channels.append([*pos, *rot])
    lines = ["HIERARCHY"]
    order: list[int] = []
    stack: list[tuple[int, int, bool]] = [(0, 0, True)]
    while stack:
        j, depth, opening = stack.pop()
        pad = "  " * depth
        if not opening:
            lines.append(f"{pad}}}")
            continue
        order.append(j)
        off = " ".join(repr(draw(finite)) for _ in range(3))
        lines += [f"{pad}{'ROOT' if j == 0 else 'JOINT'} joint{j}", f"{pad}{{"]
        lines += [
            f"{pad}  OFFSET {off}",
            f"{pad}  CHANNELS {len(channels[j])} {' '.join(channels[j])}",
        ]
        if not children[j]:
            lines += [f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET 0 1 0", f"{pad}  }}"]
        stack.append((j, depth, False))
        stack.extend((c, depth + 1, True) for c in reversed(children[j]))
    n_ch = sum(len(channels[j]) for j in order)
    frames = draw(st.integers(0, 5))
    period = draw(st.floats(0.001, 1.0))
    lines += ["MOTION", f"Frames: {frames}", f"Frame Time: {period!r}"]
    for _ in range(frames):
        lines.append(" ".join(repr(draw(finite)) for _ in range(n_ch)))
    return "\n".join(lines) + "\n"


@FUZZ
@given(clips())
def test_generated_clips_parse_round_trip_and_import(text: str) -> None:
    with one_case():
        clip = parse_bvh(text)
        assert clip.frames.shape == (len(clip.frames), clip.n_channels)
        assert is_close(clip, parse_bvh(format_bvh(clip)))
        skeleton, q, times = clip_to_rig(clip)
        assert q.shape == (len(clip.frames), skeleton.n_dofs) and len(times) == len(clip.frames)


TOKENS = [
    "HIERARCHY",
    "ROOT",
    "JOINT",
    "End",
    "Site",
    "{",
    "}",
    "OFFSET",
    "CHANNELS",
    "MOTION",
    "Frames:",
    "Frame",
    "Time:",
    "Xrotation",
    "Zposition",
    "0",
    "-1",
    "3",
    "6",
    "7",
    "1e400",
    "nan",
    "-inf",
    "0x10",
    "1_0",
    "",
    "\t",
    "\n",
    "é",
    "\x00",
    "99999999999999999999",
]


def _mutate(text: str, data: st.DataObject) -> str:
    words = text.split(" ")
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["replace", "delete", "insert", "cut", "line"]))
        k = data.draw(st.integers(0, max(len(words) - 1, 0)))
        token = data.draw(st.sampled_from(TOKENS) | st.text(max_size=6))
        if op == "replace" and words:
            words[k] = token
        elif op == "delete" and words:
            del words[k]
        elif op == "insert":
            words.insert(k, token)
        elif op == "cut":
            words = words[:k]
        else:
            words.insert(k, "\n" + token + "\n")
    return " ".join(words)


def _only_project_errors(fn: Callable[[], object]) -> object | None:
    try:
        return fn()
    except PuppetError as exc:
        assert "\n" not in str(exc), "a project error is one line"
        return None


@FUZZ
@given(clips(), st.data())
def test_damaged_clips_raise_only_project_errors(text: str, data: st.DataObject) -> None:
    damaged = _mutate(text, data)
    with one_case():
        clip = _only_project_errors(lambda: parse_bvh(damaged, "fuzz.bvh"))
        if clip is None:
            return
        assert isinstance(clip, BvhClip)
        assert np.all(np.isfinite(clip.frames))
        assert clip.frames.shape[1] == clip.n_channels
        assert MIN_FRAME_TIME_S <= clip.frame_time <= MAX_FRAME_TIME_S
        _only_project_errors(lambda: clip_to_rig(clip))


@FUZZ
@given(st.text(max_size=400))
def test_arbitrary_text_raises_only_project_errors(text: str) -> None:
    with one_case():
        _only_project_errors(lambda: parse_bvh(text, "fuzz.bvh"))


@FUZZ
@given(st.binary(max_size=400), st.sampled_from([b"", b"HIERARCHY\nROOT a\n{\n"]))
def test_arbitrary_bytes_raise_only_project_errors(data: bytes, prefix: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.bvh"
        path.write_bytes(prefix + data)
        with one_case():
            _only_project_errors(lambda: read_bvh(path))
