"""Pure codecs for the KVH DSP-5000 single-axis fibre-optic gyro (DESIGN.md 3.2).

No I/O and no clock. Both codecs emit ``KvhReading`` in the device's sense (positive clockwise
seen from above when the sensitive axis points down); ``drivers.mounting`` applies the axis sign.

- ``dsp-ascii`` (``DspAsciiCodec``): lines ``f"{value:15.6f}   {bit}\\r\\n"`` at about 100 Hz;
  parsed by whitespace, not by column. A line does not say which mode made it, so the codec is
  told the mode the host commanded (``R`` rate °/s, ``A`` incremental angle ° since the
  last line, ``P`` integrated angle ° modulo 360). In ``P`` mode the codec unwraps across 360°.
- ``dsp-binary`` (``DspBinaryCodec``): 4-byte words, most significant byte first, at 1000 Hz:
  bit 31 valid, bits 30-29 sync counter, bits 28-27 type (0 rate, 1 incremental, 2 integrated),
  bit 26 parity, bits 25-0 two's-complement value; LSB 60 µ°/s (rate), 6 µ° (angles).
  Assumptions where the description is silent: even parity over all 32 bits, and the
  integrated angle is reported in [-180°, 180°) with the incremental-angle LSB. A stream has no
  sync byte, so lock needs 8 consecutive words with good parity, one type and counters +1. A
  word comes out once the next one continues the lock (1 ms later): a byte lost or added in
  a word's low bytes keeps its top bits and, half the time, its parity.

``KvhReading.delta`` is the angle change since the previous reading (rad) in the angle modes —
the increment itself in ``A``, the unwrapped difference in ``P`` — and NaN when the chain is
broken (first line, after a bad line or a ``Z``); the transport divides it by the line period.

The codec owns the host's side of the protocol too: ``mode_command(mode)`` returns the bytes
that command a mode (the letter three times) and reads what follows in that mode;
``zero_command()`` likewise for ``Z``. The transport only writes what they return.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from drivers.lines import LineSplitter
from drivers.presets import YAW_GYRO_PRESETS
from drivers.stats import CodecStats

_DEG = math.pi / 180.0


class KvhMode(StrEnum):
    """What the gyro reports, keyed by its one-letter command."""

    RATE = "R"
    INCREMENT = "A"
    ANGLE = "P"


ZERO_COMMAND = "Z"
#: The DSP-3000 family's documented full scale, °/s (``fusion.dataset.SensorSpecs``
#: ``yaw_gyro_range_deg_s``, which the daemon passes from the configuration).
DEFAULT_RANGE_DEG_S = 375.0
#: DESIGN 3.2: the host sends each command three times (the device ignores the repeats).
COMMAND_REPEATS = 3


@dataclass(slots=True)
class KvhReading:
    """``value``: rad/s in rate mode, rad (increment, or unwrapped integrated angle) otherwise;
    ``delta``: rad since the previous reading or NaN; ``counter``: binary sync counter or -1.
    Treat as read-only (not frozen only because frozen construction is slower)."""

    mode: KvhMode
    value: float
    delta: float
    valid: bool
    counter: int = -1


def _wrap_deg(d: float) -> float:
    return (d + 180.0) % 360.0 - 180.0


class _AngleChain:
    """Turns successive angle readings into unwrapped angles and deltas."""

    __slots__ = ("prev_deg", "unwrapped_deg")

    def __init__(self) -> None:
        self.prev_deg: float | None = None
        self.unwrapped_deg = 0.0

    def reset(self) -> None:
        self.prev_deg = None

    def plausible(self, angle_deg: float, max_step_deg: float) -> bool:
        """Whether ``angle_deg`` is within ``max_step_deg`` of the previous angle (or starts
        a chain)."""
        return self.prev_deg is None or abs(_wrap_deg(angle_deg - self.prev_deg)) <= max_step_deg

    def step(self, angle_deg: float) -> tuple[float, float]:
        """(unwrapped angle, delta) in rad; delta NaN at a chain start."""
        if self.prev_deg is None:
            self.unwrapped_deg = angle_deg
            delta = math.nan
        else:
            d = _wrap_deg(angle_deg - self.prev_deg)
            self.unwrapped_deg += d
            delta = d * _DEG
        self.prev_deg = angle_deg
        return self.unwrapped_deg * _DEG, delta


class _DspCodec:
    """What both DSP-5000 formats share: the mode, the statistics, the angle chain, and the
    host's commands (the codec owns the whole protocol; the reader writes what it returns)."""

    preset: str
    rate_hz: float
    baudrate: int
    line_bytes: int

    def __init__(self, mode: KvhMode | str = KvhMode.RATE,
                 range_deg_s: float = DEFAULT_RANGE_DEG_S) -> None:
        self.mode = KvhMode(mode)
        self.stats = CodecStats()
        self._chain = _AngleChain()
        # Physically possible: a rate within the datasheet range; an angle step per line
        # within what that range allows over a line period (+10 %: the line rate is +-3 %).
        self.max_rate_deg_s = range_deg_s
        self.max_step_deg = range_deg_s / self.rate_hz * 1.1

    def _out_of_range(self, nbytes: int) -> None:
        """A reading beyond what the device can measure: counted, never emitted."""
        self.stats.out_of_range += 1
        self.stats.dropped_bytes += nbytes
        self._chain.reset()

    def mode_command(self, mode: KvhMode | str) -> bytes:
        """The bytes that command ``mode``; what is decoded after this call is read in it."""
        self.mode = KvhMode(mode)
        self._chain.reset()
        return self.mode.value.encode() * COMMAND_REPEATS

    def zero_command(self) -> bytes:
        """The bytes that zero the integrated angle; the angle chain restarts at this call."""
        self._chain.reset()
        return ZERO_COMMAND.encode() * COMMAND_REPEATS


