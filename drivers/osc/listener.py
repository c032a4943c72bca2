"""A UDP port that other programs send OSC to: who may send, how much is kept, what was refused.

Bound to 127.0.0.1 unless told otherwise; listening on another address needs
an ``allow`` list of networks (loopback is always allowed). Each poll drains
the socket into a bounded queue that drops the *oldest* datagram when full:
under a flood the newest state wins. The reader's work per poll is bounded
in time (``DRAIN_S`` of receiving; the driver decodes what it has time for
and puts the rest back), and it starts no work where the loop is about to
wake (:func:`puppet.threads.courtesy`): the loop's timing does not follow
the sender's (``osc_in_loop_lateness_us_p99`` in ``puppet bench interop``).
"""

from __future__ import annotations

import ipaddress
import select
import socket
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from puppet.config.schema import Where
from puppet.threads import courtesy

Network = ipaddress.IPv4Network | ipaddress.IPv6Network
DRAIN = 4096  # datagrams read per poll at most (receiving is cheap; decoding is not)
DRAIN_S = 100e-6  # and at most this long: each recv lets the loop take the GIL, only just
RCVBUF = 1 << 20  # room for bursts (the kernel caps it at net.core.rmem_max)


def parse_listen(text: str) -> tuple[str, int]:
    """``"host:port"`` / ``"[v6]:port"`` / ``":port"`` (loopback) → (host, port)."""
    host, _, port = text.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) < 65536:
        raise ValueError("'host:port' with a port 0..65535")
    return host, int(port)


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def check_listen(listen: str, allow: Sequence[str], where: Where) -> None:
    """Config rules shared by the OSC and VMC drivers."""
    try:
        host, _ = parse_listen(listen)
    except ValueError as exc:
        raise where.key("listen").error(str(exc), listen) from None
    for i, net in enumerate(allow):
        try:
            ipaddress.ip_network(net, strict=False)
        except ValueError:
            raise where.key("allow").index(i).error("a network ('192.168.1.0/24')", net) from None
    if not is_loopback(host) and not allow:
        raise where.key("allow").error(
            f"the networks that may send, when listening on {host}", "none"
        )


@dataclass
class Counters:
    received: int = 0
    dropped: int = 0  # the queue was full: the oldest went
    refused: int = 0  # from outside the allow list
    oversized: int = 0
    malformed: int = 0  # counted by the decoder's user
    ignored: int = 0  # well-formed but meaningless here (unknown bone, wrong arguments)
    last_bad: str = ""
    bad_total: int = field(default=0)

    def bad(self, kind: str, reason: str) -> None:
        setattr(self, kind, getattr(self, kind) + 1)
        self.bad_total += 1
        self.last_bad = reason

    def summary(self) -> str:
        parts = [
            f"{n} {what}"
            for what, n in (
                ("malformed", self.malformed),
                ("ignored", self.ignored),
                ("oversized", self.oversized),
                ("refused", self.refused),
                ("dropped (flood)", self.dropped),
            )
            if n
        ]
        last = f" (last: {self.last_bad})" if self.last_bad else ""
        return "bad traffic: " + ", ".join(parts) + last


class UdpListener:
    def __init__(
        self,
        listen: str,
        allow: Sequence[str] = (),
        queue: int = 1024,
        max_datagram: int = 65507,
        now: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.host, self.port = parse_listen(listen)
        self.now = now
        self.allow: list[Network] = [ipaddress.ip_network(n, strict=False) for n in allow]
        self.max_datagram = max_datagram
        self.counters = Counters()
        self._queue: deque[tuple[bytes, float]] = deque(maxlen=queue)
        self._sock: socket.socket | None = None
        self._allowed: dict[str, bool] = {}

    @property
    def address(self) -> tuple[str, int]:
        assert self._sock is not None
        name = self._sock.getsockname()
        return name[0], name[1]

    def open(self) -> None:
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
            sock.bind((self.host, self.port))
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self._sock = sock

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _source_ok(self, host: str) -> bool:
        ok = self._allowed.get(host)
        if ok is None:
            ip = ipaddress.ip_address(host.split("%", 1)[0])
            ok = ip.is_loopback or any(ip in net for net in self.allow)
            if len(self._allowed) < 4096:  # a spoofing flood must not grow this without end
                self._allowed[host] = ok
        return ok

    @property
    def pending(self) -> int:
        """Datagrams received and not yet handed out (a backlog: the next poll waits for none)."""
        return len(self._queue)

    def unread(self, datagrams: Sequence[tuple[bytes, float]]) -> None:
        """Put datagrams handed out but not used back in front, oldest first (the queue's
        limit still holds: the oldest go first)."""
        queue = self._queue
        room = (queue.maxlen or len(datagrams)) - len(queue)
        keep = list(datagrams)[-room:] if room > 0 else []
        self.counters.dropped += len(datagrams) - len(keep)
        queue.extendleft(reversed(keep))

    def poll(self, timeout: float, need_s: float = DRAIN_S) -> list[tuple[bytes, float]]:
        """Datagrams received (oldest first) with their arrival time; waits up to ``timeout``
        for the first (not at all with a backlog). ``need_s``: the caller's work to come,
        kept out of the loop's way with the receiving."""
        sock = self._sock
        assert sock is not None
        queue, c = self._queue, self.counters
        if not queue and not select.select([sock], [], [], timeout)[0]:
            return []
        courtesy(DRAIN_S + need_s)
        limit = max(4 * (queue.maxlen or 1), DRAIN)  # a sustained flood still ends a poll
        recv, clock = sock.recvfrom, time.perf_counter
        size = self.max_datagram + 1
        until = clock() + DRAIN_S
        for n in range(limit):
            if n & 15 == 15 and clock() > until:
                break
            try:
                data, source = recv(size)
            except BlockingIOError:
                break
            c.received += 1
            if len(data) > self.max_datagram:
                c.bad("oversized", f"a datagram over {self.max_datagram} bytes")
                continue
            if not self._source_ok(source[0]):
                c.bad("refused", f"from {source[0]}")
                continue
            if len(queue) == queue.maxlen:
                c.bad("dropped", "a flood: the oldest datagrams dropped")
            queue.append((data, self.now()))
        out = list(queue)
        queue.clear()
        return out
