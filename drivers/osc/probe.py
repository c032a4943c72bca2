"""Hearing OSC and VMC senders: listen on a UDP address for a moment, never send."""

from __future__ import annotations

import socket
import time
from collections import Counter

from puppet.driver import Found
from puppet.drivers.osc.listener import parse_listen
from puppet.drivers.osc.wire import OscDecodeError, decode


def listen(listen: str, listen_s: float, family: str) -> Found | None:
    """A sender heard on ``listen`` (``host:port``) within ``listen_s``; ``family`` is
    ``"osc"`` (any OSC) or ``"vmc"`` (``/VMC/Ext/…`` only). None when nothing came."""
    host, port = parse_listen(listen)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        return Found(
            family, f"{family.upper()} port busy", listen, ok=False,
            hints=[f"cannot listen on {listen} ({exc.strerror}): is a puppet (or another app) "
                   "already receiving there?"],
        )  # fmt: skip
    addresses: Counter[str] = Counter()
    senders: set[str] = set()
    bad = datagrams = 0
    try:
        end = time.monotonic() + listen_s
        while (left := end - time.monotonic()) > 0:
            sock.settimeout(left)
            try:
                data, src = sock.recvfrom(65535)
            except TimeoutError:
                break
            datagrams += 1
            senders.add(f"{src[0]}:{src[1]}")
            try:
                addresses.update(m.address for m in decode(data))
            except OscDecodeError:
                bad += 1
            if datagrams >= 50 and time.monotonic() > end - listen_s / 2:
                break  # heard plenty
    finally:
        sock.close()
    if not datagrams:
        return None
    vmc = sum(n for a, n in addresses.items() if a.startswith("/VMC/"))
    if family == "vmc" and not vmc:
        return Found("vmc", "not VMC", listen, ok=False,
                     hints=["OSC arrives on the VMC port, but no /VMC/Ext messages"])  # fmt: skip
    top = [a for a, _ in addresses.most_common(8)]
    return Found(
        family,
        ("VMC performer" if family == "vmc" else "OSC sender") + f" from {', '.join(sorted(senders))}",
        listen,
        options={"listen": listen},
        details={"datagrams": datagrams, "undecodable": bad, "addresses": top,
                 "senders": sorted(senders)},
        hints=[f"{bad} of {datagrams} datagrams were not OSC"] if bad else [],
        ok=bad < datagrams,
    )  # fmt: skip


def listen_all(addresses: list[str], listen_s: float, family: str) -> list[Found]:
    """:func:`listen` on every address at once (the ports' seconds overlap)."""
    if not addresses:
        return []
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=len(addresses)) as pool:
        heard = list(pool.map(lambda a: listen(a, listen_s, family), addresses))
    return [f for f in heard if f is not None]
