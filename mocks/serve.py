"""What every standalone mock CLI does once its endpoint is printed: serve until stopped."""

from __future__ import annotations

import signal
import threading
from typing import Any


def serve_until_stopped(mock: Any, duration_s: float = 0.0) -> int:
    """Keep ``mock`` running until Ctrl-C, SIGTERM or ``duration_s`` (0 = forever); stop it."""
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        done.wait(duration_s if duration_s > 0 else None)
    except KeyboardInterrupt:
        pass
    finally:
        mock.stop()
    return 0
