"""Fuzz the HID descriptor parser, the decoder compiler and report decoding.

Descriptors are built from items with the values that break naive parsers
(huge Report Counts and Sizes, 32-bit usage ranges, hundreds of report IDs,
deep Push/Collection nesting) up to the 4 KiB a device may declare, and
reports are random bytes, also cut to each report's exact length so they
decode. Whatever happens, only the project's own errors may escape, and no
case may take more than a second.
"""

from __future__ import annotations

import random
import time

from fuzz_budget import cases
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from puppet.drivers.hid.channels import plan_channels
from puppet.drivers.hid.decoder import Decoder
from puppet.drivers.hid.descriptor import MAX_DESCRIPTOR_BYTES, DescriptorError, parse_descriptor
from puppet.errors import PuppetError
from puppet.mocks.hid.player import load_bundled

CASE_LIMIT_S = 1.0
DS4 = load_bundled("ds4").descriptor

# (prefix without the size bits, values worth trying): main, global and local items
_ITEMS: list[tuple[int, st.SearchStrategy[int]]] = [
    (0x80, st.sampled_from([0x00, 0x01, 0x02, 0x03, 0x06, 0x42, 0x102])),  # Input
    (0x90, st.sampled_from([0x02, 0x03])),  # Output
    (0xB0, st.sampled_from([0x02, 0x03])),  # Feature
    (0xA0, st.integers(0, 7)),  # Collection
    (0xC0, st.just(0)),  # End Collection
    (0x04, st.sampled_from([0x01, 0x02, 0x07, 0x09, 0x0C, 0x0D, 0xFF00])),  # Usage Page
    (0x14, st.integers(-(1 << 31), 255)),  # Logical Minimum
    (0x24, st.integers(0, 0xFFFFFFFF)),  # Logical Maximum
    (0x34, st.integers(-128, 127)),  # Physical Minimum
    (0x44, st.integers(0, 0xFFFF)),  # Physical Maximum
    (0x54, st.integers(0, 15)),  # Unit Exponent
    (0x64, st.integers(0, 0xFFFFFFFF)),  # Unit
    (0x74, st.sampled_from([0, 1, 2, 3, 4, 7, 8, 12, 16, 24, 32, 33, 64, 255, 256, 300])),
    (0x84, st.integers(0, 256)),  # Report ID
    (0x94, st.sampled_from([0, 1, 2, 6, 64, 255, 1023, 1024, 1025, 4096, 12288, 65535])),
    (0xA4, st.just(0)),  # Push
    (0xB4, st.just(0)),  # Pop
    (0x08, st.integers(0, 0xFFFFFFFF)),  # Usage
    (0x18, st.integers(0, 0xFFFF)),  # Usage Minimum
    (0x28, st.integers(0, 0xFFFFFFFF)),  # Usage Maximum
    (0xA8, st.integers(0, 2)),  # Delimiter
]


def _encode(prefix: int, value: int, size: int) -> bytes:
    n = (0, 1, 2, 4)[size]
    return bytes([prefix | size]) + (value & ((1 << (8 * n)) - 1)).to_bytes(n, "little")


@st.composite
def _item(draw: st.DrawFn) -> bytes:
    prefix, values = draw(st.sampled_from(_ITEMS))
    value = draw(values)
    fits = 0 if value == 0 else 1 if -128 <= value <= 255 else 2 if -32768 <= value <= 65535 else 3
    return _encode(prefix, value, draw(st.sampled_from([fits, fits, fits, 3])))


def _descriptors() -> st.SearchStrategy[bytes]:
    """Items inside an application collection (most parse and declare fields)."""
    body = st.lists(_item(), max_size=60).map(b"".join)
    return body.map(lambda b: (b"\x05\x01\x09\x05\xa1\x01" + b + b"\xc0")[:MAX_DESCRIPTOR_BYTES])


@st.composite
def _wide(draw: st.DrawFn) -> bytes:
    """Many reports and wide fields: the shapes that cost the most to compile.

    Hypothesis draws the shape's size and a seed (drawing hundreds of fields one
    by one would spend the time budget on generation)."""
    rng = random.Random(draw(st.integers(0, 2**32)))
    parts = [b"\x05\x01\x09\x05\xa1\x01"]
    for rid in range(1, draw(st.integers(0, 255)) + 1):
        size = rng.choice([1, 3, 8, 12, 16, 32])
        parts.append(_encode(0x84, rid, 1) + _encode(0x74, size, 1))
        parts.append(_encode(0x94, rng.randint(1, 24), 2))
        parts.append(_encode(0x14, rng.choice([0, -1, -128]), 1))
        parts.append(_encode(0x24, rng.choice([1, 7, 255, 4095]), 2))
        parts.append(_encode(0x18, 1, 1) + _encode(0x28, 0xFFFF, 2) + _encode(0x80, 2, 1))
    raw = b"".join(parts) + b"\xc0"
    return raw if len(raw) <= MAX_DESCRIPTOR_BYTES else raw[: MAX_DESCRIPTOR_BYTES - 1] + b"\xc0"


def _run(raw: bytes, reports: list[bytes]) -> None:
    """Parse, compile, plan and decode; only PuppetError may escape, within the time limit."""
    start = time.perf_counter()
    try:
        try:
            desc = parse_descriptor(raw)
        except DescriptorError as exc:
            assert 0 <= exc.offset <= max(len(raw), MAX_DESCRIPTOR_BYTES)
            return
        decoder = Decoder(desc)
        plans = plan_channels(decoder, None, True)
        fitted = []
        for rid, compiled in decoder.reports.items():
            for data in reports:
                body = (data * (compiled.length // max(1, len(data)) + 1))[: compiled.length]
                fitted.append((bytes([rid]) + body[1:]) if decoder.numbered and body else body)
        for data in [*reports, *fitted]:
            decoded = decoder.decode(data)
            if decoded is not None:
                rid, values = decoded
                assert len(values) == len(decoder.slots(rid))
                plans[rid].values(values, decoder)
                decoder.entries(data)
    except PuppetError:
        pass
    finally:
        elapsed = time.perf_counter() - start
        assert elapsed < CASE_LIMIT_S, f"{elapsed:.2f} s for a {len(raw)}-byte descriptor"


_REPORTS = st.lists(st.binary(max_size=64), max_size=3)
_FAST = settings(max_examples=cases(1000), suppress_health_check=[HealthCheck.too_slow])


@_FAST
@given(_descriptors(), _REPORTS)
def test_item_soup(raw: bytes, reports: list[bytes]) -> None:
    _run(raw, reports)


@settings(
    max_examples=cases(60), suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
@given(_wide(), _REPORTS)
def test_many_reports_and_wide_fields(raw: bytes, reports: list[bytes]) -> None:
    _run(raw, reports)


@_FAST
@given(st.binary(max_size=256), _REPORTS)
def test_random_bytes(raw: bytes, reports: list[bytes]) -> None:
    _run(raw, reports)


@settings(max_examples=cases(500))
@given(st.integers(0, len(DS4)), st.binary(min_size=1, max_size=8), st.binary(max_size=70))
def test_bit_damage_to_a_real_descriptor(at: int, patch: bytes, report: bytes) -> None:
    _run(DS4[:at] + patch + DS4[at + len(patch) :], [report, b"\x01" + report])
