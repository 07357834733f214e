"""What all fake devices share: fault injection and real-time pacing over a ``PtyLink``.

A fake device is a *source*: it knows its sample times (one pass of its stream) and turns a
range of sample indices into the device's bytes (``chunk``), and it answers the host's bytes
(``command``). Indices beyond one pass loop over the stream again. ``PacedRunner`` sends each
sample's bytes when its time comes — real time, or ``speed`` times faster — applies the byte
faults, and performs the timed faults (stalls, disappearing and reappearing).
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from drivers.pty_link import PtyLink

log = logging.getLogger(__name__)


@dataclass(slots=True)
class Faults:
    """Faults on demand. Rates are probabilities per byte or per sample; intervals in seconds
    of wall time (a stall or an absence loses the samples that fall into it)."""

    corrupt_rate: float = 0.0  # per byte: replaced by another value
    drop_rate: float = 0.0  # per byte: lost
    garbage_per_s: float = 0.0  # bursts of random bytes per second
    garbage_max_bytes: int = 64
    stall_every_s: float = 0.0  # 0: never
    stall_s: float = 0.5
    vanish_every_s: float = 0.0  # 0: never; the pty and its link disappear
    vanish_s: float = 1.0
    invalid_rate: float = 0.0  # per sample: the device flags the sample invalid
    counter_jump_rate: float = 0.0  # per sample: the device counter skips ahead
    counter_jump: int = 1000


class FaultInjector:
    """Byte faults (corruption, drops, garbage bursts), seeded and deterministic."""

    def __init__(self, faults: Faults, rng: np.random.Generator) -> None:
        self.faults = faults
        self.rng = rng

    def apply(self, data: bytes, dt_s: float) -> bytes:
        f = self.faults
        if not data or not (f.corrupt_rate or f.drop_rate or f.garbage_per_s):
            return data
        rng = self.rng
        arr = np.frombuffer(data, dtype=np.uint8).copy()
        if f.corrupt_rate:
            hit = np.flatnonzero(rng.random(arr.shape[0]) < f.corrupt_rate)
            arr[hit] ^= rng.integers(1, 256, hit.shape[0]).astype(np.uint8)
        if f.drop_rate:
            arr = arr[rng.random(arr.shape[0]) >= f.drop_rate]
        out = arr.tobytes()
        if f.garbage_per_s:
            for _ in range(int(rng.poisson(f.garbage_per_s * dt_s))):
                at = int(rng.integers(0, len(out) + 1))
                size = int(rng.integers(1, f.garbage_max_bytes + 1))
                junk = rng.integers(0, 256, size).astype(np.uint8).tobytes()
                out = out[:at] + junk + out[at:]
        return out


class FakeSource(Protocol):
    """A fake device's byte generator (see the module docstring)."""

    #: Seconds the bytes of one sample spend on the device's line (UART or CAN bus): a real
    #: device's sample is complete at the host that long after it is due, and the readers
    #: subtract it; the runner writes to the pty (which has no line) that much later.
    wire_s: float

    @property
    def times(self) -> NDArray[np.float64]: ...

    def chunk(self, i0: int, i1: int) -> bytes: ...

    def command(self, data: bytes) -> bytes: ...


