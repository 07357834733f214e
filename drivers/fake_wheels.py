"""A fake rear-wheel encoder node behind a fake SLCAN (Lawicel) USB adapter.

``ticks`` has columns ``t, left_ticks, right_ticks``: cumulative (unwrapped, may be fractional)
encoder counts, e.g. the simulator's ``wheel_ticks``. Each sample becomes one frame of the DBC
message (counts floored and taken modulo 2^N, rolling counter +1, direction from the count's
change, valid bits set). Looping over the stream continues the counts.

As an SLCAN adapter on a pseudo-terminal it answers ``\\r`` to every command (``V``/``N`` also
get a version/serial number, as real adapters do), sends nothing until the channel is opened
(``O`` or ``L``) and stops at ``C``; frames go out as ``t1A08<16 hex digits>\\r``, which
python-can's own ``slcan`` interface reads. ``frames()`` gives (id, extended, payload) for an
in-process python-can bus (``virtual``). Sample faults: ``invalid_rate`` clears a valid bit,
``counter_jump_rate`` skips the rolling counter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from drivers.fake_base import Faults
from drivers.slcan import encode_line
from drivers.wheels_can import FRAME_WIRE_S, CanFrame, WheelCodec, WheelSignals

DIR_STANDSTILL, DIR_FORWARD, DIR_REVERSE = 0, 1, 2


class FakeWheels:
    def __init__(self, ticks: NDArray[np.float64], *, dbc: str | Path | None = None,
                 signals: WheelSignals | None = None, faults: Faults | None = None,
                 seed: int = 0, opened: bool = False) -> None:
        ticks = np.asarray(ticks, dtype=np.float64)
        if ticks.ndim != 2 or ticks.shape[1] != 3 or ticks.shape[0] == 0:
            raise ValueError("ticks must have shape (n, 3): t, left_ticks, right_ticks")
        self.codec = WheelCodec(dbc, signals)
        self.wire_s = FRAME_WIRE_S
        self._times = ticks[:, 0].copy()
        counts = np.floor(ticks[:, 1:3]).astype(np.int64)
        self._counts = counts
        per_pass = counts[-1] - counts[0]
        step = counts[-1] - counts[-2] if counts.shape[0] > 1 else np.zeros(2, np.int64)
        self._per_pass = per_pass + step  # count advance of one whole pass
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(seed)
        self.opened = opened
        self._cmd = b""
        self._counter_skip = 0
        self._prev: NDArray[np.int64] | None = None

    @property
    def times(self) -> NDArray[np.float64]:
        return self._times

    def frames(self, i0: int, i1: int) -> list[CanFrame]:
        """(arbitration id, extended, payload) of samples ``i0 .. i1-1``."""
        n = self._counts.shape[0]
        f = self.faults
        out = []
        for i in range(i0, i1):
            counts = self._counts[i % n] + (i // n) * self._per_pass
            prev = self._prev if self._prev is not None else counts
            d = counts - prev
            self._prev = counts
            dirs = [DIR_FORWARD if x > 0 else DIR_REVERSE if x < 0 else DIR_STANDSTILL
                    for x in d.tolist()]
            lv = rv = True
            if f.invalid_rate and self.rng.random() < f.invalid_rate:
                lv = False
            if f.counter_jump_rate and self.rng.random() < f.counter_jump_rate:
                self._counter_skip += 1 + int(self.rng.integers(1, 8))
            payload = self.codec.encode(i + self._counter_skip, int(counts[0]), int(counts[1]),
                                        lv, rv, dirs[0], dirs[1])
            out.append((self.codec.frame_id, self.codec.is_extended, payload))
        return out

    def chunk(self, i0: int, i1: int) -> bytes:
        """SLCAN text of samples ``i0 .. i1-1`` (nothing while the channel is closed)."""
        frames = self.frames(i0, i1)  # generated even when closed: the node keeps counting
        if not self.opened:
            return b""
        return b"".join(encode_line(*frame) for frame in frames)

    def command(self, data: bytes) -> bytes:
        """Replies to the host's SLCAN commands (each terminated by ``\\r``)."""
        self._cmd += data
        *cmds, self._cmd = self._cmd.split(b"\r")
        self._cmd = self._cmd[-64:]
        replies = []
        for cmd in cmds:
            c = cmd.strip(b"\n\0 ")
            if c[:1] in (b"O", b"L"):
                self.opened = True
            elif c[:1] == b"C":
                self.opened = False
            if c[:1] == b"V":
                replies.append(b"V1013\r")
            elif c[:1] == b"N":
                replies.append(b"NA123\r")
            elif c[:1] in (b"t", b"T", b"r", b"R"):
                replies.append(b"z\r" if c[:1] in (b"t", b"r") else b"Z\r")
            else:
                replies.append(b"\r")
        return b"".join(replies)
