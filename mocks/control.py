"""A control file: a JSON object a test (or a person at a keyboard) edits to move a mock by hand.

``{"left_x": 0.4, "right_y": {"shape": "triangle", "period_s": 2, "amplitude": 0.9},
"unplugged": false}``: a number holds a control there; a table is a wave
(``shape`` sine, triangle, square or constant; ``period_s``, ``amplitude``,
``offset``, ``phase`` in periods, ``noise``: the standard deviation of Gaussian
jitter), timed from when the file changed. ``"unplugged": true`` pulls the
device's plug until it is set back. The file is re-read when it changes (polled
at most every ``poll_s``); a half-written or broken file keeps the last good state.
"""

from __future__ import annotations

import json
import math
import os
import random
import threading
import time
from pathlib import Path
from typing import Any

SHAPES = ("sine", "triangle", "square", "constant")


class ControlFile:
    def __init__(self, path: str | Path, poll_s: float = 0.01, seed: int = 0) -> None:
        self.path = Path(path)
        self.poll_s = poll_s
        self._lock = threading.Lock()
        self._state: dict[str, Any] = {}
        self._mtime: int | None = None
        self._checked = -math.inf
        self._since = time.monotonic()
        self._rng = random.Random(seed)

    def state(self) -> dict[str, Any]:
        """The file's last good content, and since when (monotonic seconds)."""
        now = time.monotonic()
        with self._lock:
            if now - self._checked >= self.poll_s:
                self._checked = now
                self._reload(now)
            return self._state

    def _reload(self, now: float) -> None:
        try:
            mtime = os.stat(self.path).st_mtime_ns
        except OSError:
            return
        if mtime == self._mtime:
            return
        try:
            data = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return  # being written: try again on the next poll
        if isinstance(data, dict):
            self._mtime, self._state, self._since = mtime, data, now

    @property
    def unplugged(self) -> bool:
        return bool(self.state().get("unplugged", False))

    def value(self, name: str, default: float) -> float:
        """The control ``name`` now: held, waved, or ``default`` when the file does not name it."""
        spec = self.state().get(name)
        if spec is None:
            return default
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            return float(spec)
        if not isinstance(spec, dict):
            return default
        t = time.monotonic() - self._since
        return wave_at(spec, t, self._rng)


def wave_at(spec: dict[str, Any], t: float, rng: random.Random) -> float:
    """``offset + amplitude · shape(t / period_s + phase)`` plus jitter."""
    period = float(spec.get("period_s", 4.0))
    u = t / period + float(spec.get("phase", 0.0)) if period > 0 else 0.0
    frac = u - math.floor(u)
    shape = spec.get("shape", "sine")
    if shape == "sine":
        s = math.sin(2 * math.pi * u)
    elif shape == "triangle":
        s = 4 * abs(frac - 0.5) - 1
    elif shape == "square":
        s = 1.0 if frac < 0.5 else -1.0
    else:
        s = 0.0
    x = float(spec.get("offset", 0.0)) + float(spec.get("amplitude", 1.0)) * s
    noise = float(spec.get("noise", 0.0))
    return x + (rng.gauss(0.0, noise) if noise > 0 else 0.0)
