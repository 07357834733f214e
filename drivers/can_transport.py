"""CAN transport for the rear-wheel encoders: python-can bus -> ``WheelSample``.

A thin ``drivers.reader.DeviceReader``: any python-can ``interface``/``channel`` from
configuration — ``socketcan``/``can0`` on the truck; on a bench ``slcan`` over a
pseudo-terminal (the fake Lawicel adapter of ``drivers.fake_wheels``; opened with
``sleep_after_open=0``), ``virtual`` in-process or ``udp_multicast``. When the bus fails
(adapter gone, bus-off) the base shuts it down and reopens it with back-off (50 ms doubling to
0.25 s). Error frames and bus-off are counted.

``WheelReader.read(timeout)`` waits at most ``timeout`` s for the first frame, then drains what
is already queued (at most ``max_batch`` frames, so buffering stays bounded) and returns
``WheelSample`` with ``t`` on the host monotonic clock — de-jittered with the rolling counter
and the learnt frame rate (``drivers.timing``) — and wheel rates 2π·d/(ticks_per_rev·Δt), Δt
the counter steps over the learnt rate. A sample whose delta chain is broken has
``valid=False`` and rates 0.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections import deque
from pathlib import Path
from typing import Any

from drivers.reader import DeviceReader, LinkLost, host_now
from drivers.serial_port import PortReader
from drivers.slcan import SlcanFramer
from drivers.timing import CounterClock
from drivers.wheels_can import (
    FRAME_WIRE_S,
    CanFrame,
    WheelCodec,
    WheelSignals,
    max_step_ticks_at,
)
from fusion.measurements import WheelSample

log = logging.getLogger(__name__)

#: How far the wheel node's frame rate may be from the DBC's cycle time: a crystal's 100 ppm,
#: ten times over. A fitted rate is taken only when it is better than that.
WHEEL_RATE_TOLERANCE = 1e-3

CAN_ERR_BUSOFF = 0x40  # SocketCAN error-class bit in an error frame's identifier

#: A received frame: (host receipt time, arbitration id, extended id, payload).
Frame = tuple[float, int, bool, bytes]


class WheelReader(DeviceReader[list[Frame], WheelSample]):
    """Rear-wheel encoder node on a CAN bus."""

    def __init__(self, interface: str = "socketcan", channel: str = "can0",
                 bitrate: int | None = 500000, dbc: str | Path | None = None,
                 signals: WheelSignals | None = None, ticks_per_rev: int = 2048, *,
                 wheel_radius_m: float = 0.36, max_speed_mps: float = 45.0,
                 bus_kwargs: dict[str, Any] | None = None, max_batch: int = 256,
                 backoff_initial_s: float = 0.05, backoff_max_s: float = 0.25,
                 raw_sink: Any = None) -> None:
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self.codec = codec = WheelCodec(dbc, signals)
        # a tick step beyond the truck's top speed is no measurement (DESIGN 4.4a)
        codec.max_step_ticks = max_step_ticks_at(max_speed_mps, wheel_radius_m, ticks_per_rev,
                                                 codec.cycle_time_s)
        self._framer = SlcanFramer(codec.stats)  # slcan only: damaged lines count as the codec's
        self.ticks_per_rev = ticks_per_rev
        self.bus_kwargs = dict(bus_kwargs or {})
        if interface == "slcan":
            self.bus_kwargs.setdefault("sleep_after_open", 0)
        self.max_batch = max_batch
        self.raw_sink = raw_sink  # raw_sink(t, arbitration_id, data) for the recorder
        mod = codec.counter_modulus or 2**62
        super().__init__(f"wheels:{interface}:{channel}", codec.stats,
                         CounterClock(1.0 / codec.cycle_time_s, learn_rate=True,
                                      latency_s=FRAME_WIRE_S, wrap=codec.counter_modulus,
                                      rate_tolerance=WHEEL_RATE_TOLERANCE),
                         counter_modulus=mod, max_step=max(1, mod // 2),
                         backoff_initial_s=backoff_initial_s, backoff_max_s=backoff_max_s)
        self._bus: Any = None

    # -- bus handling -------------------------------------------------------------------------

    def _open(self) -> None:
        import can

        kwargs = dict(self.bus_kwargs)
        if self.bitrate is not None and self.interface not in ("virtual", "udp_multicast"):
            kwargs["bitrate"] = self.bitrate
        if self.interface == "slcan":
            bus = _chunked_slcan_bus()(channel=self.channel, framer=self._framer, **kwargs)
        else:
            bus = can.Bus(interface=self.interface, channel=self.channel, **kwargs)
        try:
            if self.interface == "socketcan":
                # kernel-side: other traffic never wakes the reader; error frames pass by the
                # separate error filter. Elsewhere python-can filters in software and would
                # drop error frames too, so the codec ignores foreign identifiers instead.
                bus.set_filters([{"can_id": self.codec.frame_id,
                                  "can_mask": 0x1FFFFFFF if self.codec.is_extended else 0x7FF,
                                  "extended": self.codec.is_extended}])
        except BaseException:  # opened, then the filter failed: do not leak the bus
            bus.shutdown()
            raise
        self._bus = bus

    def _opened(self) -> None:
        self.codec.reset()
        self._framer.reset()
        self._unwrap.reset()
        self.clock.reset()

    def _close(self) -> None:
        bus, self._bus = self._bus, None
        if bus is not None:
            bus.shutdown()

    # -- reading ------------------------------------------------------------------------------

    def _recv_raw(self, timeout: float) -> list[Frame]:
        import can

        bus = self._bus
        if self.interface == "slcan":
            frames = bus.read_frames(timeout)  # never raises for a damaged line
            host_t = host_now()
            return [(host_t, fid, ext, data) for fid, ext, data in frames]
        out: list[Frame] = []
        wait = timeout
        try:
            while len(out) < self.max_batch:
                msg = bus.recv(wait)
                if msg is None:
                    break
                wait = 0.0
                host_t = host_now()
                if msg.is_error_frame:
                    with self.health_counters.lock:
                        self.health_counters.error_frames += 1
                        if msg.arbitration_id & CAN_ERR_BUSOFF:
                            self.health_counters.bus_off += 1
                    continue
                if msg.is_remote_frame:
                    continue
                out.append((host_t, int(msg.arbitration_id), msg.is_extended_id,
                            bytes(msg.data)))
        except (can.CanOperationError, OSError) as exc:
            if not out:
                raise LinkLost(str(exc)) from exc
            self._lost(exc)  # keep the frames already read
        return out

    def _decode(self, frames: list[Frame], host_t: float) -> list[WheelSample]:
        readings = []
        host_last = 0.0  # receipt of the last reading's frame
        feed = self.codec.feed_frame
        sink = self.raw_sink
        for frame_t, fid, extended, data in frames:
            if sink is not None:
                sink(frame_t, fid, data)
            r = feed(fid, extended, data)
            if r is not None:
                readings.append(r)
                host_last = frame_t
        if not readings:
            return []
        t = self._stamp([r.counter for r in readings], host_last)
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


@functools.cache
def _chunked_slcan_bus() -> type:
    """python-can's ``slcan`` bus, read our way: all pending bytes per call, lines by
    ``drivers.slcan.SlcanFramer``.

    python-can opens the adapter, sets the bit rate and opens the channel; its reading costs a
    select and a read system call per byte (~25 per frame, most of the wheel reader's CPU),
    and its line parser raises ``IndexError`` on a damaged short line (losing the frames read
    before it). ``read_frames(timeout)`` reads what the port holds in one call
    (``drivers.serial_port``; pyserial URLs too) and returns the frames completed, damaged lines
    counted in the framer's statistics; ``bus.recv()`` is served from the same. It uses
    python-can's ``serialPortOrig``, hence the pinned major version.
    """
    from can import CanOperationError, Message
    from can.interfaces.slcan import slcanBus

    class ChunkedSlcanBus(slcanBus):
        def __init__(self, channel: str, *, framer: SlcanFramer | None = None,
                     **kwargs: Any) -> None:
            self.framer = framer if framer is not None else SlcanFramer()
            self._pending: deque[CanFrame] = deque()
            super().__init__(channel, **kwargs)
            self._port = PortReader(self.serialPortOrig)

        def read_frames(self, timeout: float) -> list[CanFrame]:
            """Frames completed within ``timeout`` s; ``LinkLost`` when the adapter is gone."""
            frames = list(self._pending)
            self._pending.clear()
            return frames + self.framer.feed(self._port.read(0.0 if frames else timeout))

        def flush(self) -> None:
            self.framer.reset()
            self._pending.clear()
            super().flush()

        def _recv_internal(self, timeout: float | None) -> tuple[Message | None, bool]:
            if not self._pending:
                try:  # None (block) in slices: python-can's recv() calls again
                    self._pending.extend(self.read_frames(1.0 if timeout is None else timeout))
                except LinkLost as exc:
                    raise CanOperationError(str(exc)) from exc
            if not self._pending:
                return None, False
            fid, extended, data = self._pending.popleft()
            return Message(arbitration_id=fid, is_extended_id=extended, data=data,
                           timestamp=time.time()), False

    return ChunkedSlcanBus
