"""The fixed-rate loop's thread priority: real-time when granted, an ordinary thread otherwise."""

from __future__ import annotations

import os
import threading

import pytest

from puppet.loop import FixedRateLoop

linux_only = pytest.mark.skipif(not hasattr(os, "SCHED_FIFO"), reason="POSIX scheduling")


def _policy_seen_by_tick(**kwargs: object) -> tuple[FixedRateLoop, int]:
    seen: list[int] = []
    ticked = threading.Event()

    def tick(now: float) -> None:
        if not seen:
            seen.append(os.sched_getscheduler(0))  # the calling thread: the loop's
            ticked.set()

    loop = FixedRateLoop(tick, 500.0, **kwargs)  # type: ignore[arg-type]
    loop.start()
    try:
        assert ticked.wait(5), "the loop never ticked"
    finally:
        loop.stop()
    return loop, seen[0]


@linux_only
def test_realtime_loop_runs_fifo_when_granted_and_ticks_either_way() -> None:
    loop, policy = _policy_seen_by_tick(realtime_priority=5)
    # granted (root, CAP_SYS_NICE, rtprio limit) or not, the loop ticks and says which
    assert loop.realtime == (policy == os.SCHED_FIFO)
    if loop.realtime:
        assert os.sched_getscheduler(0) != os.SCHED_FIFO  # only the loop's thread changed


@linux_only
def test_ordinary_loop_stays_an_ordinary_thread() -> None:
    loop, policy = _policy_seen_by_tick()
    assert not loop.realtime and policy == os.sched_getscheduler(0)


@linux_only
def test_refused_realtime_is_a_warning_when_required(monkeypatch, caplog) -> None:
    def refuse(pid: int, policy: int, param: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with caplog.at_level("INFO", logger="puppet.loop"):
        loop, _ = _policy_seen_by_tick(realtime_priority=5, realtime_required=True)
    assert not loop.realtime
    warned = [r for r in caplog.records if "real-time priority 5 not granted" in r.getMessage()]
    assert warned and warned[0].levelname == "WARNING"
