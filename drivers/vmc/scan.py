"""A VMC frame's datagram → its messages, the bone poses read straight from the bytes.

A performer sends each frame as bundles of fixed-shape messages; for
``/VMC/Ext/Bone/Pos``, ``Root/Pos`` and ``Blend/Val`` the address and type
tags are known bytes, so the name and floats are read at known offsets with
one ``struct`` call instead of decoding each message: for
``vmc_in_datagram_to_sample_us_p99``. Every other message goes through
:func:`puppet.drivers.osc.wire.message_into`, and anything unusual (not an
immediate bundle, a nested bundle, a bad size, bad text) through the whole
:func:`~puppet.drivers.osc.wire.decode`, so the result — messages or the
error — is always decode's. ``tests/interop/test_fast_paths.py`` holds the two
to the same.
"""

from __future__ import annotations

import struct

from puppet.drivers.osc.wire import _LIBRARY_ERRORS, Message, OscDecodeError, decode, message_into

_HEAD = b"#bundle\x00" + struct.pack(">Q", 1)  # an immediate bundle
_POSE = struct.Struct(">7f").unpack_from
_ONE = struct.Struct(">f").unpack_from
_SIZE = struct.Struct(">i").unpack_from
# (the address and type tags as sent, the address, the floats after the name, their reader)
_FIXED = (
    (b"/VMC/Ext/Bone/Pos\x00\x00\x00,sfffffff\x00\x00\x00", "/VMC/Ext/Bone/Pos", 28, _POSE),
    (b"/VMC/Ext/Root/Pos\x00\x00\x00,sfffffff\x00\x00\x00", "/VMC/Ext/Root/Pos", 28, _POSE),
    (b"/VMC/Ext/Blend/Val\x00\x00,sf\x00", "/VMC/Ext/Blend/Val", 4, _ONE),
)


def scan(dgram: bytes) -> list[Message]:
    """The dgramgram's messages, exactly as :func:`~puppet.drivers.osc.wire.decode` gives them."""
    if not dgram.startswith(_HEAD):
        return decode(dgram)
    out: list[Message] = []
    at, end = len(_HEAD), len(dgram)
    try:
        while at < end:
            if at + 4 > end:
                return decode(dgram)
            (size,) = _SIZE(dgram, at)
            start, stop = at + 4, at + 4 + size
            if size <= 0 or size % 4 or stop > end:
                return decode(dgram)
            for head, address, floats, read in _FIXED:
                if dgram.startswith(head, start):
                    name_at = start + len(head)
                    zero = dgram.find(b"\x00", name_at, stop)
                    after = (zero + 4) & ~3  # every element starts on a 4-byte boundary
                    if zero < 0 or after + floats > stop:
                        return decode(dgram)
                    name = dgram[name_at:zero].decode("utf-8")
                    out.append(Message(address, (name, *read(dgram, after)), None))
                    break
            else:
                if dgram[start : start + 1] != b"/":
                    return decode(dgram)  # a nested bundle, or not OSC: decode's verdict
                message_into(dgram[start:stop], None, out)
            at = stop
    except _LIBRARY_ERRORS:
        return decode(dgram)  # raises the error decode reports
    except OscDecodeError:
        return decode(dgram)
    return out
