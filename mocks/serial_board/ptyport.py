"""A pty that looks like a USB serial adapter, reachable by a stable symlink.

The mock holds the master side. A symlink (``<dir>/by-id/usb-puppet_<name>-if00``)
points at the current slave, as ``/dev/serial/by-id`` does for real
adapters: ``unplug()`` closes the pty (the host's reads fail), ``plug()``
creates a fresh one and re-points the link, so a driver that reopens the
link path reconnects the way it would after a real re-enumeration.
"""

from __future__ import annotations

import contextlib
import os
import select
import tempfile
import threading
import tty
from pathlib import Path


class PtyPort:
    def __init__(self, name: str, directory: Path | None = None) -> None:
        self._owned = directory is None  # a temp dir we made is ours to remove
        base = directory or Path(tempfile.mkdtemp(prefix="puppet-pty-"))
        self.base = base
        self.link = base / "by-id" / f"usb-puppet_{name}-if00"
        self.link.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self.slave_path = ""
        self.overflows = 0  # writes dropped because the host did not read

    @property
    def connected(self) -> bool:
        return self._master is not None

    def plug(self) -> str:
        """Create a fresh pty and point the link at it; returns the link path."""
        with self._lock:
            if self._master is not None:
                return str(self.link)
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no line discipline: bytes as sent
            os.set_blocking(master, False)
            self._master, self._slave = master, slave
            self.slave_path = os.ttyname(slave)
            tmp = self.link.with_name(self.link.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self.slave_path)
            os.replace(tmp, self.link)
        return str(self.link)

    def unplug(self) -> None:
        """Close the pty: the host sees a hang-up, the link dangles."""
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()

    def write(self, data: bytes) -> bool:
        """Write without blocking; False (and counted) when dropped or unplugged."""
        with self._lock:
            if self._master is None:
                return False
            try:
                n = os.write(self._master, data)
            except BlockingIOError:
                self.overflows += 1
                return False
            except OSError:
                return False
        if n < len(data):
            self.overflows += 1
        return True

    def write_some(self, data: bytes) -> int:
        """Write what fits without blocking; the number of bytes taken (0 when full)."""
        with self._lock:
            if self._master is None:
                raise OSError("unplugged")
            try:
                return os.write(self._master, data)
            except BlockingIOError:
                return 0

    def read(self, timeout: float) -> bytes:
        """What the host wrote, waiting up to ``timeout``; b"" on silence or unplugged."""
        master = self._master
        if master is None:
            return b""
        try:
            ready, _, _ = select.select([master], [], [], timeout)
            if ready:
                return os.read(master, 4096)
        except (OSError, ValueError):
            pass
        return b""

    def close(self) -> None:
        self.unplug()
        if self._owned:
            with contextlib.suppress(OSError):
                self.link.parent.rmdir()
                self.base.rmdir()
