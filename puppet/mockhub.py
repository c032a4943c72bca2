"""Endpoints of mocks started by the daemon (``[[mocks]]`` in a config).

A config can start a wire-level mock (a Dynamixel bus on a pty, a CAN node on
a virtual bus, a HID replay) and point a device at it with ``"mock:NAME"``
where it would name a real port. The driver receives the real OS endpoint
(the pty path, the bus channel) and runs unchanged.
"""

from __future__ import annotations

import threading
from typing import Any

_lock = threading.Lock()
_endpoints: dict[str, Any] = {}

PREFIX = "mock:"


def publish(name: str, endpoint: Any) -> None:
    with _lock:
        _endpoints[name] = endpoint


def withdraw(name: str) -> None:
    with _lock:
        _endpoints.pop(name, None)


def resolve(address: str) -> Any:
    """``"mock:NAME"`` → the endpoint that mock published; anything else unchanged."""
    if not isinstance(address, str) or not address.startswith(PREFIX):
        return address
    name = address[len(PREFIX) :]
    with _lock:
        if name not in _endpoints:
            from puppet.errors import DeviceNotFound

            raise DeviceNotFound(f"mock {name!r} is not running (known: {sorted(_endpoints)})")
        return _endpoints[name]
