"""Readers and senders keep out of the loop's way: no work across its wake-up, its priority."""

from __future__ import annotations

import os
import threading
import time

import pytest

from puppet import threads
from puppet.loop import FixedRateLoop


@pytest.fixture(autouse=True)
def quiet_loop() -> None:
    threads.announce_loop(float("-inf"), 0.0)
    threads.LOOP.priority = 0


def test_work_that_would_cross_the_loops_wake_up_waits_for_its_tick() -> None:
    now = time.perf_counter()
    threads.announce_loop(now + 0.05, 0.005)  # wakes in 50 ms
    assert threads.courtesy(0.001) == 0.0  # done well before it
    now = time.perf_counter()
    threads.announce_loop(now + 0.004, 0.003)  # wakes in 4 ms, holds 3 ms
    waited = threads.courtesy(0.006)  # would still run when it wakes
    assert time.perf_counter() >= now + 0.007  # so it went only once the tick was done
    assert waited > 0.0 or time.perf_counter() - now > 0.007  # (or was that late itself)
    assert threads.courtesy(0.006) == 0.0  # then it goes


def test_no_loop_no_wait() -> None:
    assert threads.courtesy(1.0) == 0.0


def test_a_running_loop_announces_its_next_wake_up() -> None:
    loop = FixedRateLoop(lambda now: None, 200.0)
    loop.start()
    time.sleep(0.05)
    wake, now = threads.LOOP.wake, time.perf_counter()
    loop.stop()
    assert now - 0.006 < wake < now + 0.006  # within a period
    assert threads.LOOP.wake == float("-inf")  # a stopped loop is out of the way


def _policy() -> int:
    return os.sched_getscheduler(0)


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux only")
def test_threads_follow_a_real_time_loop_and_come_back() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(2))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip("SCHED_FIFO is not granted here")
    seen: list[tuple[int, int]] = []

    def worker() -> None:
        threads.follow_loop()
        seen.append((_policy(), os.sched_getparam(0).sched_priority))
        threads.LOOP.priority = 10
        threads.follow_loop()
        seen.append((_policy(), os.sched_getparam(0).sched_priority))
        threads.LOOP.priority = 0
        threads.follow_loop()
        seen.append((_policy(), os.sched_getparam(0).sched_priority))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [(os.SCHED_OTHER, 0), (os.SCHED_FIFO, 9), (os.SCHED_OTHER, 0)]
