"""Error frames and bus states, in SocketCAN's error-frame encoding.

python-can hands error frames through as ``Message(is_error_frame=True)``
with the error class in ``arbitration_id`` and details in ``data`` (see
linux/can/error.h); slcan, pcan and others report state through
``bus.state`` instead, which the driver polls.
"""

from __future__ import annotations

import enum
from typing import Any

# Error classes (arbitration_id bits) from linux/can/error.h.
ERR_TX_TIMEOUT = 0x001
ERR_LOSTARB = 0x002
ERR_CRTL = 0x004
ERR_PROT = 0x008
ERR_TRX = 0x010
ERR_ACK = 0x020
ERR_BUSOFF = 0x040
ERR_BUSERROR = 0x080
ERR_RESTARTED = 0x100
# Controller status (data[1]) when ERR_CRTL is set.
CRTL_RX_WARNING = 0x04
CRTL_TX_WARNING = 0x08
CRTL_RX_PASSIVE = 0x10
CRTL_TX_PASSIVE = 0x20
CRTL_ACTIVE = 0x40


class BusCondition(enum.Enum):
    ACTIVE = "error-active"
    WARNING = "error-warning"
    PASSIVE = "error-passive"
    BUS_OFF = "bus-off"


def classify(msg: Any) -> BusCondition | None:
    """What an error frame says about the controller; None for a plain bus error."""
    cls = msg.arbitration_id
    data = msg.data
    if cls & ERR_BUSOFF:
        return BusCondition.BUS_OFF
    if cls & ERR_RESTARTED:
        return BusCondition.ACTIVE
    if cls & ERR_CRTL and len(data) > 1:
        status = data[1]
        if status & (CRTL_RX_PASSIVE | CRTL_TX_PASSIVE):
            return BusCondition.PASSIVE
        if status & (CRTL_RX_WARNING | CRTL_TX_WARNING):
            return BusCondition.WARNING
        if status & CRTL_ACTIVE:
            return BusCondition.ACTIVE
    return None


def from_bus_state(state: Any) -> BusCondition:
    """python-can's ``BusState`` → our condition (ERROR means bus-off there)."""
    name = getattr(state, "name", str(state))
    return {"PASSIVE": BusCondition.PASSIVE, "ERROR": BusCondition.BUS_OFF}.get(
        name, BusCondition.ACTIVE
    )


def error_frame(cls: int, controller: int = 0) -> Any:
    """A SocketCAN-style error frame (for mocks and tests)."""
    import can

    return can.Message(
        arbitration_id=cls,
        is_error_frame=True,
        is_extended_id=False,
        data=bytes([0, controller, 0, 0, 0, 0, 0, 0]),
    )
