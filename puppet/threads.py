"""Threads: OS-level names, and keeping out of the loop's way (:func:`courtesy`).

Names, so ``top -H``, ``ps -L`` and profilers show ``pump:waldo``, not ``python3``.

Python (before 3.14) names its threads only for itself; the kernel keeps the
interpreter's name for every one of them, and a busy thread cannot be told from
the others. Linux keeps 15 bytes of a name.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
import os
import sys
import threading
import time
from functools import cache
from typing import Any

_PR_SET_NAME = 15  # <linux/prctl.h>


@cache
def _libc() -> Any:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


def name_this_thread(name: str | None = None) -> bool:
    """Give the calling thread's OS thread ``name`` (default: its Python name); True if set."""
    libc = _libc()
    if libc is None:
        return False
    raw = (name if name is not None else threading.current_thread().name).encode()[:15]
    return int(libc.prctl(_PR_SET_NAME, ctypes.c_char_p(raw), 0, 0, 0)) == 0


class LoopPhase:
    """When the fixed-rate loop next wants the GIL, so other threads can keep out of its way.

    Every Python thread of the process shares one GIL. A reader or sender
    thread that holds it when the loop wakes makes the tick late by the rest
    of its work (longer if the OS preempts that thread meanwhile). The loop
    announces its next wake-up after each tick; a thread about to do a chunk
    of Python work calls :func:`courtesy` first, and waits until the tick is
    done when the wake-up falls within the chunk. One loop per process is
    announced (the last one to tick).
    """

    def __init__(self) -> None:
        self.wake = -math.inf  # perf_counter time of the loop's next wake-up
        self.busy_s = 0.0  # how long it then holds the GIL (its spin and its last tick)
        self.priority = 0  # the loop's SCHED_FIFO priority; 0: an ordinary thread


LOOP = LoopPhase()
_MARGIN_S = 50e-6  # a wake-up this close after the chunk counts as within it
_MAX_WAIT_S = 0.01


def announce_loop(wake: float, busy_s: float) -> None:
    """The loop's thread: its next wake-up (``perf_counter`` time) and how long it will hold."""
    LOOP.wake, LOOP.busy_s = wake, busy_s


def courtesy(need_s: float) -> float:
    """Before about ``need_s`` of Python work off the loop's thread: when the loop wakes
    within it, sleep until its tick is done. Returns the seconds waited."""
    now = time.perf_counter()
    wake = LOOP.wake
    done = wake + LOOP.busy_s
    if now >= done or wake - now > need_s + _MARGIN_S:
        return 0.0
    wait = min(done - now, _MAX_WAIT_S)
    time.sleep(wait)
    return wait


_followed = threading.local()


def follow_loop() -> None:
    """Run the calling thread just below a real-time loop (SCHED_FIFO, one priority lower),
    or as an ordinary thread when the loop is one; cheap when nothing changed.

    For threads that take the GIL often (network readers, stream senders): an
    ordinary thread that the OS preempts while it holds the GIL keeps a
    real-time loop waiting for the rest of the machine (``osc_in_rt_loop_lateness_us_p99``
    in ``puppet bench interop``). Such a thread must bound its own work (short
    turns and sleeps under a flood), as it is then not preempted for others.
    """
    want = max(LOOP.priority - 1, 0)
    if getattr(_followed, "priority", 0) == want:
        return
    _followed.priority = want
    try:
        if want:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(want))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux, or not allowed: stays as it is
        pass
