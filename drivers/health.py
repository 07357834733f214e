"""Per-device health counters, ready for the status message.

A transport owns one ``Health`` (mutated only from its reader thread) and hands out immutable
``HealthSnapshot`` copies; reading a snapshot from another thread is safe because each field is
copied under a lock.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

from drivers.stats import CodecStats


@dataclass(slots=True, frozen=True)
class HealthSnapshot:
    """Counters since the transport was created. ``rate_hz``: samples per second over the last
    few seconds; ``last_sample_t``: host monotonic time of the newest sample (None before one)."""

    device: str
    connected: bool
    frames: int
    bytes: int
    checksum_failures: int
    resyncs: int
    counter_gaps: int
    invalid_flags: int
    dropped_bytes: int
    out_of_range: int
    reconnects: int
    error_frames: int
    bus_off: int
    rate_hz: float
    last_sample_t: float | None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class RateMeter:
    """Samples per second over a sliding window of (time, count) points."""

    __slots__ = ("_points", "_total", "window_s")

    def __init__(self, window_s: float = 2.0) -> None:
        self.window_s = window_s
        self._points: deque[tuple[float, int]] = deque()
        self._total = 0

    def add(self, t: float, n: int) -> None:
        self._total += n
        self._points.append((t, self._total))
        while len(self._points) > 2 and t - self._points[1][0] > self.window_s:
            self._points.popleft()

    def rate_hz(self, now: float) -> float:
        if len(self._points) < 2:
            return 0.0
        t0, n0 = self._points[0]
        t1, n1 = self._points[-1]
        if now - t1 > self.window_s:  # nothing for a whole window
            return 0.0
        span = max(now, t1) - t0
        return (n1 - n0) / span if span > 0 else 0.0


@dataclass(slots=True)
class Health:
    """Mutable counters of one transport (its codec keeps the framing ones)."""

    device: str
    connected: bool = False
    reconnects: int = 0
    error_frames: int = 0
    bus_off: int = 0
    last_sample_t: float | None = None
    meter: RateMeter = field(default_factory=RateMeter)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def samples(self, t: float, n: int) -> None:
        if n:
            with self.lock:
                self.meter.add(t, n)
                self.last_sample_t = t

    def snapshot(self, stats: CodecStats, now: float) -> HealthSnapshot:
        with self.lock:
            return HealthSnapshot(
                device=self.device, connected=self.connected, frames=stats.frames,
                bytes=stats.bytes, checksum_failures=stats.checksum_failures,
                resyncs=stats.resyncs, counter_gaps=stats.counter_gaps,
                invalid_flags=stats.invalid_flags, dropped_bytes=stats.dropped_bytes,
                out_of_range=stats.out_of_range,
                reconnects=self.reconnects, error_frames=self.error_frames,
                bus_off=self.bus_off, rate_hz=self.meter.rate_hz(now),
                last_sample_t=self.last_sample_t,
            )
