"""OS-level thread names, so ``top -H``, ``ps -L`` and profilers show ``pump:waldo``, not ``python3``.

Python (before 3.14) names its threads only for itself; the kernel keeps the
interpreter's name for every one of them, and a busy thread cannot be told from
the others. Linux keeps 15 bytes of a name.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
import threading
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
