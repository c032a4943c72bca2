"""Random bytes as descriptors and as reports: only our own error, never a crash."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.hid.channels import plan_channels
from drivers.hid.decoder import Decoder
from drivers.hid.descriptor import DescriptorError, parse_descriptor
from tests.hid.conftest import data_dir

DS4 = (data_dir() / "sony-ds4-usb_054c_09cc.rdesc").read_bytes()


def _items() -> st.SearchStrategy[bytes]:
    """Plausible items (valid prefixes, small values), so parsing gets deep, not just rejected."""
    prefix = st.sampled_from(
        [
            0x05,
            0x09,
            0x15,
            0x25,
            0x35,
            0x45,
            0x55,
            0x65,
            0x75,
            0x85,
            0x95,
            0xA4,
            0xB4,
            0x19,
            0x29,
            0x81,
            0x91,
            0xB1,
            0xA1,
            0xC0,
            0x0B,
            0x26,
            0x16,
            0xA9,
            0x00,
            0xFE,
        ]
    )
    return st.builds(lambda p, d: bytes([p]) + d, prefix, st.binary(min_size=0, max_size=4))


def _check(raw: bytes, reports: list[bytes]) -> None:
    try:
        desc = parse_descriptor(raw)
    except DescriptorError as exc:
        assert 0 <= exc.offset <= len(raw)
        return
    decoder = Decoder(desc)
    plans = plan_channels(decoder, None, True)
    for data in reports:
        decoded = decoder.decode(data)
        if decoded is not None:
            rid, values = decoded
            assert len(values) == len(decoder.slots(rid))
            plans[rid].values(values, decoder)
            decoder.entries(data)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=96), st.lists(st.binary(max_size=24), max_size=4))
def test_random_bytes(raw, reports):
    _check(raw, reports)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(_items(), max_size=40).map(b"".join), st.lists(st.binary(max_size=24), max_size=4))
def test_random_items(raw, reports):
    _check(raw, reports)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, len(DS4)), st.binary(min_size=1, max_size=8), st.binary(max_size=70))
def test_mutated_real_descriptor(at, patch, report):
    _check(DS4[:at] + patch + DS4[at + len(patch) :], [report, b"\x01" + report])
