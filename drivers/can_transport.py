"""CAN transport for the rear-wheel encoders: python-can bus -> ``WheelSample``.

Any python-can ``interface``/``channel`` from configuration: ``socketcan``/``can0`` on the
truck; on a bench ``slcan`` over a pseudo-terminal (the fake Lawicel adapter of
``drivers.fake_wheels``; opened with ``sleep_after_open=0``), ``virtual`` in-process or
``udp_multicast``. When the bus fails (adapter gone, bus-off) the reader shuts it down and
reopens it with back-off (50 ms doubling to 0.25 s). Error frames and bus-off are counted.

``WheelReader.read(timeout)`` waits at most ``timeout`` s for the first frame, then drains what
is already queued (at most ``max_batch`` frames, so buffering stays bounded) and returns
``WheelSample`` with ``t`` on the host monotonic clock — de-jittered with the rolling counter
and the learnt frame rate (``drivers.timing``) — and wheel rates 2π·d/(ticks_per_rev·Δt), Δt
the counter steps over the learnt rate. A sample whose delta chain is broken has
``valid=False`` and rates 0.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import os
import select
import time
from collections.abc import Iterator
from pathlib import Path
from threading import Event
from typing import Any

from drivers.health import Health, HealthSnapshot
from drivers.timing import CounterClock, Unwrapper
from drivers.wheels_can import FRAME_WIRE_S, WheelCodec, WheelSignals
from fusion.measurements import WheelSample

log = logging.getLogger(__name__)

CAN_ERR_BUSOFF = 0x40  # SocketCAN error-class bit in an error frame's identifier
_SLCAN_MAX_LINE = 256  # the longest SLCAN line (CAN FD, 64 bytes) is 139 characters


class WheelReader:
    """Rear-wheel encoder node on a CAN bus."""

    def __init__(self, interface: str = "socketcan", channel: str = "can0",
                 bitrate: int | None = 500000, dbc: str | Path | None = None,
                 signals: WheelSignals | None = None, ticks_per_rev: int = 2048, *,
                 bus_kwargs: dict[str, Any] | None = None, max_batch: int = 256,
                 backoff_initial_s: float = 0.05, backoff_max_s: float = 0.25,
                 raw_sink: Any = None) -> None:
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self.codec = WheelCodec(dbc, signals)
        self.ticks_per_rev = ticks_per_rev
        self.bus_kwargs = dict(bus_kwargs or {})
        if interface == "slcan":
            self.bus_kwargs.setdefault("sleep_after_open", 0)
        self.max_batch = max_batch
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.raw_sink = raw_sink  # raw_sink(t, arbitration_id, data) for the recorder
        self.health_counters = Health(device=f"wheels:{interface}:{channel}")
        rate = 1.0 / self.codec.cycle_time_s
        self.clock = CounterClock(rate, learn_rate=True, latency_s=FRAME_WIRE_S)
        mod = self.codec.counter_modulus or 2**62
        self._unwrap = Unwrapper(mod, max(1, mod // 2))
        self._bus: Any = None
        self._backoff = backoff_initial_s
        self._next_try = 0.0
        self._opened_before = False
        self._last_host = 0.0

    # -- bus handling -------------------------------------------------------------------------

    def _open(self) -> bool:
        import can

        now = time.monotonic()
        if now < self._next_try:
            return False
        kwargs = dict(self.bus_kwargs)
        if self.bitrate is not None and self.interface not in ("virtual", "udp_multicast"):
            kwargs["bitrate"] = self.bitrate
        bus = None
        try:
            if self.interface == "slcan":
                bus = _chunked_slcan_bus()(channel=self.channel, **kwargs)
            else:
                bus = can.Bus(interface=self.interface, channel=self.channel, **kwargs)
            if self.interface == "socketcan":
                # kernel-side: other traffic never wakes the reader; error frames pass by the
                # separate error filter. Elsewhere python-can filters in software and would
                # drop error frames too, so the codec ignores foreign identifiers instead.
                bus.set_filters([{"can_id": self.codec.frame_id,
                                  "can_mask": 0x1FFFFFFF if self.codec.is_extended else 0x7FF,
                                  "extended": self.codec.is_extended}])
        except Exception as exc:  # python-can raises many types (CanError, OSError, ...)
            if bus is not None:  # opened, then the filter failed: do not leak the bus
                with contextlib.suppress(Exception):
                    bus.shutdown()
            self._next_try = now + self._backoff
            self._backoff = min(self._backoff * 2, self.backoff_max_s)
            log.debug("open %s %s failed: %s", self.interface, self.channel, exc)
            return False
        self._bus = bus
        self._backoff = self.backoff_initial_s
        self.codec.reset()
        self._unwrap.reset()
        self.clock.reset()
        with self.health_counters.lock:
            self.health_counters.connected = True
            if self._opened_before:
                self.health_counters.reconnects += 1
        self._opened_before = True
        return True

    def _lost(self, exc: BaseException) -> None:
        log.warning("CAN %s %s lost: %s", self.interface, self.channel, exc)
        self.close()
        self._next_try = time.monotonic() + self.backoff_initial_s

    def close(self) -> None:
        bus, self._bus = self._bus, None
        with self.health_counters.lock:
            self.health_counters.connected = False
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:  # shutting down a broken bus may fail in any way
                log.debug("shutdown: %s", exc)

    # -- reading ------------------------------------------------------------------------------

    def _frames(self, timeout: float) -> list[tuple[float, int, bytes]]:
        deadline = time.monotonic() + timeout
        while self._bus is None:
            if self._open():
                break
            left = deadline - time.monotonic()
            if left <= 0:
                return []
            time.sleep(min(left, 0.05))
        import can

        bus = self._bus
        assert bus is not None
        out: list[tuple[float, int, bytes]] = []
        wait = max(0.0, deadline - time.monotonic())
        try:
            while len(out) < self.max_batch:
                msg = bus.recv(wait)
                if msg is None:
                    break
                wait = 0.0
                host_t = time.monotonic_ns() / 1e9
                if msg.is_error_frame:
                    with self.health_counters.lock:
                        self.health_counters.error_frames += 1
                        if msg.arbitration_id & CAN_ERR_BUSOFF:
                            self.health_counters.bus_off += 1
                    continue
                if msg.is_remote_frame:
                    continue
                out.append((host_t, int(msg.arbitration_id), bytes(msg.data)))
        except (can.CanOperationError, OSError) as exc:
            self._lost(exc)
        except ValueError as exc:  # e.g. slcan parsing a damaged line
            log.debug("bad frame: %s", exc)
            self.codec.stats.checksum_failures += 1
        return out

    def read(self, timeout: float = 0.1) -> list[WheelSample]:
        frames = self._frames(timeout)
        if not frames:
            return []
        readings = []
        hosts = []
        feed = self.codec.feed_frame
        sink = self.raw_sink
        for host_t, fid, data in frames:
            if sink is not None:
                sink(host_t, fid, data)
            r = feed(fid, data)
            if r is not None:
                readings.append(r)
                hosts.append(host_t)
        if not readings:
            return []
        index, jump = self._unwrap.unwrap([r.counter for r in readings])
        host_last = hosts[-1]
        if jump > 0:
            t = self.clock.stamp(index[:jump], host_last)
            self.clock.reset()
            t += self.clock.stamp(index[jump:], host_last)
        else:
            if jump == 0:
                self.clock.reset()
            t = self.clock.stamp(index, host_last)
        k = 2.0 * math.pi * self.clock.rate_hz / self.ticks_per_rev
        mod = self.codec.tick_modulus
        out = []
        for ti, r in zip(t, readings, strict=True):
            if r.valid:
                out.append(WheelSample(ti, r.left_delta * k, r.right_delta * k, True,
                                       r.left_ticks, r.right_ticks, mod))
            else:
                out.append(WheelSample(ti, 0.0, 0.0, False, r.left_ticks, r.right_ticks, mod))
        self.health_counters.samples(host_last, len(out))
        return out

    def samples(self, stop: Event, timeout: float = 0.1) -> Iterator[WheelSample]:
        while not stop.is_set():
            yield from self.read(timeout)

    def health(self) -> HealthSnapshot:
        return self.health_counters.snapshot(self.codec.stats, time.monotonic_ns() / 1e9)


@functools.cache
def _chunked_slcan_bus() -> type:
    """python-can's ``slcan`` bus reading what the port holds per call.

    python-can reads an SLCAN adapter one byte per ``read(1)`` — a select and a read system
    call per byte, ~25 per frame, most of the wheel reader's CPU. This reads the pending bytes
    in one call and hands python-can one line at a time from them; parsing stays python-can's.
    Ports without a file descriptor (pyserial URLs) keep python-can's own reading. It overrides
    python-can's private ``_read`` (and uses ``_buffer``, ``serialPortOrig``), hence the pinned
    major version; ``test_chunked_slcan_reads_lines_cut_anywhere`` checks it.

    One difference: a line that is not ASCII raises ``ValueError`` (the reader counts a damaged
    frame and reads on), where python-can's own reading raises ``CanOperationError`` (which the
    reader would take for a lost adapter and reopen).
    """
    from can import CanOperationError
    from can.interfaces.slcan import slcanBus

    class ChunkedSlcanBus(slcanBus):
        _poll_fd: int | None = None
        _poll: select.poll

        def _read(self, timeout: float | None) -> str | None:
            fd = getattr(self.serialPortOrig, "fd", None)
            if fd is None:
                return super()._read(timeout)
            buf: bytearray = self._buffer
            if self._poll_fd != fd:
                self._poll = select.poll()
                self._poll.register(fd, select.POLLIN)
                self._poll_fd = fd
            deadline = None if timeout is None else time.monotonic() + timeout
            while True:
                ends = [i for i in (buf.find(b"\r"), buf.find(b"\a")) if i >= 0]
                if ends:
                    end = min(ends) + 1
                    line = bytes(buf[:end])
                    del buf[:end]
                    return line.decode()  # not ASCII: ValueError, a damaged frame
                if len(buf) > _SLCAN_MAX_LINE:
                    buf.clear()
                    raise ValueError("SLCAN line without terminator")
                left = None if deadline is None else max(0.0, deadline - time.monotonic()) * 1e3
                if not self._poll.poll(left):
                    return None
                try:
                    data = os.read(fd, 4096)
                except BlockingIOError:
                    continue
                if not data:
                    raise CanOperationError("SLCAN port readable but returned no data")
                buf += data

    return ChunkedSlcanBus
