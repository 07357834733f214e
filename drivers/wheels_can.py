"""Pure codec for the rear-wheel encoder CAN message (DESIGN.md 3.3).

The DBC is the source of truth: the message and signal names come from configuration, and the
bit positions, widths, byte orders, signedness and scales are read from the DBC with cantools
once, then compiled into shift-and-mask extractors (cantools' own per-frame decode costs tens of
microseconds; the compiled form a few). Tests check the compiled form against cantools.

Per accepted frame the codec forms tick deltas with rollover at 2^N (N the DBC width of the tick
signals): ``d = (new - old) mod 2^N; if d >= 2^(N-1): d -= 2^N``. A checksum failure, a
rolling-counter gap (or repeat), an invalid bit or an ``INVALID`` direction breaks the delta
chain: that frame's reading has ``valid=False`` and the next good frame starts a new chain. The
codec has no clock; the transport divides by the frame period.

A frame is the message only with its identifier *and* its identifier format (11-bit standard
or 29-bit extended, from the DBC): an extended frame never aliases a standard one. With
``max_step_ticks`` (what the top speed allows in one frame period, ``max_step_ticks_at``) a
delta beyond it is physically impossible: the reading is invalid and counted in
``out_of_range``, and the next delta starts from its counts (an encoder that jumped once is
read again at the next frame).

Checksums (``checksum_kind``): ``'sum8-id'`` (default DBC: 0xFF XOR the byte sum of the other
payload bytes and both identifier bytes, mod 256), ``'xor8'`` (XOR of the other payload bytes),
``'none'``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from drivers.stats import CodecStats

if TYPE_CHECKING:
    from cantools.database.can import Signal

#: One CAN data frame as the codecs pass it: (arbitration id, extended (29-bit) id, payload).
#: The extended flag is part of the identity: 0x1A0 extended is not the standard 0x1A0.
CanFrame = tuple[int, bool, bytes]

DEFAULT_DBC = "rear_wheels.dbc"
DIRECTION_INVALID = 3
#: An 8-byte standard frame on a 500 kbit/s bus (~111 bits with stuffing and spacing), s.
FRAME_WIRE_S = 130e-6


def default_dbc_path() -> Path:
    """The DBC shipped as package data."""
    return Path(str(resources.files("drivers") / "data" / DEFAULT_DBC))


@dataclass(slots=True, frozen=True)
class SignalSpec:
    """One signal compiled from the DBC: ``raw = (payload_int >> shift) & mask``."""

    name: str
    shift: int
    length: int
    big_endian: bool
    signed: bool
    scale: float
    offset: float
    start_byte: int
    end_byte: int  # exclusive: the payload bytes the signal touches

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1

    def raw(self, little: int, big: int) -> int:
        v = ((big if self.big_endian else little) >> self.shift) & self.mask
        if self.signed and v >> (self.length - 1):
            v -= 1 << self.length
        return v

    def insert(self, little: int, big: int, raw: int) -> tuple[int, int]:
        """(little, big) payload integers with ``raw`` written into this signal."""
        v = (raw & self.mask) << self.shift
        clear = ~(self.mask << self.shift)
        if self.big_endian:
            return little, (big & clear) | v
        return (little & clear) | v, big


def compile_signal(signal: Signal, dlc: int) -> SignalSpec:
    """Shift/mask form of a cantools signal in a ``dlc``-byte message."""
    start = int(signal.start)
    length = int(signal.length)
    big = signal.byte_order == "big_endian"
    if big:
        # DBC big-endian start bit is the MSB in "sawtooth" numbering; go to a linear
        # MSB-first bit index, then to a shift from the right of the big-endian integer.
        msb_linear = 8 * (start // 8) + (7 - start % 8)
        lsb_linear = msb_linear + length - 1
        shift = 8 * dlc - 1 - lsb_linear
        first, last = msb_linear // 8, lsb_linear // 8
    else:
        shift = start
        first, last = start // 8, (start + length - 1) // 8
    return SignalSpec(
        name=str(signal.name), shift=shift, length=length, big_endian=big,
        signed=bool(signal.is_signed), scale=float(signal.scale), offset=float(signal.offset),
        start_byte=first, end_byte=last + 1,
    )


@dataclass(slots=True, frozen=True)
class WheelSignals:
    """Names of the message and its signals in the DBC (configuration)."""

    message: str = "REAR_WHEEL_TICKS"
    left_ticks: str = "RL_TICKS"
    right_ticks: str = "RR_TICKS"
    left_valid: str | None = "RL_VALID"
    right_valid: str | None = "RR_VALID"
    left_direction: str | None = "RL_DIR"
    right_direction: str | None = "RR_DIR"
    counter: str | None = "ROLLING_COUNTER"
    checksum: str | None = "CHECKSUM"
    checksum_kind: str = "sum8-id"


@dataclass(slots=True)
class WheelReading:
    """One accepted frame: raw cumulative counts, tick deltas since the previous frame (0 when
    ``valid`` is false), the rolling counter (-1 without one) and its steps since the last
    accepted frame. Treat as read-only."""

    counter: int
    left_ticks: int
    right_ticks: int
    left_delta: int
    right_delta: int
    valid: bool


def max_step_ticks_at(speed_mps: float, wheel_radius_m: float, ticks_per_rev: int,
                      frame_s: float) -> int:
    """The most ticks a wheel can turn in one frame period at ``speed_mps`` (+10 %: the node's
    frame rate is only nominal, and a real top speed is not exact)."""
    return math.ceil(speed_mps / (2 * math.pi * wheel_radius_m) * ticks_per_rev * frame_s * 1.1)


class WheelCodec:
    """Decoder/encoder of the wheel-tick message, compiled from a DBC."""

    def __init__(self, dbc: str | Path | None = None, signals: WheelSignals | None = None, *,
                 max_step_ticks: int | None = None) -> None:
        from cantools.database.can import Database

        self.signals = sig = signals or WheelSignals()
        path = Path(dbc) if dbc is not None else default_dbc_path()
        db = Database()
        db.add_dbc_file(str(path))
        msg = db.get_message_by_name(sig.message)
        self.frame_id: int = int(msg.frame_id)
        self.is_extended: bool = bool(msg.is_extended_frame)
        self.dlc: int = int(msg.length)
        self.cycle_time_s: float = (msg.cycle_time or 10) / 1000.0
        by_name = {s.name: s for s in msg.signals}

        def spec(name: str | None) -> SignalSpec | None:
            if name is None:
                return None
            if name not in by_name:
                raise ValueError(f"DBC {path} message {sig.message} has no signal {name!r}")
            return compile_signal(by_name[name], self.dlc)

        left, right = spec(sig.left_ticks), spec(sig.right_ticks)
        assert left is not None and right is not None
        self.left, self.right = left, right
        self.left_valid, self.right_valid = spec(sig.left_valid), spec(sig.right_valid)
        self.left_dir, self.right_dir = spec(sig.left_direction), spec(sig.right_direction)
        self.counter = spec(sig.counter)
        self.checksum = spec(sig.checksum)
        if sig.checksum_kind not in ("sum8-id", "xor8", "none"):
            raise ValueError(f"unknown checksum kind {sig.checksum_kind!r}")
        self._ck_kind = sig.checksum_kind if self.checksum is not None else "none"
        if self._ck_kind != "none" and self.checksum is not None:
            if self.checksum.length != 8 or self.checksum.shift % 8:
                raise ValueError("checksum signal must be one whole byte")
            self._ck_byte = (self.checksum.shift // 8 if not self.checksum.big_endian
                             else self.dlc - 1 - self.checksum.shift // 8)
        else:
            self._ck_byte = -1
        self._id_sum = (self.frame_id & 0xFF) + ((self.frame_id >> 8) & 0xFF) + (
            (self.frame_id >> 16) & 0xFF) + ((self.frame_id >> 24) & 0xFF)
        for s in (left, right, self.counter):
            if s is not None and s.signed:
                raise ValueError(f"signal {s.name} must be unsigned (a counter)")

        def fast(s: SignalSpec) -> tuple[int, int, int]:
            return (1 if s.big_endian else 0, s.shift, s.mask)

        self._fast_left, self._fast_right = fast(left), fast(right)
        self._fast_counter = fast(self.counter) if self.counter else None
        # (word, shift, mask, value meaning "invalid")
        self._fast_flags = [(*fast(s), 0) for s in (self.left_valid, self.right_valid) if s]
        self._fast_flags += [(*fast(s), DIRECTION_INVALID)
                             for s in (self.left_dir, self.right_dir) if s]
        specs = [s for s in (left, right, self.counter, self.left_valid, self.right_valid,
                             self.left_dir, self.right_dir) if s is not None]
        self._orders = (any(not s.big_endian for s in specs), any(s.big_endian for s in specs))
        self.tick_modulus = 1 << left.length
        self.counter_modulus = 1 << self.counter.length if self.counter else 0
        self.scale = left.scale
        self.max_step_ticks = max_step_ticks
        self.stats = CodecStats()
        self._prev: tuple[int, int, int] | None = None  # counter, left raw, right raw

    # -- checksums ----------------------------------------------------------------------------

    def _checksum(self, data: bytes) -> int:
        i = self._ck_byte
        if self._ck_kind == "sum8-id":
            return 0xFF ^ ((sum(data) - data[i] + self._id_sum) & 0xFF)
        acc = 0
        for j, b in enumerate(data):
            if j != i:
                acc ^= b
        return acc

    # -- decoding -----------------------------------------------------------------------------

    def reset(self) -> None:
        self._prev = None

    def feed(self, frames: Iterable[CanFrame]) -> list[WheelReading]:
        """Readings for (arbitration id, extended, payload) frames; other frames are ignored."""
        out = []
        for fid, extended, data in frames:
            r = self.feed_frame(fid, extended, data)
            if r is not None:
                out.append(r)
        return out

    def feed_frame(self, arbitration_id: int, is_extended: bool, data: bytes
                   ) -> WheelReading | None:
        """The reading of one frame, or None when it is not ours or fails its checksum."""
        if arbitration_id != self.frame_id or is_extended != self.is_extended:
            return None
        st = self.stats
        n = len(data)
        st.bytes += n
        if n != self.dlc:
            st.checksum_failures += 1
            self._prev = None
            return None
        if self._ck_byte >= 0 and self._checksum(data) != data[self._ck_byte]:
            st.checksum_failures += 1
            self._prev = None
            return None
        little, big = self._orders  # (only the byte orders the signals use)
        words = (int.from_bytes(data, "little") if little else 0,
                 int.from_bytes(data, "big") if big else 0)
        st.frames += 1
        lw, ls, lm = self._fast_left
        rw, rs, rm = self._fast_right
        lt = (words[lw] >> ls) & lm
        rt = (words[rw] >> rs) & rm
        if self._fast_counter is not None:
            cw, cs, cm = self._fast_counter
            c = (words[cw] >> cs) & cm
        else:
            c = -1
        for w, sh, m, bad in self._fast_flags:
            if (words[w] >> sh) & m == bad:
                st.invalid_flags += 1
                self._prev = None
                return WheelReading(c, lt, rt, 0, 0, False)
        prev = self._prev
        self._prev = (c, lt, rt)
        if prev is None:
            return WheelReading(c, lt, rt, 0, 0, False)
        if c >= 0 and (c - prev[0]) % self.counter_modulus != 1:
            st.counter_gaps += 1
            return WheelReading(c, lt, rt, 0, 0, False)
        mod = self.tick_modulus
        half = mod >> 1
        dl = (lt - prev[1]) % mod
        dr = (rt - prev[2]) % mod
        if dl >= half:
            dl -= mod
        if dr >= half:
            dr -= mod
        limit = self.max_step_ticks
        if limit is not None and (abs(dl) > limit or abs(dr) > limit):
            st.out_of_range += 1
            return WheelReading(c, lt, rt, 0, 0, False)
        return WheelReading(c, lt, rt, dl, dr, True)

    # -- encoding -----------------------------------------------------------------------------

    def encode(self, counter: int, left_ticks: int, right_ticks: int, left_valid: bool = True,
               right_valid: bool = True, left_direction: int = 1,
               right_direction: int = 1) -> bytes:
        """The payload for these values (ticks taken modulo 2^N); checksum filled in."""
        little = big = 0
        fields: list[tuple[SignalSpec | None, int]] = [
            (self.left, left_ticks), (self.right, right_ticks),
            (self.left_valid, int(left_valid)), (self.right_valid, int(right_valid)),
            (self.left_dir, left_direction), (self.right_dir, right_direction),
            (self.counter, counter),
        ]
        for spec, raw in fields:
            if spec is not None:
                little, big = spec.insert(little, big, raw)
        # merge the two views (each signal lives in one of them)
        data = bytearray(a | b for a, b in zip(little.to_bytes(self.dlc, "little"),
                                               big.to_bytes(self.dlc, "big"), strict=True))
        if self._ck_byte >= 0:
            data[self._ck_byte] = self._checksum(bytes(data))
        return bytes(data)
