"""The station batch: encode → decode is exact, and any bytes decode or raise CodecError."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.network.codec import RECORD, CodecError, Decoder, Encoder
from puppet.types import Sample

CHANNEL = st.from_regex(r"[a-z0-9_]{1,12}/[a-z0-9_.]{1,40}", fullmatch=True) | st.text(
    min_size=1, max_size=60
).filter(lambda s: len(s.encode()) <= 255)
VALUE = st.floats(allow_nan=False, allow_infinity=False, width=64)
SAMPLE = st.builds(
    lambda c, v, d, r: Sample(c, v, d, 100.0 + r),
    CHANNEL,
    VALUE,
    st.none() | st.floats(-1e9, 1e9),
    st.floats(-2.0, 2.0),
)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(SAMPLE, max_size=40), min_size=1, max_size=6))
def test_batches_round_trip_exactly(ticks: list[list[Sample]]) -> None:
    enc, dec = Encoder(), Decoder()
    for i, samples in enumerate(ticks):
        batch = dec.decode(enc.encode(samples, 100.0 + i * 0.004))
        got = batch.to_samples("arms/", 0.0)
        assert [s.channel for s in got] == ["arms/" + s.channel for s in samples]
        assert [s.value for s in got] == [s.value for s in samples]  # float64, bit for bit
        assert [s.device_time for s in got] == [s.device_time for s in samples]
        for a, b in zip(got, samples):
            assert a.receive_time == pytest.approx(b.receive_time, abs=2e-9)
    assert dec.lost == 0


def test_names_go_only_with_a_new_layout_and_twice_a_second() -> None:
    enc, dec = Encoder(layout_every_s=0.5), Decoder()
    s = [Sample("pad/x", 1.0, None, 10.0)]
    first, second = enc.encode(s, 10.0), enc.encode(s, 10.004)
    assert len(second) < len(first)  # no names the second time
    assert len(second) == len(first) - len(b"\x05pad/x")
    late = Decoder()
    with pytest.raises(CodecError, match="not seen yet"):
        late.decode(second)  # a late joiner waits for the next layout
    assert len(enc.encode(s, 10.6)) == len(first)
    dec.decode(first)
    assert dec.decode(second).names == ("pad/x",)
    grown = enc.encode([*s, Sample("pad/y", 2.0, None, 10.7)], 10.7)
    assert dec.decode(grown).names == ("pad/x", "pad/y")


def test_lost_batches_are_counted_from_the_sequence() -> None:
    enc, dec = Encoder(), Decoder()
    batches = [enc.encode([Sample("a/b", 1.0, None, t)], t) for t in (1.0, 1.1, 1.2, 1.3, 1.4)]
    dec.decode(batches[0])
    dec.decode(batches[3])
    dec.decode(batches[4])
    assert dec.lost == 2


def test_samples_that_cannot_travel_are_skipped_and_counted() -> None:
    enc = Encoder()
    data = enc.encode([Sample("a/b", 1.0, None, 5.0), Sample("a/c", 1.0, None, 50.0)], 5.0)
    assert Decoder().decode(data).samples.size == 1 and enc.skipped == 1


def _valid() -> bytes:
    enc = Encoder()
    return enc.encode([Sample("pad/x", 0.5, 1.0, 3.0), Sample("pad/y", -1.0, None, 3.001)], 3.0)


@settings(max_examples=400)
@given(st.binary(max_size=200))
def test_any_bytes_decode_or_raise_codec_error(data: bytes) -> None:
    try:
        Decoder().decode(data)
    except CodecError as exc:
        assert "byte" in str(exc) and "\n" not in str(exc)


@settings(max_examples=400)
@given(st.data())
def test_damaged_batches_raise_codec_error_only(data: st.DataObject) -> None:
    raw = bytearray(_valid())
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["flip", "cut", "grow"]))
        if op == "flip" and raw:
            i = data.draw(st.integers(0, len(raw) - 1))
            raw[i] = data.draw(st.integers(0, 255))
        elif op == "cut":
            del raw[data.draw(st.integers(0, len(raw))) :]
        else:
            raw += data.draw(st.binary(min_size=1, max_size=30))
    dec = Decoder()
    try:
        batch = dec.decode(bytes(raw))
    except CodecError:
        return
    # what decodes is consistent: every index names a channel
    assert all(0 <= i < len(batch.names) for i in batch.samples["index"].tolist())
    batch.to_samples("x/")


def test_a_batch_pointing_past_its_names_is_refused() -> None:
    raw = bytearray(_valid())
    records = len(raw) - 2 * RECORD.itemsize
    struct.pack_into("<H", raw, records, 7)  # channel index 7 of 2
    with pytest.raises(CodecError, match="channel index"):
        Decoder().decode(bytes(raw))


def test_non_finite_base_time_is_refused() -> None:
    raw = bytearray(_valid())
    struct.pack_into("<d", raw, 8, math.nan)
    with pytest.raises(CodecError, match="byte 8"):
        Decoder().decode(bytes(raw))
