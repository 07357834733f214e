"""Serial transports: the DMARS-I and KVH readers the daemon runs, one per reader thread.

``SerialLink`` owns the port: exclusive open, short read time-outs, and when the port vanishes
(USB adapter unplugged, udev link or fake pseudo-terminal gone) it closes, then reopens the
*path* with back-off (50 ms doubling to 0.25 s), so a device that comes back is read again
within a second. Readers never raise for I/O trouble; they count it in their health.

``DmarsReader.read(timeout)`` / ``KvhReader.read(timeout)`` block for at most ``timeout``
seconds and return the samples completed meanwhile as ``fusion.measurements`` types, in vehicle
axes, time-stamped on the host monotonic clock (``drivers.timing``). ``samples(stop)`` iterates
until the ``threading.Event`` is set. ``health()`` is safe to call from any thread. Only decoding
and bookkeeping happen here, in plain Python per read (a read at a device's pace holds one
frame, where numpy's per-call overhead would be most of the cost): nothing CPU-heavy.

Optional ``raw_sink(t, data)`` receives every chunk of raw bytes with its receipt time (for the
recorder) in the reader thread; it must be quick.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import select
import termios
import time
from collections.abc import Callable, Iterator
from threading import Event

import serial

from drivers.dmars import FrameCodec
from drivers.health import Health, HealthSnapshot
from drivers.kvh import ZERO_COMMAND, KvhMode, KvhReading, make_kvh_codec
from drivers.layout import get_layout
from drivers.mounting import Mounting
from drivers.timing import CounterClock, Unwrapper
from fusion.measurements import ImuSample, YawGyroSample

log = logging.getLogger(__name__)

RawSink = Callable[[float, bytes], None]


def _now() -> float:
    return time.monotonic_ns() / 1e9


class SerialLink:
    """A serial port by path that reopens itself with back-off. Not thread-safe: one reader."""

    def __init__(self, port: str, baudrate: int, *, exclusive: bool = True,
                 backoff_initial_s: float = 0.05, backoff_max_s: float = 0.25,
                 on_open: Callable[[], None] | None = None, health: Health | None = None) -> None:
        self.port = port
        self.baudrate = baudrate
        self.exclusive = exclusive
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.on_open = on_open
        self.health = health or Health(device=port)
        self._ser: serial.Serial | None = None
        self._poll: select.poll | None = None
        self._fd = -1
        self._backoff = backoff_initial_s
        self._next_try = 0.0
        self._opened_before = False

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    def _try_open(self) -> bool:
        now = time.monotonic()
        if now < self._next_try:
            return False
        ser = None
        try:
            ser = serial.Serial(self.port, self.baudrate, timeout=0, exclusive=self.exclusive)
            ser.reset_input_buffer()  # bytes queued while nobody listened are stale
        except (OSError, serial.SerialException, ValueError, termios.error) as exc:
            if ser is not None:  # vanished between open and flush: release the exclusive lock
                with contextlib.suppress(OSError, serial.SerialException, termios.error):
                    ser.close()
            self._next_try = now + self._backoff
            self._backoff = min(self._backoff * 2, self.backoff_max_s)
            log.debug("open %s failed: %s", self.port, exc)
            return False
        self._ser = ser
        self._fd = ser.fileno()
        self._poll = select.poll()
        self._poll.register(self._fd, select.POLLIN)
        self._backoff = self.backoff_initial_s
        with self.health.lock:
            self.health.connected = True
            if self._opened_before:
                self.health.reconnects += 1
        if self._opened_before:
            log.info("%s reopened", self.port)
        self._opened_before = True
        if self.on_open is not None:
            self.on_open()
        return True

    def _lost(self, exc: BaseException) -> None:
        log.warning("%s lost: %s", self.port, exc)
        self.close()
        self._next_try = time.monotonic() + self.backoff_initial_s

    def read(self, timeout: float) -> bytes:
        """Bytes received within about ``timeout`` s (b"" on time-out or while the port is away)."""
        deadline = time.monotonic() + timeout
        while self._ser is None:
            if self._try_open():
                break
            left = deadline - time.monotonic()
            if left <= 0:
                return b""
            time.sleep(min(left, max(0.0, self._next_try - time.monotonic()), 0.05) or 0.005)
        poll, fd = self._poll, self._fd
        assert poll is not None
        try:
            # Straight from the descriptor (pyserial opens it non-blocking): pyserial's read()
            # costs two selects, two reads and two ioctls per frame, this one poll and one read.
            if not poll.poll(max(0.0, timeout) * 1e3):
                return b""
            data = os.read(fd, 65536)
            if not data:  # readable but empty: the other end is gone
                raise serial.SerialException("port readable but returned no data")
            return data
        except BlockingIOError:  # a spurious wake-up
            return b""
        except (OSError, serial.SerialException) as exc:
            self._lost(exc)
            return b""

    def write(self, data: bytes) -> bool:
        if self._ser is None:
            return False
        try:
            self._ser.write(data)
            return True
        except (OSError, serial.SerialException) as exc:
            self._lost(exc)
            return False

    def close(self) -> None:
        ser, self._ser, self._poll = self._ser, None, None
        with self.health.lock:
            self.health.connected = False
        if ser is not None:
            with contextlib.suppress(OSError, serial.SerialException):
                ser.close()


class DmarsReader:
    """DMARS-I (or any ``drivers.layout`` preset) on a serial port -> ``ImuSample``."""

    def __init__(self, port: str, baudrate: int | None = None, preset: str = "dmars-19",
                 mounting: Mounting | None = None, *, raw_sink: RawSink | None = None,
                 exclusive: bool = True) -> None:
        self.layout = get_layout(preset)
        self.codec = FrameCodec(self.layout)
        self.mounting = mounting or Mounting()
        self.raw_sink = raw_sink
        self.health_counters = Health(device=f"imu:{port}")
        baud = baudrate or self.layout.baudrate
        self.link = SerialLink(port, baud, exclusive=exclusive, on_open=self.codec.reset,
                               health=self.health_counters)
        frame_s = self.layout.length * 10 / baud  # start + 8 data + stop bits per byte
        self.clock = CounterClock(self.layout.rate_hz, latency_s=frame_s)
        self._unwrap = Unwrapper(self.layout.counter_modulus, self.layout.max_gap)

    def read(self, timeout: float = 0.1) -> list[ImuSample]:
        data = self.link.read(timeout)
        if not data:
            return []
        host_t = _now()
        if self.raw_sink is not None:
            self.raw_sink(host_t, data)
        readings = self.codec.feed(data)
        if not readings:
            return []
        # Plain Python throughout: a read at the device's pace holds one frame.
        index, jump = self._unwrap.unwrap([r.counter for r in readings])
        if jump > 0:
            t = self.clock.stamp(index[:jump], host_t)
            self.clock.reset()
            t += self.clock.stamp(index[jump:], host_t)
        else:
            if jump == 0:
                self.clock.reset()
            t = self.clock.stamp(index, host_t)
        to_vehicle = self.mounting.xyz_to_vehicle
        out = []
        for ti, r in zip(t, readings, strict=True):
            ax, ay, az = to_vehicle(r.ax, r.ay, r.az)
            gx, gy, gz = to_vehicle(r.gx, r.gy, r.gz)
            out.append(ImuSample(ti, ax, ay, az, gx, gy, gz, r.status, r.counter))
        self.health_counters.samples(host_t, len(out))
        return out

    def samples(self, stop: Event, timeout: float = 0.1) -> Iterator[ImuSample]:
        while not stop.is_set():
            yield from self.read(timeout)

    def health(self) -> HealthSnapshot:
        return self.health_counters.snapshot(self.codec.stats, _now())

    def close(self) -> None:
        self.link.close()


class KvhReader:
    """KVH DSP-5000 on a serial port -> ``YawGyroSample`` (rate about vehicle z, rad/s).

    Sends the configured mode (each command three times) when the port opens and again after
    ``silence_s`` without a line; ``zero()`` sends ``Z``. In the angle modes the rate is the
    angle change over the line period learnt from the line rate. ``mounting`` gives the axis
    sign (see ``drivers.mounting``).
    """

    def __init__(self, port: str, baudrate: int | None = None, preset: str = "dsp-ascii",
                 mode: KvhMode | str = KvhMode.RATE, mounting: Mounting | None = None, *,
                 silence_s: float = 0.5, raw_sink: RawSink | None = None,
                 exclusive: bool = True) -> None:
        self.codec = make_kvh_codec(preset, mode)
        self.mode = KvhMode(mode)
        self.mounting = mounting or Mounting()
        self.mounting.check_single_axis()
        self._factor = 1.0 / self.mounting.yaw_axis_factor
        self.silence_s = silence_s
        self.raw_sink = raw_sink
        self.health_counters = Health(device=f"yaw_gyro:{port}")
        baud = baudrate or self.codec.baudrate
        self.link = SerialLink(port, baud, exclusive=exclusive, on_open=self._on_open,
                               health=self.health_counters)
        self.clock = CounterClock(self.codec.rate_hz, learn_rate=True,
                                  latency_s=self.codec.line_bytes * 10 / baud)
        self._index = 0
        self._last_counter = -1
        self._last_line = 0.0
        self._last_command = 0.0

    def _on_open(self) -> None:
        self.codec.reset()
        self.clock.reset()
        self._last_counter = -1
        self._send_mode()

    def _send_mode(self) -> None:
        self._last_command = time.monotonic()
        self.codec.set_mode(self.mode)
        self.link.write(self.mode.value.encode() * 3)

    def set_mode(self, mode: KvhMode | str) -> None:
        """Command another mode (sent now and after every silence)."""
        self.mode = KvhMode(mode)
        self._send_mode()

    def zero(self) -> None:
        """Zero the integrated angle (``Z``, three times)."""
        if self.link.write(ZERO_COMMAND.encode() * 3):
            self.codec.zeroed()

    def read(self, timeout: float = 0.1) -> list[YawGyroSample]:
        data = self.link.read(timeout)
        mono = time.monotonic()
        if self.link.is_open and mono - max(self._last_line, self._last_command) > self.silence_s:
            log.info("%s silent for %.1f s: sending mode %s", self.link.port, self.silence_s,
                     self.mode.value)
            self._send_mode()
        if not data:
            return []
        host_t = _now()
        if self.raw_sink is not None:
            self.raw_sink(host_t, data)
        st = self.codec.stats
        bad_before = st.checksum_failures + st.resyncs
        readings = self.codec.feed(data)
        # each damaged line was a sample too: count it so later stamps stay on the device grid
        self._index += st.checksum_failures + st.resyncs - bad_before
        if not readings:
            return []
        self._last_line = mono
        n = len(readings)
        if readings[0].counter >= 0:  # dsp-binary words carry a 2-bit sequence counter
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

    def samples(self, stop: Event, timeout: float = 0.1) -> Iterator[YawGyroSample]:
        while not stop.is_set():
            yield from self.read(timeout)

    def health(self) -> HealthSnapshot:
        return self.health_counters.snapshot(self.codec.stats, _now())

    def close(self) -> None:
        self.link.close()


def _rate(r: KvhReading, period_s: float) -> float:
    if r.mode is KvhMode.RATE:
        return r.value
    return r.delta / period_s
