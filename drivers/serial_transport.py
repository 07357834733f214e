"""Serial transports: the DMARS-I and KVH readers the daemon runs, one per reader thread.

Both are thin subclasses of ``SerialReader`` (itself a ``drivers.reader.DeviceReader``): the
base opens the port by path or pyserial URL (``drivers.serial_port``: ``loop://``, ``spy://``,
``socket://``), exclusively, reads it with short time-outs and reopens it with back-off when
it vanishes (USB adapter unplugged, udev link or fake pseudo-terminal gone). A subclass only
turns the codec's readings into ``fusion.measurements`` samples in vehicle axes, time-stamped
on the host monotonic clock (``drivers.timing``). Only decoding and bookkeeping happen here,
in plain Python per read (a read at a device's pace holds one frame, where numpy's per-call
overhead would be most of the cost): nothing CPU-heavy.

Optional ``raw_sink(t, data)`` receives every chunk of raw bytes with its receipt time (for the
recorder) in the reader thread; it must be quick.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TypeVar

from drivers.dmars import FrameCodec
from drivers.kvh import (
    DEFAULT_RANGE_DEG_S,
    DspBinaryCodec,
    KvhMode,
    KvhReading,
    make_kvh_codec,
)
from drivers.layout import get_layout
from drivers.mounting import Mounting
from drivers.reader import DeviceReader, LinkLost
from drivers.serial_port import PortReader, open_port
from drivers.stats import CodecStats
from drivers.timing import CounterClock
from fusion.measurements import ImuSample, YawGyroSample

log = logging.getLogger(__name__)

RawSink = Callable[[float, bytes], None]
SampleT = TypeVar("SampleT")


class SerialReader(DeviceReader[bytes, SampleT]):
    """A ``DeviceReader`` on a serial port (path or pyserial URL); subclasses ``_decode``."""

    def __init__(self, device: str, port: str, baudrate: int, stats: CodecStats,
                 clock: CounterClock, *, exclusive: bool = True, raw_sink: RawSink | None = None,
                 counter_modulus: int = 2**62, max_step: int | None = None) -> None:
        super().__init__(device, stats, clock, counter_modulus=counter_modulus,
                         max_step=max_step)
        self.port = port
        self.baudrate = baudrate
        self.exclusive = exclusive
        self.raw_sink = raw_sink
        self._reader: PortReader | None = None

    def _open(self) -> None:
        self._reader = PortReader(open_port(self.port, self.baudrate, exclusive=self.exclusive))

    def _close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.port.close()

    def _recv_raw(self, timeout: float) -> bytes:
        assert self._reader is not None
        return self._reader.read(timeout)

    def _write(self, data: bytes) -> bool:
        """Send ``data`` (what the codec made); False when the port is closed or gone."""
        if self._reader is None:
            return False
        try:
            self._reader.write(data)
        except LinkLost as exc:
            self._lost(exc)
            return False
        return True


class DmarsReader(SerialReader[ImuSample]):
    """DMARS-I (or any ``drivers.layout`` preset) on a serial port -> ``ImuSample``."""

    def __init__(self, port: str, baudrate: int | None = None, preset: str = "dmars-19",
                 mounting: Mounting | None = None, *, raw_sink: RawSink | None = None,
                 exclusive: bool = True) -> None:
        self.layout = lay = get_layout(preset)
        self.codec = FrameCodec(lay)
        self.mounting = mounting or Mounting()
        baud = baudrate or lay.baudrate
        frame_s = lay.length * 10 / baud  # start + 8 data + stop bits per byte
        super().__init__(f"imu:{port}", port, baud, self.codec.stats,
                         # a 32-bit counter never wraps over a loss; a 7-bit one may
                         CounterClock(lay.rate_hz, latency_s=frame_s,
                                      wrap=lay.counter_modulus if lay.counter_modulus <= 1 << 16
                                      else 0),
                         exclusive=exclusive,
                         raw_sink=raw_sink, counter_modulus=lay.counter_modulus,
                         max_step=lay.max_gap)

    def _opened(self) -> None:
        self.codec.reset()  # keeps the last counter: frames lost meanwhile count as a gap

    def _decode(self, data: bytes, host_t: float) -> list[ImuSample]:
        if self.raw_sink is not None:
            self.raw_sink(host_t, data)
        readings = self.codec.feed(data)
        if not readings:
            return []
        # Plain Python throughout: a read at the device's pace holds one frame.
        t = self._stamp([r.counter for r in readings], host_t)
        to_vehicle = self.mounting.xyz_to_vehicle
        out = []
        for ti, r in zip(t, readings, strict=True):
            ax, ay, az = to_vehicle(r.ax, r.ay, r.az)
            gx, gy, gz = to_vehicle(r.gx, r.gy, r.gz)
            out.append(ImuSample(ti, ax, ay, az, gx, gy, gz, r.status, r.counter))
        self.health_counters.samples(host_t, len(out))
        return out


class KvhReader(SerialReader[YawGyroSample]):
    """KVH DSP-5000 on a serial port -> ``YawGyroSample`` (rate about vehicle z, rad/s).

    Sends the configured mode when the port opens and again after ``silence_s`` without a
    line; ``zero()`` zeroes the integrated angle. The codec makes the command bytes (each
    command three times) and follows the mode it commanded. In the angle modes the rate is the
    angle change over the line period learnt from the line rate. ``mounting`` gives the axis
    sign (see ``drivers.mounting``); ``range_deg_s`` is the datasheet range (rates beyond it,
    and angle steps beyond what it allows, are rejected and counted in ``out_of_range``).
    """

    def __init__(self, port: str, baudrate: int | None = None, preset: str = "dsp-ascii",
                 mode: KvhMode | str = KvhMode.RATE, mounting: Mounting | None = None, *,
                 silence_s: float = 0.5, raw_sink: RawSink | None = None,
                 exclusive: bool = True, range_deg_s: float = DEFAULT_RANGE_DEG_S) -> None:
        self.codec = codec = make_kvh_codec(preset, mode, range_deg_s=range_deg_s)
        # The binary words' 2-bit counter wraps every 4 words: far too fast to tell a loss of
        # whole wraps from jitter (CounterClock's wrap); the capped rise takes such a loss.
        self._sequenced = isinstance(codec, DspBinaryCodec)
        self.mode = KvhMode(mode)
        self.mounting = mounting or Mounting()
        self.mounting.check_single_axis()
        self._factor = 1.0 / self.mounting.yaw_axis_factor
        self.silence_s = silence_s
        baud = baudrate or codec.baudrate
        super().__init__(f"yaw_gyro:{port}", port, baud, codec.stats,
                         CounterClock(codec.rate_hz, learn_rate=True,
                                      latency_s=codec.line_bytes * 10 / baud),
                         exclusive=exclusive, raw_sink=raw_sink)
        self._index = 0
        self._last_counter = -1
        self._last_line = 0.0
        self._last_command = 0.0

    def _opened(self) -> None:
        self.codec.reset()
        self.clock.reset()
        self._last_counter = -1
        self._send_mode()

    def _send_mode(self) -> None:
        self._last_command = time.monotonic()
        self._write(self.codec.mode_command(self.mode))

    def set_mode(self, mode: KvhMode | str) -> None:
        """Command another mode (sent now and after every silence)."""
        self.mode = KvhMode(mode)
        self._send_mode()

    def zero(self) -> None:
        """Zero the integrated angle."""
        self._write(self.codec.zero_command())

    def read(self, timeout: float = 0.1) -> list[YawGyroSample]:
        out = super().read(timeout)
        now = time.monotonic()
        if (now - self._last_line > self.silence_s and now - self._last_command > self.silence_s
                and self._open_now):
            log.info("%s silent for %.1f s: sending mode %s", self.port, self.silence_s,
                     self.mode.value)
            self._send_mode()
        return out

    def _decode(self, data: bytes, host_t: float) -> list[YawGyroSample]:
        if self.raw_sink is not None:
            self.raw_sink(host_t, data)
        st = self.codec.stats
        bad_before = st.checksum_failures + st.resyncs + st.out_of_range
        readings = self.codec.feed(data)
        if not self._sequenced:
            # each rejected line was a sample too: count it so stamps stay on the device grid
            self._index += st.checksum_failures + st.resyncs + st.out_of_range - bad_before
        if not readings:
            return []
        self._last_line = time.monotonic()
        n = len(readings)
        if self._sequenced:  # the 2-bit sequence counter steps over the rejected words too
            index = []
            i, last = self._index, self._last_counter
            for r in readings:
                i += 1 if last < 0 else ((r.counter - last) % 4 or 4)
                index.append(i)
                last = r.counter
            self._last_counter = last
        else:
            index = list(range(self._index + 1, self._index + n + 1))
        self._index = index[-1]
        t = self.clock.stamp(index, host_t)
        period = 1.0 / self.clock.rate_hz
        f = self._factor
        out = []
        for ti, r in zip(t, readings, strict=True):
            out.append(YawGyroSample(ti, _rate(r, period) * f, r.valid))
        self.health_counters.samples(host_t, n)
        # angle modes without a delta yet give NaN: not a measurement
        return [s for s in out if not math.isnan(s.rate_rad_s)]


def _rate(r: KvhReading, period_s: float) -> float:
    if r.mode is KvhMode.RATE:
        return r.value
    return r.delta / period_s
