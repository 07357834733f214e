"""A progress display for long work (simulate, replay, demo) on standard error.

On a terminal it redraws one line; elsewhere (CI, journald) it prints a line every 10 %.
"""

from __future__ import annotations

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
            self.stream.write("\r" + self._line(done, fraction, now, extra) + "\x1b[K")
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

    def close(self) -> None:
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()
