"""OSC datagrams → messages, with python-osc, for traffic from anywhere.

A datagram is one message or a bundle (nested bundles allowed); each message
comes out with its bundle's time tag. Whatever is wrong with a datagram —
truncated, a bad type tag, a size that points past the end, bundles nested
until the parser's recursion gives up — comes out as one
:class:`OscDecodeError`, so a receiver counts it and goes on.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

from pythonosc import osc_message
from pythonosc.osc_message import OscMessage
from pythonosc.parsing import osc_types

from puppet.errors import PuppetError


class OscDecodeError(PuppetError):
    """A datagram that is not valid OSC."""


class Message(NamedTuple):
    address: str
    args: tuple[Any, ...]
    timetag: float | None  # seconds since the Unix epoch; None: "immediately" or no bundle


# python-osc's parse errors, and what else it raises on damaged input (found by fuzzing)
_LIBRARY_ERRORS = (
    osc_message.ParseError,
    osc_types.ParseError,
    ValueError,
    IndexError,
    TypeError,
    struct.error,
    OverflowError,
)
# the type tags python-osc decodes; it would log and skip any other one
_TAGS = frozenset("ifdsbhrmtTFN[]")
_BUNDLE = b"#bundle\x00"
MAX_DEPTH = 8  # bundles inside bundles


def decode(dgram: bytes) -> list[Message]:
    """Every message in the datagram, in order; :class:`OscDecodeError` when it is not OSC."""
    out: list[Message] = []
    try:
        _element(dgram, None, 0, out)
    except _LIBRARY_ERRORS as exc:
        raise OscDecodeError(f"{type(exc).__name__}: {exc}") from None
    return out


def _element(data: bytes, timetag: float | None, depth: int, out: list[Message]) -> None:
    if data.startswith(b"/"):
        message_into(data, timetag, out)
    elif data.startswith(_BUNDLE):
        if depth >= MAX_DEPTH:
            raise OscDecodeError(f"bundles nested deeper than {MAX_DEPTH}")
        _bundle(data, depth, out)
    else:
        raise OscDecodeError("neither an OSC message ('/…') nor a bundle ('#bundle')")


def _bundle(data: bytes, depth: int, out: list[Message]) -> None:
    # the framing is walked here so that every element is checked (python-osc logs and
    # skips what it cannot identify, and trusts element sizes)
    stamp, index = osc_types.get_date(data, len(_BUNDLE))
    timetag = None if stamp == osc_types.IMMEDIATELY else float(stamp)
    while index < len(data):
        size, index = osc_types.get_int(data, index)
        if size <= 0 or size % 4 or index + size > len(data):
            raise OscDecodeError(f"bundle element of {size} bytes at byte {index - 4}")
        _element(data[index : index + size], timetag, depth + 1, out)
        index += size


def message_into(data: bytes, timetag: float | None, out: list[Message]) -> None:
    """Decode one message (not a bundle) onto ``out``; raises as :func:`decode` does
    before wrapping (python-osc's and struct's errors)."""
    fast = _fixed_layout(data)
    if fast is not None:
        out.append(Message(fast[0], fast[1], timetag))
        return
    _, index = osc_types.get_string(data, 0)
    if index < len(data):
        tags, _ = osc_types.get_string(data, index)
        bad = set(tags[1:]) - _TAGS
        if not tags.startswith(",") or bad:
            raise OscDecodeError(f"type tag string {tags!r}: unsupported {''.join(sorted(bad))!r}")
    m = OscMessage(data)
    out.append(Message(m.address, tuple(m.params), timetag))


_FLAGS = {"T": True, "F": False, "N": None}
_RUN = frozenset("if")
_NO_PLAN = ()  # cached: a type tag string the fast layout leaves to python-osc
_PLANS: dict[str, tuple[tuple[int, Any], ...] | None] = {}
_MAX_PLANS = 1024  # a flood of odd type tags must not grow the cache without end


def _string(data: bytes, at: int) -> tuple[str, int] | None:
    end = data.find(b"\x00", at)
    if end < 0:
        return None
    after = (end + 4) & ~3
    return (data[at:end].decode("utf-8"), after) if after <= len(data) else None


def _make_plan(tags: str) -> tuple[tuple[int, Any], ...] | None:
    """The steps that decode a type tag string: (0, Struct) a run of ints and floats,
    (1, None) a string, (2, value) a flag; None: a tag the fast layout leaves alone."""
    steps: list[tuple[int, Any]] = []
    run = ""
    for tag in tags[1:]:
        if tag in _RUN:
            run += tag
            continue
        if run:
            steps.append((0, struct.Struct(">" + run)))
            run = ""
        if tag == "s":
            steps.append((1, None))
        elif tag in _FLAGS:
            steps.append((2, _FLAGS[tag]))
        else:
            return None
    if run:
        steps.append((0, struct.Struct(">" + run)))
    return tuple(steps)


def _fixed_layout(data: bytes) -> tuple[str, tuple[Any, ...]] | None:
    """Messages of ints, floats, strings and flags (every VMC message, most control traffic)
    decoded with ``bytes.find`` and one ``struct`` call per run of numbers (the plan of a
    type tag string is made once) instead of python-osc's byte-by-byte string scan, several
    times faster (``vmc_in_datagram_to_sample_us_p99``, ``osc_in_messages_per_s``); anything
    else (or anything odd) → None: python-osc decides. The fuzz tests hold both to the same
    result."""
    address = _string(data, 0)
    if address is None:
        return None
    name, at = address
    size = len(data)
    if at == size:
        return name, ()
    tags = _string(data, at)
    if tags is None or not tags[0].startswith(","):
        return None
    plan = _PLANS.get(tags[0], _NO_PLAN)
    if plan is _NO_PLAN:
        plan = _make_plan(tags[0])
        if len(_PLANS) < _MAX_PLANS:
            _PLANS[tags[0]] = plan
    if plan is None:
        return None
    args: list[Any] = []
    at = tags[1]
    for kind, step in plan:
        if kind == 0:
            if at + step.size > size:
                return None
            args += step.unpack_from(data, at)
            at += step.size
        elif kind == 1:
            got = _string(data, at)
            if got is None:
                return None
            args.append(got[0])
            at = got[1]
        else:
            args.append(step)
    return name, tuple(args)