def sample_schedule(times: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Times relative to the first sample, and the duration of one pass (looping)."""
    t = np.asarray(times, dtype=np.float64)
    rel = t - t[0]
    step = float(np.median(np.diff(t))) if t.shape[0] > 1 else 0.01
    return rel, float(rel[-1] + step)


class PacedRunner:
    """Runs a source on a ``PtyLink`` in a thread, paced in (scaled) real time."""

    def __init__(self, source: FakeSource, link: PtyLink, *, speed: float = 1.0,
                 faults: Faults | None = None, seed: int = 0, loop: bool = True,
                 tick_s: float = 0.02) -> None:
        if speed <= 0:
            raise ValueError("speed must be positive")
        self.source = source
        self.link = link
        self.speed = speed
        self.faults = faults or Faults()
        self.injector = FaultInjector(self.faults, np.random.default_rng(seed + 7919))
        self.loop = loop
        self.tick_s = tick_s
        self.sent = 0  # samples handed to the link (or lost to a stall/absence)
        self.done = threading.Event()  # set when a non-looping stream is exhausted
        self._rel, self._pass_s = sample_schedule(source.times)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._stall_until = 0.0
        self._vanish_request: float | None = None
        self._absent_until = 0.0
        self._start_at: float | None = None

    # -- control (any thread) -----------------------------------------------------------------

    def start(self, at: float | None = None) -> PacedRunner:
        """Begin; the first sample is due at host monotonic ``at`` (default: now), so processes
        sharing one schedule write on it however late their threads get going."""
        self._start_at = at
        self.link.open()
        self._thread = threading.Thread(target=self._run, name="fake-device", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.link.close()

    def stall(self, duration_s: float) -> None:
        """Send nothing for ``duration_s`` (the samples meanwhile are lost)."""
        with self._lock:
            self._stall_until = time.monotonic() + duration_s

    def vanish(self, duration_s: float) -> None:
        """Remove the pty and its link now and recreate them after ``duration_s``."""
        with self._lock:
            self._vanish_request = duration_s

    @property
    def present(self) -> bool:
        return self.link.is_open

    # -- the loop -----------------------------------------------------------------------------

    def _due(self, elapsed_s: float) -> int:
        n = self._rel.shape[0]
        device_t = elapsed_s * self.speed
        loops = int(device_t // self._pass_s)
        i = loops * n + int(np.searchsorted(self._rel, device_t - loops * self._pass_s,
                                            side="right"))
        return i if self.loop else min(i, n)

    def _due_time(self, i: int) -> float:
        """Device time (s from the start) at which sample ``i`` is due (inverse of _due)."""
        loops, j = divmod(i, self._rel.shape[0])
        return loops * self._pass_s + float(self._rel[j])

    def _run(self) -> None:
        f = self.faults
        start = self._start_at if self._start_at is not None else time.monotonic()
        start += self.source.wire_s  # in host time, as the readers subtract it
        last = time.monotonic()
        next_stall = start + f.stall_every_s if f.stall_every_s > 0 else float("inf")
        next_vanish = start + f.vanish_every_s if f.vanish_every_s > 0 else float("inf")
        n = self._rel.shape[0]
        # Started after the schedule's first samples were due (a slow process start, or a
        # device that was on long before the host): those were sent to nobody. They are still
        # made, once, since a source keeps state from chunk to chunk.
        missed = self._due(time.monotonic() - start) if time.monotonic() > start else 0
        if missed:
            self.source.chunk(0, missed)
            self.sent = missed
            log.info("fake %s joins its schedule at sample %d", self.link.path, missed)
        ready: tuple[int, bytes] | None = None  # (sample, its bytes) prepared ahead
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                request, self._vanish_request = self._vanish_request, None
                stalled = now < self._stall_until
            if now >= next_stall:
                self.stall(f.stall_s)
                next_stall = now + f.stall_every_s
            if now >= next_vanish:
                request = f.vanish_s
                next_vanish = now + f.vanish_every_s
            if request is not None:
                log.info("fake %s vanishes for %.2f s", self.link.path, request)
                self.link.close()
                self._absent_until = now + request
            if not self.link.is_open and now >= self._absent_until:
                self.link.open()
                log.info("fake %s is back", self.link.path)
            due = self._due(now - start)
            if due > self.sent:
                # A source keeps state from chunk to chunk (angles, counter jumps, fault
                # draws): each sample is made exactly once.
                if ready is not None and ready[0] == self.sent:
                    data = ready[1] + self.source.chunk(self.sent + 1, due)
                else:
                    data = self.source.chunk(self.sent, due)
                self.sent = due
                if self.link.is_open and not stalled:
                    self.link.write(self.injector.apply(data, now - last))
                # The next sample's bytes now, so they go out the moment it is due.
                ready = (due, self.source.chunk(due, due + 1)) if self.loop or due < n else None
            last = now
            if not self.loop and self.sent >= n:
                self.done.set()
            # Sleep until the next sample is due (so it is written on time, and a 200 Hz device
            # costs 200 wake-ups a second) or the host writes, at most a tick (to notice stop,
            # stall and vanish requests).
            wait = self.tick_s
            if self.loop or self.sent < n:
                due_at = start + self._due_time(self.sent) / self.speed
                wait = min(wait, max(0.0, due_at - time.monotonic()))
            if not self.link.is_open:
                self._stop.wait(wait)
                continue
            host = self.link.read(wait)
            if host:
                # Takes effect after the sample already prepared, as a real device's command
                # does some time after it arrives.
                self.link.write(self.source.command(host))