# The documented line f"{value:15.6f}   {bit}\r\n" and nothing else: 21 bytes, the value
# right-aligned in 15 columns with exactly six decimals, three spaces, the bit. Without a
# checksum the shape is the only integrity check: a line with a byte dropped, added or turned
# into another character class (most damage) no longer has it. Lines are still cut at "\n",
# not by position, so damage costs only the lines it touches.
_LINE = re.compile(rb" *(-?(?:0|[1-9][0-9]*)\.[0-9]{6})   ([01])\r")
_LINE_BYTES = 20  # without the newline the lines are cut at
_MAX_LINE = 64  # longer without a newline: garbage, dropped as one resync


class DspAsciiCodec(_DspCodec):
    """``dsp-ascii`` lines; ``mode`` follows the last ``mode_command``."""

    preset = "dsp-ascii"
    rate_hz = 100.0
    baudrate = 38400
    line_bytes = 21

    def __init__(self, mode: KvhMode | str = KvhMode.RATE,
                 range_deg_s: float = DEFAULT_RANGE_DEG_S) -> None:
        super().__init__(mode, range_deg_s)
        self._lines = LineSplitter(b"\n", _MAX_LINE, self.stats)

    def reset(self) -> None:
        self._lines.reset()
        self._chain.reset()

    def feed(self, data: bytes) -> list[KvhReading]:
        """Readings completed by ``data`` (any bytes; never raises)."""
        st = self.stats
        st.bytes += len(data)
        out: list[KvhReading] = []
        mode = self.mode
        chain = self._chain
        angle, rate = mode is KvhMode.ANGLE, mode is KvhMode.RATE
        limit = self.max_rate_deg_s if rate else self.max_step_deg
        for line in self._lines.split(data):
            m = _LINE.fullmatch(line) if len(line) == _LINE_BYTES else None
            if m is None:
                if line is self._lines.DROPPED:  # over-long, counted by the splitter
                    chain.reset()
                elif line.strip(b" \r\0"):
                    st.checksum_failures += 1
                    st.dropped_bytes += len(line) + 1
                    chain.reset()
                else:  # a blank line (a stray terminator) is no line
                    st.dropped_bytes += len(line) + 1
                continue
            v = float(m[1])
            valid = m[2] == b"1"
            if angle:
                if not (-360.0 <= v <= 360.0 and chain.plausible(v, limit)):
                    self._out_of_range(len(line) + 1)
                    continue
                value, delta = chain.step(v)
                reading = KvhReading(mode, value, delta, valid)
            elif not -limit <= v <= limit:
                self._out_of_range(len(line) + 1)
                continue
            elif rate:
                reading = KvhReading(mode, v * _DEG, math.nan, valid)
            else:
                reading = KvhReading(mode, v * _DEG, v * _DEG, valid)
            if not valid:
                st.invalid_flags += 1
            st.frames += 1
            out.append(reading)
        return out

    def encode(self, value: float, valid: bool = True, mode: KvhMode | str | None = None,
               counter: int = 0) -> bytes:
        """One line; ``value`` in SI for ``mode`` (rad/s or rad; integrated angle wrapped
        into [0, 360) degrees). ``counter`` is unused (lines carry none)."""
        md = KvhMode(mode) if mode is not None else self.mode
        deg = value / _DEG
        if md is KvhMode.ANGLE:
            deg %= 360.0
            if deg >= 359.9999995:  # would print as 360.000000
                deg = 0.0
        return f"{deg:15.6f}   {1 if valid else 0}\r\n".encode("ascii")


