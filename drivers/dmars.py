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
   counter jump or a device restart — when it starts a chain of ``lock_frames`` (3) valid
   candidates, each continuing the one before by 1..``lock_gap`` within ``lock_window`` bytes,
   and no candidate in that window continues the old counter. A random frame passes the XOR
   one time in 256 and must also hit a 32-bit counter; noise rich in sync bytes (0x7E) has
   "counters" like 0x7E7E7E7E that continue each other, which one confirming frame did not
   resist and a chain of three does;
3. a run of frames back to back with counters +1 is accepted in one step (the common case);
4. the last frame of a run — one that no frame continuing it follows back to back — is
   rejected when it is a straddle: a frame cut short whose tail holds the head of the next
   frame (sync byte, then that frame's counter), which passes the XOR one time in 256 with a
   continuing counter and wrong values (``_straddles``). The next frame, at the sync byte in
   its tail, is then read as usual. A frame cut by its checksum byte alone whose checksum was
   the sync value decodes whole (it is that frame) and costs the next one.

Decisions that need bytes not yet received wait for them (the buffer is kept from there).

Statistics: ``checksum_failures`` counts frames whose sync was where the next frame was due but
whose checksum failed, or that were straddles; ``resyncs`` each time the decoder had to skip
bytes after having been in step; ``counter_gaps`` each accepted frame whose counter did not
continue by exactly one; ``invalid_flags`` frames whose status says the sample is not good.
"""

from __future__ import annotations

import bisect
import functools
import struct
import sys
from collections.abc import Callable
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


def _frame_unpacker(layout: FrameLayout, names: tuple[str, ...]
                    ) -> tuple[struct.Struct, list[int]] | None:
    """One ``struct`` for a whole frame (pad bytes around the fields) and where each of
    ``names`` is in what it unpacks: one call per frame instead of one per field. None when
    the fields overlap or mix byte orders."""
    fmt: list[str] = []
    slot: dict[str, int] = {}
    order, end = "", 0
    for f in sorted(layout.fields, key=lambda f: f.offset):
        st = _unpacker(f.dtype)
        byteorder = st.format[0]  # '<', '>' or '=' (native, standard sizes)
        if byteorder == "=":
            byteorder = "<" if sys.byteorder == "little" else ">"
        if np.dtype(f.dtype).itemsize == 1:
            byteorder = ""  # single bytes have no order
        if f.offset < end or (byteorder and order and byteorder != order):
            return None
        order = byteorder or order
        fmt.append("x" * (f.offset - end))
        slot[f.name] = len(slot)
        fmt.append(st.format[1:])
        end = f.offset + st.size
    fmt.append("x" * (layout.length - end))
    return struct.Struct((order or "<") + "".join(fmt)), [slot[n] for n in names]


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
        self._scales = [(n, lay.field(n).scale) for n in GYRO_FIELDS + ACCEL_FIELDS]
        self._no_records = np.zeros(0, dtype=self._dtype)
        # Per-field unpackers for the one-frame path: counter, status, gyro, accel (scaled).
        names = ("counter", "status", *GYRO_FIELDS, *ACCEL_FIELDS)
        self._fields = [(_unpacker(lay.field(n).dtype), lay.field(n).offset,
                         lay.field(n).scale if n in GYRO_FIELDS + ACCEL_FIELDS else 1)
                        for n in names]
        self._counter, self._counter_offset = self._fields[0][:2]
        whole = _frame_unpacker(lay, names)
        # (the frame's struct, [(where each of names is in what it unpacks, its scale)])
        self._whole = None if whole is None else (
            whole[0], [(i, f[2]) for i, f in zip(whole[1], self._fields, strict=True)])
        # a sync byte at 1 .. _inner_end - 1 may start a frame whose counter starts in this one
        self._inner_end = lay.length - self._counter_offset
        self.stats = CodecStats()
        self._s = _State()

    # -- decoding -----------------------------------------------------------------------------

    def feed(self, data: bytes) -> list[ImuReading]:
        """Readings completed by ``data`` (any bytes; never raises)."""
        frame = self._append(data)
        if frame is not None:
            return [self._reading(frame)]
        return self._readings(self._decode())

    def feed_block(self, data: bytes) -> ImuBlock:
        """As ``feed`` but as arrays (for replay and throughput)."""
        frame = self._append(data)
        if frame is not None:
            return self._block(np.frombuffer(frame, dtype=self._dtype))
        return self._block(self._decode())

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
        if (frame.find(lay.sync, 1, self._inner_end) >= 0
                and self._straddles(frame, counter, s.last, None, False) is not False):
            return None  # the array path decides, with the bytes after the frame if need be
        self.stats.frames += 1
        s.last = counter
        buf.clear()
        return frame

    def _reading(self, frame: bytes) -> ImuReading:
        """One frame's reading without numpy (bit-identical to the array path: one multiply)."""
        if self._whole is not None:
            whole, at = self._whole
            raw = whole.unpack(frame)
            v = [raw[i] * scale for i, scale in at]
        else:
            v = [st.unpack_from(frame, off)[0] * scale for st, off, scale in self._fields]
        status = int(v[1])
        valid = (status & self.layout.valid_mask) == self.layout.valid_value
        if not valid:
            self.stats.invalid_flags += 1
        return ImuReading(int(v[0]), status, v[2], v[3], v[4], v[5], v[6], v[7], valid)

    def _straddles(self, frame: bytes, counter: int, last: int | None,
                   follow: Callable[[int], int | None] | None, followed_known: bool
                   ) -> bool | None:
        """Whether ``frame`` (counter ``counter``, the last accepted before it ``last``) is a
        truncated frame with the head of the next one in its tail; None when the bytes that
        settle it have not arrived. Asked only of a frame that no frame continuing it follows
        back to back (``followed_known``: the place of such a frame has arrived; a frame so
        followed is genuine).

        A frame cut short and followed by the next passes the 8-bit XOR one time in 256 as a
        straddle of the two: with the first one's counter (cut after it) or a mix of both (cut
        inside it) — a continuing counter, and wrong values. Its tail then holds a sync byte
        and the next frame's counter: all of it (cut at byte 14 or before), continuing the
        straddle's own counter or ``last`` (the mixed case); or only its first bytes (cut at
        15-17), those of ``counter + 1``. A genuine frame ends like that by chance (a sync value
        as its last data byte, a checksum equal to the counter's top byte): there the frame that
        starts in the tail settles it (``follow(offset)``: its counter if valid, -1 if not,
        None before its bytes arrive) — a straddle when it is valid and continues the counter.
        """
        lay = self.layout
        sync, co, end = lay.sync, self._counter_offset, self._inner_end
        i = frame.find(sync, 1, end)
        if i < 0 or not lay.confirm_by_counter:
            return False  # (a strong checksum passes no straddle)
        mod, gap, unpack = lay.counter_modulus, lay.max_gap, self._counter
        size = unpack.size
        verdict: bool | None = False
        while i >= 0 and verdict is not True:
            tail = frame[i + co:i + co + size]
            if len(tail) == size:
                x = unpack.unpack(tail)[0]
                if 0 < (x - counter) % mod <= gap or (
                        last is not None and 0 < (x - last) % mod <= gap):
                    verdict = True
            elif tail == unpack.pack((counter + 1) % mod)[:len(tail)]:
                inner = None if follow is None else follow(i)
                if inner is None:
                    verdict = None
                elif inner >= 0 and 0 < (inner - counter) % mod <= gap:
                    verdict = True
            i = frame.find(sync, i + 1, end)
        if verdict and not followed_known:
            return None  # it may yet be followed, which would make it genuine
        return verdict

    def _decode(self) -> NDArray[np.void]:
        """The general path: every candidate frame in the buffer, decided with numpy; the
        records of the frames accepted."""
        s = self._s
        lay = self.layout
        n = len(s.buf)
        length = lay.length
        last_start = n - length
        if last_start < 0:
            return self._no_records
        raw = bytes(s.buf)
        arr = np.frombuffer(raw, dtype=np.uint8)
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
        keep_from, chosen = self._walk(pos_v, counters, failed, n, raw)
        if keep_from > 0:
            # bytes leaving the buffer outside accepted frames were dropped
            del s.buf[:keep_from]
        if not chosen:
            return self._no_records
        if len(chosen) == 1 and chosen[0] == (0, pos_v.shape[0] - 1):
            return recs  # all of them (a clean stream)
        sel = np.zeros(pos_v.shape[0], dtype=bool)
        for k, e in chosen:
            sel[k: e + 1] = True
        return recs[sel]

    def _walk(self, pos: NDArray[np.int64], cnt: NDArray[np.int64], failed: NDArray[np.int64],
              n: int, raw: bytes) -> tuple[int, list[tuple[int, int]]]:
        """Choose frames among the checksum-valid candidates; return (bytes to discard, runs)."""
        lay = self.layout
        s = self._s
        st = self.stats
        length = lay.length
        mod = lay.counter_modulus
        window = lay.lock_window
        m = pos.shape[0]
        if m > 1:
            chain = (pos[1:] == pos[:-1] + length) & ((cnt[1:] - cnt[:-1]) % mod == 1)
            breaks = np.flatnonzero(~chain)
        else:
            breaks = np.zeros(0, np.int64)
        pos_l = pos.tolist()
        cnt_l = cnt.tolist()

        def follow(p: int, i: int) -> int | None:
            """The counter of a valid frame at ``p + i``, -1 for none, None: not here yet."""
            q = p + i
            if q + length > n:
                return None
            j = bisect.bisect_left(pos_l, q)
            return cnt_l[j] if j < m and pos_l[j] == q else -1

        chosen: list[tuple[int, int]] = []
        straddles: set[int] = set()
        expect = 0  # where the next frame is due (valid when s.in_step)
        k = 0
        stop: int | None = None
        while k < m:
            p = pos_l[k]
            if p < expect:
                k = bisect.bisect_left(pos_l, expect)
                continue
            c = cnt_l[k]
            last = s.last
            accept = False
            if k in straddles:
                if s.in_step and p == expect:
                    st.checksum_failures += 1
            elif ((last is not None and 0 < (c - last) % mod <= lay.max_gap)
                  or not lay.confirm_by_counter):
                accept = True
            else:
                # without a continuing counter (first lock, after a jump or a restart) a frame
                # needs lock_frames - 1 more, each continuing the one before within the lock
                # window; and, if there was a lock, no frame in the window continuing the old
                # counter. Found is final; not found only once the bytes it could use are here.
                if last is not None:
                    hi = bisect.bisect_right(pos_l, p + window)
                    if any(0 < (cnt_l[j] - last) % mod <= lay.max_gap for j in range(k + 1, hi)):
                        k += 1
                        continue
                if self._locks(k, pos_l, cnt_l, lay.lock_frames - 1) and (
                        last is None or p + window + length <= n):
                    accept = True
                elif p + (lay.lock_frames - 1) * window + length > n:
                    stop = p  # cannot decide before more bytes arrive
                    break
            if not accept:
                k += 1
                continue
            bi = int(np.searchsorted(breaks, k))
            e = int(breaks[bi]) if bi < breaks.shape[0] else m - 1
            # the run's last frame is followed by none that continues it: is it a straddle?
            pe = pos_l[e]
            verdict = self._straddles(raw[pe:pe + length], cnt_l[e],
                                      cnt_l[e - 1] if e > k else last,
                                      functools.partial(follow, pe), pe + 2 * length <= n)
            if verdict is None and e == k:
                stop = pe  # settled by bytes still to come
                break
            if verdict is not False:
                if verdict:
                    straddles.add(e)  # skipped when the walk comes to it
                else:
                    stop = pe
                if e == k:
                    continue
                e -= 1
            if p != expect:
                self._lose_step(expect, failed)
            if s.last is not None and not s.in_step:
                st.resyncs += 1
            if s.last is not None and (c - s.last) % mod != 1:
                st.counter_gaps += 1
            chosen.append((k, e))
            st.frames += e - k + 1
            s.last = cnt_l[e]
            s.in_step = True
            expect = pos_l[e] + length
            k = e + 1
            if stop is not None:
                break
        keep_from = stop if stop is not None else max(expect, n - length + 1)
        if keep_from > expect:
            self._lose_step(expect, failed)
        accepted_bytes = sum(pos_l[e] - pos_l[k] + length for k, e in chosen)
        st.dropped_bytes += keep_from - accepted_bytes
        return keep_from, chosen

    def _locks(self, k: int, pos_l: list[int], cnt_l: list[int], more: int) -> bool:
        """Whether ``more`` candidates follow candidate ``k``, each after the one before
        (not overlapping it, within ``lock_window`` bytes) with a counter continuing its by
        1..``lock_gap``."""
        if more == 0:
            return True
        lay = self.layout
        p, c, mod = pos_l[k], cnt_l[k], lay.counter_modulus
        lo = bisect.bisect_left(pos_l, p + lay.length)
        hi = bisect.bisect_right(pos_l, p + lay.lock_window)
        return any(0 < (cnt_l[j] - c) % mod <= lay.lock_gap
                   and self._locks(j, pos_l, cnt_l, more - 1) for j in range(lo, hi))

    def _lose_step(self, expect: int, failed: NDArray[np.int64]) -> None:
        s = self._s
        if s.in_step and s.last is not None:
            i = int(np.searchsorted(failed, expect))
            if i < failed.shape[0] and failed[i] == expect:
                self.stats.checksum_failures += 1
        s.in_step = False

    def _readings(self, recs: NDArray[np.void]) -> list[ImuReading]:
        """``_block(recs).readings()`` without the blocks (the same multiplies, so the same
        bits)."""
        if not recs.shape[0]:
            return []
        lay = self.layout
        status = recs["status"]
        valid = (status & lay.valid_mask) == lay.valid_value
        self.stats.invalid_flags += int(valid.shape[0] - np.count_nonzero(valid))
        values = [(recs[f].astype(np.float64) * scale).tolist() for f, scale in self._scales]
        return list(map(ImuReading, recs["counter"].tolist(), status.tolist(), *values,
                        valid.tolist()))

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
