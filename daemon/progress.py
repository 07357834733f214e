"""A progress display for long work (simulate, replay, demo) on standard error.

On a terminal it redraws one line, cut to the terminal's width (a line wider than the
terminal wraps, and ``\r`` then redraws only its last part, leaving a trail of old lines);
elsewhere (CI, journald) it prints a line every 10 %, whole.
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, label: str, total: float, unit: str = "", stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.label = label
        self.total = max(float(total), 1e-12)
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self._tty = self.stream.isatty()
        self._start = time.monotonic()
        self._last_draw = 0.0
        self._last_decile = -1

    def update(self, done: float, extra: str = "") -> None:
        if not self.enabled:
            return
        fraction = min(max(done / self.total, 0.0), 1.0)
        now = time.monotonic()
        if self._tty:
            if now - self._last_draw < 0.1 and fraction < 1.0:
                return
            self._last_draw = now
            line = fit(self._line(done, fraction, now, extra), self._columns())
            self.stream.write("\r" + line + "\x1b[K")
            self.stream.flush()
        else:
            decile = int(fraction * 10)
            if decile > self._last_decile:
                self._last_decile = decile
                self.stream.write(self._line(done, fraction, now, extra) + "\n")
                self.stream.flush()

    def _line(self, done: float, fraction: float, now: float, extra: str) -> str:
        elapsed = now - self._start
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else float("nan")
        bar = "#" * int(fraction * 20)
        text = (f"{self.label} [{bar:<20}] {fraction * 100:5.1f}% "
                f"{done:.0f}/{self.total:.0f}{self.unit} elapsed {elapsed:.1f}s eta {eta:.1f}s")
        return f"{text} {extra}" if extra else text

    def _columns(self) -> int:
        """The terminal's width now (it may have been resized): COLUMNS when set, as
        shutil does, else the terminal's own, else 80."""
        env = os.environ.get("COLUMNS", "")
        if env.isdigit() and int(env) > 0:
            return int(env)
        try:
            return os.get_terminal_size(self.stream.fileno()).columns
        except (OSError, ValueError, AttributeError):
            return 80

    def close(self) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()


def fit(line: str, columns: int) -> str:
    """``line`` in at most ``columns - 1`` characters (the last column would wrap on some
    terminals), cut with an ellipsis."""
    room = max(columns - 1, 1)
    return line if len(line) <= room else line[:room - 1] + "…"
