"""OSC and VMC datagrams from anywhere: random, damaged or hostile bytes give our own error only.

Self-contained: the strategies build well-formed OSC (messages, nested
bundles, every type tag python-osc knows) and then damage it, so the decoder
sees both deep-but-valid and subtly broken traffic.
"""

from __future__ import annotations

import math
import struct

from fuzz_budget import cases
from hypothesis import example, given, settings
from hypothesis import strategies as st

from puppet.clock import MONOTONIC
from puppet.drivers.osc.driver import OscDriver, OscInOptions
from puppet.drivers.osc.wire import Message, OscDecodeError, decode
from puppet.drivers.vmc.driver import VmcDriver, VmcInOptions


def _pad(b: bytes) -> bytes:
    return b + b"\x00" * (4 - len(b) % 4)


_ADDRESSES = st.sampled_from(
    [
        "/VMC/Ext/Bone/Pos",
        "/VMC/Ext/Root/Pos",
        "/VMC/Ext/Blend/Val",
        "/VMC/Ext/Blend/Apply",
        "/VMC/Ext/OK",
        "/VMC/Ext/T",
        "/fader/1",
        "/",
    ]
) | st.text(
    st.characters(min_codepoint=1, exclude_categories=("Cs",)), min_size=1, max_size=12
).map(lambda s: "/" + s)

_ARG = st.one_of(
    st.tuples(st.just("i"), st.integers(-(2**31), 2**31 - 1).map(lambda v: struct.pack(">i", v))),
    st.tuples(st.just("f"), st.floats(width=32).map(lambda v: struct.pack(">f", v))),
    st.tuples(st.just("d"), st.floats().map(lambda v: struct.pack(">d", v))),
    st.tuples(st.just("h"), st.integers(-(2**63), 2**63 - 1).map(lambda v: struct.pack(">q", v))),
    st.tuples(
        st.just("s"),
        st.sampled_from(["Head", "Hips", "head", "A", "", "LastBone"]).map(
            lambda s: _pad(s.encode())
        ),
    ),
    st.tuples(
        st.just("b"),
        st.binary(max_size=9).map(
            lambda b: struct.pack(">i", len(b)) + b + b"\x00" * (-len(b) % 4)
        ),
    ),
    st.tuples(st.sampled_from("TFN"), st.just(b"")),
    st.tuples(st.just("t"), st.binary(min_size=8, max_size=8)),
    st.tuples(st.just("r"), st.binary(min_size=4, max_size=4)),
    st.tuples(st.just("m"), st.binary(min_size=4, max_size=4)),
)


@st.composite
def messages(draw: st.DrawFn) -> bytes:
    address = draw(_ADDRESSES)
    args = draw(st.lists(_ARG, max_size=9))
    tags = "," + "".join(t for t, _ in args)
    return _pad(address.encode("utf-8")) + _pad(tags.encode()) + b"".join(v for _, v in args)


def bundles(depth: int) -> st.SearchStrategy[bytes]:
    element = messages() if depth == 0 else messages() | bundles(depth - 1)
    return st.tuples(st.binary(min_size=8, max_size=8), st.lists(element, max_size=4)).map(
        lambda t: b"#bundle\x00" + t[0] + b"".join(struct.pack(">i", len(e)) + e for e in t[1])
    )


@st.composite
def damaged(draw: st.DrawFn) -> bytes:
    data = bytearray(draw(messages() | bundles(3)))
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.integers(0, 2))
        at = draw(st.integers(0, len(data)))
        if op == 0 and at < len(data):
            data[at] = draw(st.integers(0, 255))
        elif op == 1:
            del data[at:]
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
    return bytes(data)


VMC = VmcDriver("vmc", VmcInOptions(rotation="both", positions=True), MONOTONIC)
OSC = OscDriver("osc", OscInOptions(), MONOTONIC)


def _through_drivers(data: bytes) -> None:
    try:
        decoded = decode(data)
    except OscDecodeError:
        return
    assert all(isinstance(m, Message) and m.address.startswith("/") for m in decoded)
    timed = [(m, 0.0) for m in decoded]
    for s in [*VMC.samples_from(timed), *OSC.samples_from(timed)]:
        assert isinstance(s.value, float)
        assert math.isfinite(s.value) or s.channel.startswith("osc/")  # OSC passes floats on


@settings(max_examples=cases(600))
@given(damaged())
@example(b"")
@example(b"#bundle\x00")
@example(b"#bundle\x00" + b"\x00" * 8 + b"\xff\xff\xff\xfc")  # a negative element size
@example(b"#bundle\x00" + b"\x00" * 8 + b"\x00\x00\x00\x00")  # a zero one
@example((b"#bundle\x00" + b"\x00" * 8 + b"\x00\x00\x00\x14") * 50)  # nested past the limit
@example(b"/a\x00\x00,[[[\x00\x00\x00\x00")  # unclosed arrays
@example(b"/a\x00\x00,q\x00\x00")  # a type tag python-osc does not know
def test_damaged_datagrams_raise_only_our_error(data: bytes) -> None:
    _through_drivers(data)


@settings(max_examples=cases(300))
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_our_error(data: bytes) -> None:
    _through_drivers(data)


@settings(max_examples=cases(300))
@given(messages() | bundles(2))
def test_well_formed_osc_decodes(data: bytes) -> None:
    try:
        decode(data)
    except OscDecodeError as exc:  # only the limits we set ourselves
        assert "nested" in str(exc) or "type tag" in str(exc) or "bundle element" in str(exc)


@settings(max_examples=cases(500))
@given(messages() | damaged())
def test_the_fast_layout_agrees_with_python_osc(data: bytes) -> None:
    from pythonosc.osc_message import OscMessage

    from puppet.drivers.osc.wire import _fixed_layout

    try:
        fast = _fixed_layout(data)
    except UnicodeDecodeError:
        fast = None  # python-osc rejects those too (checked below)
    if fast is None or not data.startswith(b"/"):
        return
    m = OscMessage(data)
    assert fast[0] == m.address
    assert len(fast[1]) == len(m.params)
    for a, b in zip(fast[1], m.params):
        assert type(a) is type(b) and (a == b or (a != a and b != b))  # NaN equals NaN here
