"""The one base of the device readers: open and reopen with back-off, read, stamp, health.

The pattern is python-can's ``BusABC``/``_recv_internal``: the base owns the public API and
the bookkeeping, a device subclass fills in a few hooks.

Public (one reader thread calls ``read``; ``health`` is safe from any thread):

- ``read(timeout) -> list[Sample]``: blocks for at most about ``timeout`` s and returns the
  samples completed meanwhile, time-stamped on the host monotonic clock. Never raises for I/O
  trouble: a device that fails to open is retried with back-off (50 ms doubling to 0.25 s), a
  device lost while reading is closed and reopened the same way, and reconnects are counted.
- ``samples(stop)`` iterates until the ``threading.Event`` is set; ``health()`` gives a
  ``HealthSnapshot`` (the codec's counters and the link's); ``close()``.

Hooks: ``_open()`` (raise on failure), ``_opened()`` (after each successful open, e.g. reset
the codec or send a mode command), ``_close()``, ``_recv_raw(timeout)`` (raw bytes or frames
within ``timeout``, or nothing; raise ``LinkLost`` when the device is gone) and
``_decode(chunk, host_t)`` (the codec's readings as samples, ``host_t`` the receipt time).
``_stamp(counters, host_t)`` turns device counters into de-jittered host times with
``clock`` (a ``drivers.timing.CounterClock``, replaceable: the bench scales it).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from threading import Event
from typing import Generic, TypeVar

from drivers.health import Health, HealthSnapshot
from drivers.stats import CodecStats
from drivers.timing import CounterClock, Unwrapper

log = logging.getLogger(__name__)

ChunkT = TypeVar("ChunkT")
SampleT = TypeVar("SampleT")


class LinkLost(Exception):
    """The device went away while open (port vanished, adapter unplugged, bus failed)."""


def host_now() -> float:
    """Host monotonic time in seconds, as every sample's ``t``."""
    return time.monotonic_ns() / 1e9


class DeviceReader(Generic[ChunkT, SampleT]):
    """Base of the readers; see the module docstring. Not thread-safe: one reader thread."""

    def __init__(self, device: str, stats: CodecStats, clock: CounterClock, *,
                 counter_modulus: int = 2**62, max_step: int | None = None,
                 backoff_initial_s: float = 0.05, backoff_max_s: float = 0.25) -> None:
        self.device = device
        self.stats = stats  # the codec's counters (its object for life)
        self.clock = clock
        self.health_counters = Health(device=device)
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self._unwrap = Unwrapper(counter_modulus, max_step or max(1, counter_modulus // 2))
        self._open_now = False
        self._backoff = backoff_initial_s
        self._next_try = 0.0
        self._opened_before = False

    # -- hooks --------------------------------------------------------------------------------

    def _open(self) -> None:
        raise NotImplementedError

    def _opened(self) -> None:
        """After every successful open (the first and each reconnect)."""

    def _close(self) -> None:
        raise NotImplementedError

    def _recv_raw(self, timeout: float) -> ChunkT | None:
        raise NotImplementedError

    def _decode(self, chunk: ChunkT, host_t: float) -> list[SampleT]:
        raise NotImplementedError

    # -- public -------------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        return self._open_now

    def read(self, timeout: float = 0.1) -> list[SampleT]:
        """Samples completed within about ``timeout`` s (see the module docstring)."""
        if not self._open_now:
            deadline = time.monotonic() + timeout
            if not self._wait_open(deadline):
                return []
            timeout = deadline - time.monotonic()
        try:
            chunk = self._recv_raw(max(0.0, timeout))
        except LinkLost as exc:
            self._lost(exc)
            return []
        if not chunk:
            return []
        return self._decode(chunk, host_now())

    def samples(self, stop: Event, timeout: float = 0.1) -> Iterator[SampleT]:
        while not stop.is_set():
            yield from self.read(timeout)

    def health(self) -> HealthSnapshot:
        return self.health_counters.snapshot(self.stats, host_now())

    def close(self) -> None:
        was_open, self._open_now = self._open_now, False
        with self.health_counters.lock:
            self.health_counters.connected = False
        if was_open:
            try:
                self._close()
            except Exception as exc:  # closing a broken device may fail in any way
                log.debug("%s close: %s", self.device, exc)

    # -- for the subclasses -------------------------------------------------------------------

    def _lost(self, exc: BaseException) -> None:
        """The device is gone: close now, reopen after the initial back-off."""
        log.warning("%s lost: %s", self.device, exc)
        self.close()
        self._next_try = time.monotonic() + self.backoff_initial_s

    def _stamp(self, counters: list[int], host_t: float) -> list[float]:
        """Host times of samples with these device counters, all received by ``host_t``; the
        clock restarts where the counter jumps (device restart, long outage)."""
        index, jump = self._unwrap.unwrap(counters)
        clock = self.clock
        if jump > 0:
            t = clock.stamp(index[:jump], host_t)
            clock.reset()
            return t + clock.stamp(index[jump:], host_t)
        if jump == 0:
            clock.reset()
        return clock.stamp(index, host_t)

    # -- opening ------------------------------------------------------------------------------

    def _wait_open(self, deadline: float) -> bool:
        while not self._try_open():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            time.sleep(min(left, max(0.0, self._next_try - time.monotonic()), 0.05) or 0.005)
        return True

    def _try_open(self) -> bool:
        now = time.monotonic()
        if now < self._next_try:
            return False
        try:
            self._open()
        except Exception as exc:  # pyserial, termios and python-can raise many kinds
            self._next_try = now + self._backoff
            self._backoff = min(self._backoff * 2, self.backoff_max_s)
            log.debug("open %s failed: %s", self.device, exc)
            return False
        self._open_now = True
        self._backoff = self.backoff_initial_s
        with self.health_counters.lock:
            self.health_counters.connected = True
            if self._opened_before:
                self.health_counters.reconnects += 1
        if self._opened_before:
            log.info("%s reopened", self.device)
        self._opened_before = True
        self._opened()
        return self._open_now  # the hook may have lost the device again (a failed write)
