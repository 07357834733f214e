"""Pure codec for fixed-length binary IMU frames (DMARS-I ``dmars-19``, ``kvh-format-a``).

No I/O and no clock: ``feed(bytes)`` returns the readings completed so far (device axes, SI
units, the device's own counter and status) and keeps the incomplete rest; ``encode`` gives the
device's bytes, for the fakes. The transport (``drivers.serial_transport``) adds time stamps.

Framing (the same decisions whatever way the stream is cut into chunks):

1. every position holding the sync bytes with a whole frame behind it is a candidate; the
   checksums of all candidates are checked at once with numpy;
2. walking the checksum-valid candidates in order, a candidate overlapping an accepted frame is
   skipped; with ``confirm_by_counter`` (weak 8-bit XOR) a candidate is accepted when its counter
   continues the last accepted frame's by 1..``max_gap``, or — without such a frame, after a
   counter jump or a device restart — when another valid candidate within ``lock_window`` bytes
   continues *its* counter (two consistent frames make a lock) and no candidate in that window
   continues the old counter. A random frame passes the XOR one time in 256 but also has to hit
   a 32-bit counter, so random bytes give no frames;
3. a run of frames back to back with counters +1 is accepted in one step (the common case).

Statistics: ``checksum_failures`` counts frames whose sync was where the next frame was due but
whose checksum failed; ``resyncs`` each time the decoder had to skip bytes after having been in
step; ``counter_gaps`` each accepted frame whose counter did not continue by exactly one;
``invalid_flags`` frames whose status says the sample is not good.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from drivers.layout import (
    ACCEL_FIELDS,
    GYRO_FIELDS,
    FrameLayout,
    checksum_ok_rows,
    crc32_mpeg2_rows,
    get_layout,
    xor8,
)
from drivers.stats import CodecStats


def _unpacker(dtype: str) -> struct.Struct:
    """The ``struct`` twin of a field's numpy dtype (e.g. ``'>i2'`` -> ``'>h'``)."""
    dt = np.dtype(dtype)
    code = {("i", 1): "b", ("u", 1): "B", ("i", 2): "h", ("u", 2): "H", ("i", 4): "i",
            ("u", 4): "I", ("i", 8): "q", ("u", 8): "Q", ("f", 2): "e", ("f", 4): "f",
            ("f", 8): "d"}.get((dt.kind, dt.itemsize))
    if code is None:
        raise ValueError(f"frame field dtype {dtype!r}: use an integer or float type")
    order = "<" if dt.byteorder == "|" else dt.byteorder  # single bytes have no order
    return struct.Struct(order + code)


@dataclass(slots=True)
class ImuReading:
    """One decoded frame: counter, status, rate (rad/s) and specific force (m/s²), device axes.

    Treat as read-only (not frozen only because frozen construction is four times slower).
    """

    counter: int
    status: int
    gx: float
    gy: float
    gz: float
    ax: float
    ay: float
    az: float
    valid: bool


@dataclass(slots=True)
class ImuBlock:
    """Decoded frames as arrays: ``counter`` (m,) int64, ``status`` (m,) int64,
    ``gyro`` (m, 3) rad/s, ``accel`` (m, 3) m/s², ``valid`` (m,) bool — device axes."""

    counter: NDArray[np.int64]
    status: NDArray[np.int64]
    gyro: NDArray[np.float64]
    accel: NDArray[np.float64]
    valid: NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.counter.shape[0])

    def readings(self) -> list[ImuReading]:
        g = self.gyro.T.tolist()
        a = self.accel.T.tolist()
        return list(map(ImuReading, self.counter.tolist(), self.status.tolist(),
                        g[0], g[1], g[2], a[0], a[1], a[2], self.valid.tolist()))

    @staticmethod
    def empty() -> ImuBlock:
        return ImuBlock(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                        np.zeros((0, 3)), np.zeros(0, bool))


@dataclass(slots=True)
class _State:
    buf: bytearray = field(default_factory=bytearray)
    last: int | None = None  # counter of the last accepted frame
    in_step: bool = False  # the next frame is due at buffer offset 0


