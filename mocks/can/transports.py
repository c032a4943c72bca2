"""Where the mock's frames go: a python-can bus, or an emulated slcan adapter on a pty."""

from __future__ import annotations

import collections
import contextlib
import threading
from typing import Any, Protocol

from puppet.mocks.serial_board.ptyport import PtyPort

Frame = tuple[int, bool, bytes]  # (frame id, extended, payload)


class Transport(Protocol):
    interface: str  # what the host passes as python-can's interface

    def start(self) -> str: ...

    def send(self, frame: Frame) -> None: ...

    def send_raw(self, msg: Any) -> bool: ...

    def received(self) -> list[Frame]: ...

    def stop(self) -> None: ...


class BusTransport:
    """Nodes on a python-can bus: ``virtual`` (in-process) or ``udp_multicast``."""

    def __init__(self, interface: str, channel: str) -> None:
        self.interface = interface
        self.channel = channel
        self.bus: Any = None

    def start(self) -> str:
        import can

        self.bus = can.Bus(interface=self.interface, channel=self.channel)
        return self.channel

    def send(self, frame: Frame) -> None:
        import can

        frame_id, extended, data = frame
        self.bus.send(can.Message(arbitration_id=frame_id, is_extended_id=extended, data=data))

    def send_raw(self, msg: Any) -> bool:
        """Any message, error frames included (which slcan cannot carry)."""
        self.bus.send(msg)
        return True

    def received(self) -> list[Frame]:
        out = []
        while (msg := self.bus.recv(0)) is not None:
            if not msg.is_error_frame:
                out.append((msg.arbitration_id, msg.is_extended_id, bytes(msg.data)))
        return out

    def stop(self) -> None:
        if self.bus is not None:
            with contextlib.suppress(Exception):
                self.bus.shutdown()
            self.bus = None


class SlcanTransport:
    """An slcan (Lawicel) adapter on a pty: answers the host's commands, sends
    frames as ``tIIILDD..\\r`` lines once the host opened the channel.

    Like a real adapter when the host reads too slowly, it drops whole frames
    (counted per frame id in ``dropped``, the counters show the gap) and never
    half a line: what the pty did not take of a line goes out before the next
    one. The node thread and the fault injection (``unplug``/``plug``) share its
    state under one lock."""

    interface = "slcan"

    def __init__(self, name: str) -> None:
        self.port = PtyPort(name)
        self.is_open = False
        self._lock = threading.Lock()
        self._inbox = bytearray()
        self._pending = b""  # the rest of a line the pty took only part of
        self._from_host: list[Frame] = []
        self.commands: list[str] = []
        self.dropped: collections.Counter[int] = collections.Counter()  # frame id -> frames
        self.babbling = False  # line noise instead of frames (a wrong baud rate, a bad cable)

    def start(self) -> str:
        return self.port.plug()

    def send(self, frame: Frame) -> None:
        with self._lock:
            if not self.is_open:
                return  # a real adapter forwards nothing before "O"
            frame_id, extended, data = frame
            if self.babbling:
                line = b"tZ\xff\x00Q8\r"  # "t" and then no hex: unparseable
            else:
                head = f"T{frame_id:08X}" if extended else f"t{frame_id:03X}"
                line = f"{head}{len(data)}{data.hex().upper()}\r".encode()
            if not self._write(line):
                self.dropped[frame_id] += 1

    def _write(self, line: bytes) -> bool:
        """Send ``line``; a rest the pty did not take goes out first next time.
        False, and nothing of ``line`` sent, while such a rest still waits."""
        try:
            if self._pending:
                self._pending = self._pending[self.port.write_some(self._pending) :]
                if self._pending:
                    return False
            self._pending = line[self.port.write_some(line) :]
        except OSError:  # unplugged
            self._pending = b""
            return False
        return True

    def send_raw(self, msg: Any) -> bool:
        return False  # slcan has no error frames

    def received(self) -> list[Frame]:
        with self._lock:
            self._inbox += self.port.read(0)
            while (end := self._inbox.find(b"\r")) >= 0:
                line = self._inbox[:end].decode("ascii", "replace")
                del self._inbox[: end + 1]
                self._command(line)
            out, self._from_host = self._from_host, []
        return out

    def _command(self, line: str) -> None:
        if not line:
            return
        self.commands.append(line)
        kind = line[0]
        reply = "\r"
        if kind in "OL":
            self.is_open = True
        elif kind == "C":
            self.is_open = False
            self._pending = b""  # the host's next session must begin on a line
        elif kind == "V":
            reply = "V1013\r"
        elif kind == "N":
            reply = "NPUP1\r"
        elif kind == "F":
            reply = "F00\r"
        elif kind in "tT":
            try:
                ext = kind == "T"
                n = 8 if ext else 3
                frame_id = int(line[1 : 1 + n], 16)
                dlc = int(line[1 + n])
                data = bytes.fromhex(line[2 + n : 2 + n + 2 * dlc])
            except ValueError:
                reply = "\a"
            else:
                self._from_host.append((frame_id, ext, data))
                reply = "Z\r" if ext else "z\r"
        self._write(reply.encode())

    def unplug(self) -> None:
        with self._lock:
            self.is_open = False
            self._pending = b""
            self.port.unplug()

    def plug(self) -> None:
        # A re-enumerated adapter starts closed, with nothing of the old session.
        with self._lock:
            self.is_open = False
            self._inbox.clear()
            self._pending = b""
            self.port.plug()

    def stop(self) -> None:
        self.port.close()
