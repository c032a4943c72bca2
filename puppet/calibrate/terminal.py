"""The terminal side of a calibration: questions, and one live status line until Enter."""

from __future__ import annotations

import select
import sys
import termios
import time
from collections.abc import Callable
from typing import TextIO

MAX_WAIT_S = 120.0


class Aborted(Exception):
    """The person quit (q, or end of input)."""


class Terminal:
    def __init__(self, inp: TextIO = sys.stdin, out: TextIO = sys.stdout) -> None:
        self.inp, self.out = inp, out

    def say(self, text: str = "") -> None:
        self.out.write(text + "\n")
        self.out.flush()

    def drop_typed_ahead(self) -> None:
        """Forget what was typed before a question (an Enter pressed twice answers nothing)."""
        try:
            if self.inp.isatty():
                termios.tcflush(self.inp.fileno(), termios.TCIFLUSH)
        except (OSError, ValueError, termios.error):
            pass

    def ask(self, prompt: str) -> str:
        self.drop_typed_ahead()
        self.out.write(prompt)
        self.out.flush()
        line = self.inp.readline()
        if not line:
            raise Aborted("end of input")
        answer = line.strip().lower()
        if answer == "q":
            raise Aborted("quit")
        return answer

    def live(
        self,
        render: Callable[[], str],
        *,
        min_s: float = 0.0,
        max_s: float = MAX_WAIT_S,
        enter: bool = True,
        check: Callable[[], None] = lambda: None,
    ) -> None:
        """Redraw one status line until Enter (after ``min_s``) or ``max_s``."""
        t0 = time.monotonic()
        pressed = False  # an Enter before min_s ends the step once min_s is reached
        while True:
            check()
            self.out.write("\r  " + render() + "\x1b[K")
            self.out.flush()
            elapsed = time.monotonic() - t0
            if elapsed >= max_s or (pressed and elapsed >= min_s):
                break
            ready = select.select([self.inp], [], [], 0.1)[0] if enter and not pressed else []
            if ready:
                line = self.inp.readline()
                if not line:
                    raise Aborted("end of input")
                if line.strip().lower() == "q":
                    raise Aborted("quit")
                pressed = True
            elif not enter or pressed:
                time.sleep(0.05)
        self.out.write("\n")
        self.out.flush()