class FrameCodec:
    """Decoder/encoder for one ``FrameLayout`` (by preset name or object)."""

    def __init__(self, layout: FrameLayout | str = "dmars-19") -> None:
        self.layout = get_layout(layout) if isinstance(layout, str) else layout
        lay = self.layout
        self._dtype = lay.record_dtype()
        self._cols = np.arange(lay.length)
        self._sync = np.frombuffer(lay.sync, dtype=np.uint8)
        self._scales_g = np.array([lay.field(n).scale for n in GYRO_FIELDS])
        self._scales_a = np.array([lay.field(n).scale for n in ACCEL_FIELDS])
        # Per-field unpackers for the one-frame path: counter, status, gyro, accel (scaled).
        names = ("counter", "status", *GYRO_FIELDS, *ACCEL_FIELDS)
        self._fields = [(_unpacker(lay.field(n).dtype), lay.field(n).offset,
                         lay.field(n).scale if n in GYRO_FIELDS + ACCEL_FIELDS else 1)
                        for n in names]
        self._counter, self._counter_offset = self._fields[0][:2]
        self.stats = CodecStats()
        self._s = _State()

    # -- decoding -----------------------------------------------------------------------------

    def feed(self, data: bytes) -> list[ImuReading]:
        """Readings completed by ``data`` (any bytes; never raises)."""
        frame = self._append(data)
        if frame is not None:
            return [self._reading(frame)]
        return self._decode().readings()

    def feed_block(self, data: bytes) -> ImuBlock:
        """As ``feed`` but as arrays (for replay and throughput)."""
        frame = self._append(data)
        if frame is not None:
            return self._block(np.frombuffer(frame, dtype=self._dtype))
        return self._decode()

    def _append(self, data: bytes) -> bytes | None:
        """Buffer ``data``; when the buffer is then exactly the next frame of a stream in step
        (the common case at the device's own pace), take and return it.

        Decided in plain Python (the array path costs ~100 µs for one frame). Any check that
        fails leaves the buffer to the array path, which then decides the same.
        """
        s, lay = self._s, self.layout
        buf = s.buf
        buf += data
        self.stats.bytes += len(data)
        if not (len(buf) == lay.length and s.in_step and s.last is not None
                and lay.checksum == "xor8" and buf.startswith(lay.sync)):
            return None
        frame = bytes(buf)
        co = lay.checksum_offset
        if xor8(frame[:co]) != frame[co]:
            return None
        counter = self._counter.unpack_from(frame, self._counter_offset)[0]
        if (counter - s.last) % lay.counter_modulus != 1:
            return None
        self.stats.frames += 1
        s.last = counter
        buf.clear()
        return frame

    def _reading(self, frame: bytes) -> ImuReading:
        """One frame's reading without numpy (bit-identical to the array path: one multiply)."""
        v = [st.unpack_from(frame, off)[0] * scale for st, off, scale in self._fields]
        status = int(v[1])
        valid = (status & self.layout.valid_mask) == self.layout.valid_value
        if not valid:
            self.stats.invalid_flags += 1
        return ImuReading(int(v[0]), status, v[2], v[3], v[4], v[5], v[6], v[7], valid)

    def _decode(self) -> ImuBlock:
        """The general path: every candidate frame in the buffer, decided with numpy."""
        s = self._s
        lay = self.layout
        n = len(s.buf)
        length = lay.length
        last_start = n - length
        if last_start < 0:
            return ImuBlock.empty()
        arr = np.frombuffer(bytes(s.buf), dtype=np.uint8)
        mask = arr[: last_start + 1] == self._sync[0]
        for k in range(1, len(self._sync)):
            mask &= arr[k: last_start + 1 + k] == self._sync[k]
        cand = np.flatnonzero(mask)
        rows = arr[cand[:, None] + self._cols] if cand.size else np.zeros((0, length), np.uint8)
        ok = checksum_ok_rows(lay, rows)
        failed = cand[~ok]
        pos_v = cand[ok]
        recs = np.ascontiguousarray(rows[ok]).view(self._dtype).ravel()
        counters = recs["counter"].astype(np.int64)
        keep_from, chosen = self._walk(pos_v, counters, failed, n)
        if keep_from > 0:
            # bytes leaving the buffer outside accepted frames were dropped
            del s.buf[:keep_from]
        if not chosen:
            return ImuBlock.empty()
        sel = np.zeros(pos_v.shape[0], dtype=bool)
        for k, e in chosen:
            sel[k: e + 1] = True
        return self._block(recs[sel])

    def _walk(self, pos: NDArray[np.int64], cnt: NDArray[np.int64], failed: NDArray[np.int64],
              n: int) -> tuple[int, list[tuple[int, int]]]:
        """Choose frames among the checksum-valid candidates; return (bytes to discard, runs)."""
        lay = self.layout
        s = self._s
        st = self.stats
        length = lay.length
        mod = lay.counter_modulus
        m = pos.shape[0]
        if m > 1:
            chain = (pos[1:] == pos[:-1] + length) & ((cnt[1:] - cnt[:-1]) % mod == 1)
            breaks = np.flatnonzero(~chain)
        else:
            breaks = np.zeros(0, np.int64)
        pos_l = pos.tolist()
        cnt_l = cnt.tolist()
        chosen: list[tuple[int, int]] = []
        expect = 0  # where the next frame is due (valid when s.in_step)
        k = 0
        stop: int | None = None
        while k < m:
            p = pos_l[k]
            if p < expect:
                k = int(np.searchsorted(pos, expect))
                continue
            c = cnt_l[k]
            last = s.last
            accept = False
            continues = last is not None and 0 < (c - last) % mod <= lay.max_gap
            if continues or not lay.confirm_by_counter:
                accept = True
            else:
                complete = p + lay.lock_window + length <= n
                hi = int(np.searchsorted(pos, p + lay.lock_window, side="right"))
                if last is not None:
                    # a frame further on that continues the old counter wins over this one
                    d_last = (cnt[k + 1:hi] - last) % mod
                    if np.any((d_last > 0) & (d_last <= lay.max_gap)):
                        k += 1
                        continue
                lo = int(np.searchsorted(pos, p + length))
                d = (cnt[lo:hi] - c) % mod
                confirmed = bool(np.any((d > 0) & (d <= lay.max_gap)))
                if confirmed and (complete or last is None):
                    accept = True
                elif not complete:
                    stop = p  # cannot decide before more bytes arrive
                    break
            if not accept:
                k += 1
                continue
            if p != expect:
                self._lose_step(expect, failed)
            if s.last is not None and not s.in_step:
                st.resyncs += 1
            if s.last is not None and (c - s.last) % mod != 1:
                st.counter_gaps += 1
            bi = int(np.searchsorted(breaks, k))
            e = int(breaks[bi]) if bi < breaks.shape[0] else m - 1
            chosen.append((k, e))
            st.frames += e - k + 1
            s.last = cnt_l[e]
            s.in_step = True
            expect = pos_l[e] + length
            k = e + 1
        keep_from = stop if stop is not None else max(expect, n - length + 1)
        if keep_from > expect:
            self._lose_step(expect, failed)
        accepted_bytes = sum(pos_l[e] - pos_l[k] + length for k, e in chosen)
        st.dropped_bytes += keep_from - accepted_bytes
        return keep_from, chosen

    def _lose_step(self, expect: int, failed: NDArray[np.int64]) -> None:
        s = self._s
        if s.in_step and s.last is not None:
            i = int(np.searchsorted(failed, expect))
            if i < failed.shape[0] and failed[i] == expect:
                self.stats.checksum_failures += 1
        s.in_step = False

    def _block(self, recs: NDArray[np.void]) -> ImuBlock:
        lay = self.layout
        status = recs["status"].astype(np.int64)
        gyro = np.column_stack([recs[f].astype(np.float64) for f in GYRO_FIELDS]) * self._scales_g
        accel = np.column_stack([recs[f].astype(np.float64) for f in ACCEL_FIELDS])
        accel *= self._scales_a
        valid = (status & lay.valid_mask) == lay.valid_value
        self.stats.invalid_flags += int(valid.shape[0] - np.count_nonzero(valid))
        return ImuBlock(recs["counter"].astype(np.int64), status, gyro, accel, valid)

    def reset(self, forget_counter: bool = False) -> None:
        """Drop the buffer and the lock (after a reconnect); statistics stay. The last counter
        is kept unless ``forget_counter``, so frames lost meanwhile count as a counter gap."""
        last = None if forget_counter else self._s.last
        self._s = _State(last=last)

    # -- encoding -----------------------------------------------------------------------------

    def encode(self, counter: int, status: int, gyro: tuple[float, float, float] | NDArray,
               accel: tuple[float, float, float] | NDArray, temperature: float = 25.0) -> bytes:
        """One frame from SI values in device axes (rounded to the layout's counts)."""
        return self.encode_block(np.array([counter]), np.array([status]),
                                 np.asarray(gyro, float).reshape(1, 3),
                                 np.asarray(accel, float).reshape(1, 3), temperature)

    def encode_block(self, counter: NDArray, status: NDArray, gyro: NDArray, accel: NDArray,
                     temperature: float = 25.0) -> bytes:
        """Frames for arrays: ``counter``/``status`` (n,), ``gyro``/``accel`` (n, 3) SI."""
        lay = self.layout
        n = int(np.asarray(counter).shape[0])
        recs = np.zeros(n, dtype=self._dtype)
        recs["counter"] = np.asarray(counter, dtype=np.int64) % lay.counter_modulus
        recs["status"] = np.asarray(status, dtype=np.int64) & 0xFF
        values = dict(zip(GYRO_FIELDS, np.asarray(gyro, float).T, strict=True))
        values.update(zip(ACCEL_FIELDS, np.asarray(accel, float).T, strict=True))
        for f in lay.fields:
            if f.name in values:
                raw = values[f.name] / f.scale
            elif f.name == "temperature":
                raw = np.full(n, temperature / f.scale)
            else:
                continue
            dt = np.dtype(f.dtype)
            if dt.kind == "i":
                info = np.iinfo(dt)
                raw = np.clip(np.rint(raw), info.min, info.max)
            recs[f.name] = raw
        out = recs.view(np.uint8).reshape(n, lay.length).copy()
        out[:, : len(lay.sync)] = self._sync
        co = lay.checksum_offset
        if lay.checksum == "xor8":
            acc = out[:, 0].copy()
            for j in range(1, co):
                acc ^= out[:, j]
            out[:, co] = acc
        else:
            crc = crc32_mpeg2_rows(out[:, :co]).astype(">u4")
            out[:, co: co + 4] = crc.view(np.uint8).reshape(n, 4)
        return out.tobytes()