_TYPE_OF = {KvhMode.RATE: 0, KvhMode.INCREMENT: 1, KvhMode.ANGLE: 2}
_MODE_OF = {0: KvhMode.RATE, 1: KvhMode.INCREMENT, 2: KvhMode.ANGLE}
_LSB_DEG = {0: 60e-6, 1: 6e-6, 2: 6e-6}
_LOCK_WORDS = 8


def _even_parity_ok(words: np.ndarray) -> np.ndarray:
    return (np.bitwise_count(words) & 1) == 0


class DspBinaryCodec(_DspCodec):
    """``dsp-binary`` 4-byte words. Decoding ignores ``mode``: each word says its own type."""

    preset = "dsp-binary"
    rate_hz = 1000.0
    baudrate = 115200
    line_bytes = 4

    def __init__(self, mode: KvhMode | str = KvhMode.RATE,
                 range_deg_s: float = DEFAULT_RANGE_DEG_S) -> None:
        super().__init__(mode, range_deg_s)
        self._buf = bytearray()
        self._locked = False
        self._next_counter = 0
        self._type = 0
        self._was_locked = False
        # The last good word, held until the next one shows it was whole (see _take_words);
        # after a break, where it started relative to the buffer.
        self._held: int | None = None
        self._held_at = 0

    def reset(self) -> None:
        self._buf = bytearray()
        self._locked = False
        self._held = None
        self._chain.reset()

    @staticmethod
    def _words(arr: np.ndarray) -> np.ndarray:
        a = arr.astype(np.uint32)
        return (a[:-3] << 24) | (a[1:-2] << 16) | (a[2:-1] << 8) | a[3:]

    def feed(self, data: bytes) -> list[KvhReading]:
        """Readings completed by ``data`` (any bytes; never raises)."""
        st = self.stats
        st.bytes += len(data)
        self._buf += data
        out: list[KvhReading] = []
        while True:
            if not self._locked and not self._find_lock(out):
                break
            if not self._take_words(out):
                break
        return out

    def _find_lock(self, out: list[KvhReading]) -> bool:
        buf = self._buf
        need = 4 * _LOCK_WORDS
        if len(buf) < need:
            return False
        w = self._words(np.frombuffer(bytes(buf), np.uint8))
        ok = _even_parity_ok(w) & (((w >> 27) & 3) != 3)
        cnt = (w >> 29) & 3
        typ = (w >> 27) & 3
        npos = len(buf) - need + 1
        good = ok[:npos].copy()
        for j in range(1, _LOCK_WORDS):
            sl = slice(4 * j, 4 * j + npos)
            good &= ok[sl] & (cnt[sl] == (cnt[:npos] + j) % 4) & (typ[sl] == typ[:npos])
        hits = np.flatnonzero(good)
        if hits.size == 0:
            drop = npos
            self.stats.dropped_bytes += drop
            del buf[:drop]
            self._held_at -= drop
            return False
        p = int(hits[0])
        if p:
            self.stats.dropped_bytes += p
            del buf[:p]
        if self._held is not None:
            # On the old word grid the new lock shows the held word whole (the next one was
            # damaged in place, or words were lost). Off it, bytes went missing or came in,
            # in the held word or after it: where, the new place cannot always tell (a byte
            # lost in the held word or three in the next look alike, and so do garbage and a
            # word lengthened), and a word lost beats a wrong one.
            held, self._held = self._held, None
            if (p - self._held_at) % 4 == 0:
                self.stats.dropped_bytes -= 3  # (its last bytes were put back, and dropped)
                self._emit(np.array([held], dtype=np.uint32), out)
            else:
                self.stats.checksum_failures += 1
                self.stats.dropped_bytes += 1
        if self._was_locked:
            self.stats.resyncs += 1
        self._locked = self._was_locked = True
        self._next_counter = int(cnt[p])
        self._type = int(typ[p])
        self._chain.reset()
        return True

    def _take_words(self, out: list[KvhReading]) -> bool:
        """Decode whole words while the lock holds; False when more bytes are needed.

        A word is emitted once the next one continues the lock: a byte lost or added inside a
        word leaves its top bytes — valid bit, counter, type — whole, and it passes the 1-bit
        parity one time in two with wrong low bytes; the words after it are then off the
        grid. So the last good word is held, and when the lock breaks the search starts one
        byte into it: the new lock's place tells whether it was whole (``_find_lock``).
        """
        buf = self._buf
        nw = len(buf) // 4
        if nw == 0:
            return False
        a = np.frombuffer(bytes(buf[: 4 * nw]), dtype=">u4").astype(np.uint32)
        par = _even_parity_ok(a)
        cnt = (a >> 29) & 3
        typ = (a >> 27) & 3
        expected = (self._next_counter + np.arange(nw)) % 4
        good = par & (typ == self._type) & (cnt == expected)
        bad = np.flatnonzero(~good)
        f = int(bad[0]) if bad.size else nw
        if f:
            if self._held is not None:
                self._emit(np.concatenate(([self._held], a[:f - 1])).astype(np.uint32), out)
            elif f > 1:
                self._emit(a[:f - 1], out)
            self._held = int(a[f - 1])
            self._next_counter = (self._next_counter + f) % 4
            del buf[: 4 * f]
        if f == nw:
            return False
        # the word at f breaks the lock: count why, then search again from one byte into the
        # held word (or the next byte)
        st = self.stats
        if not par[f]:
            st.checksum_failures += 1
        elif cnt[f] != expected[f]:
            st.counter_gaps += 1
        self._locked = False
        if self._held is not None:
            buf[:0] = self._held.to_bytes(4, "big")[1:]
            self._held_at = -1
        else:
            st.dropped_bytes += 1
            del buf[:1]
        return True

    def _emit(self, words: np.ndarray, out: list[KvhReading]) -> None:
        st = self.stats
        raw = (words & 0x3FFFFFF).astype(np.int64)
        raw -= (raw & 0x2000000) << 1
        t = self._type
        mode = _MODE_OF[t]
        deg = raw * _LSB_DEG[t]
        valid = (words >> 31).astype(bool)
        cnts = (words >> 29) & 3
        if t == 2:  # integrated: each angle checked against the one before, in order
            chain, limit = self._chain, self.max_step_deg
            for v, ok, c in zip(deg.tolist(), valid.tolist(), cnts.tolist(), strict=True):
                if not chain.plausible(v, limit):
                    self._out_of_range(4)
                    continue
                value, delta = chain.step(v)
                st.frames += 1
                st.invalid_flags += not ok
                out.append(KvhReading(mode, value, delta, ok, c))
            return
        keep = np.abs(deg) <= (self.max_rate_deg_s if t == 0 else self.max_step_deg)
        rejected = int(keep.shape[0] - np.count_nonzero(keep))
        if rejected:
            st.out_of_range += rejected
            st.dropped_bytes += 4 * rejected
            deg, valid, cnts = deg[keep], valid[keep], cnts[keep]
        st.frames += int(deg.shape[0])
        st.invalid_flags += int(deg.shape[0] - np.count_nonzero(valid))
        rad = (deg * _DEG).tolist()
        second = itertools.repeat(math.nan) if t == 0 else rad  # rate: no delta
        out.extend(map(KvhReading, itertools.repeat(mode), rad, second, valid.tolist(),
                       cnts.tolist()))

    def encode(self, value: float, valid: bool = True, mode: KvhMode | str | None = None,
               counter: int = 0) -> bytes:
        """One word; ``value`` in SI for ``mode`` (integrated angle wrapped to [-180, 180))."""
        md = KvhMode(mode) if mode is not None else self.mode
        t = _TYPE_OF[md]
        deg = value / _DEG
        if md is KvhMode.ANGLE:
            deg = _wrap_deg(deg)
        raw = round(deg / _LSB_DEG[t])
        raw = max(-(1 << 25), min((1 << 25) - 1, raw)) & 0x3FFFFFF
        word = (int(valid) << 31) | ((counter & 3) << 29) | (t << 27) | raw
        if bin(word).count("1") & 1:
            word |= 1 << 26
        return word.to_bytes(4, "big")


KvhCodec = DspAsciiCodec | DspBinaryCodec

#: The codec of each name in ``drivers.presets.YAW_GYRO_PRESETS``.
CODECS: dict[str, type[DspAsciiCodec] | type[DspBinaryCodec]] = {
    DspAsciiCodec.preset: DspAsciiCodec, DspBinaryCodec.preset: DspBinaryCodec}


def make_kvh_codec(preset: str = "dsp-ascii", mode: KvhMode | str = KvhMode.RATE, *,
                   range_deg_s: float = DEFAULT_RANGE_DEG_S) -> KvhCodec:
    """The codec for ``preset`` (one of ``drivers.presets.YAW_GYRO_PRESETS``); readings beyond
    ``range_deg_s`` (the datasheet range) are rejected and counted in ``out_of_range``."""
    try:
        cls = CODECS[preset]
    except KeyError:
        raise ValueError(f"unknown KVH preset {preset!r}; known: {list(YAW_GYRO_PRESETS)}"
                         ) from None
    return cls(mode, range_deg_s)
