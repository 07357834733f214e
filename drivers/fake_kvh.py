"""A fake KVH DSP-5000: yaw-rate samples in, ``dsp-ascii`` lines or ``dsp-binary`` words out.

``yaw`` has the dataset's columns ``t, rate`` (rad/s about vehicle z, positive turning right).
``mounting`` supplies the axis sign (the device reports ``yaw_axis_factor * rate``). Answers
the real device's one-letter commands: ``R`` rate, ``A`` incremental angle, ``P`` integrated
angle, ``Z`` zero the integrated angle; repeats, ``\\n``, ``\\0`` and anything else are
ignored. ``invalid_rate`` clears the built-in-test bit of samples at random; in
``dsp-binary`` ``counter_jump_rate`` skips the 2-bit sync counter.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drivers.fake_base import Faults
from drivers.kvh import ZERO_COMMAND, DspBinaryCodec, KvhMode, make_kvh_codec
from drivers.mounting import Mounting

_MODES = {m.value: m for m in KvhMode}


class FakeKvh:
    def __init__(self, yaw: NDArray[np.float64], *, preset: str = "dsp-ascii",
                 mode: KvhMode | str = KvhMode.RATE, mounting: Mounting | None = None,
                 faults: Faults | None = None, seed: int = 0) -> None:
        yaw = np.asarray(yaw, dtype=np.float64)
        if yaw.ndim != 2 or yaw.shape[1] != 2 or yaw.shape[0] == 0:
            raise ValueError("yaw must have shape (n, 2): t, rate")
        self.codec = make_kvh_codec(preset, mode)
        self.wire_s = self.codec.line_bytes * 10 / self.codec.baudrate  # one line, 8N1
        self.mode = KvhMode(mode)
        factor = (mounting or Mounting()).yaw_axis_factor
        self._times = yaw[:, 0].copy()
        self._rate = (yaw[:, 1] * factor).tolist()
        dt = np.diff(self._times)
        step = float(np.median(dt)) if dt.size else 1.0 / self.codec.rate_hz
        self._dt = np.append(dt, step).tolist()  # period after each sample (looping)
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(seed)
        self.angle_rad = 0.0
        self._counter_skip = 0

    @property
    def times(self) -> NDArray[np.float64]:
        return self._times

    def command(self, data: bytes) -> bytes:
        for ch in data.decode("latin-1"):
            if ch in _MODES:
                self.mode = _MODES[ch]
            elif ch == ZERO_COMMAND:
                self.angle_rad = 0.0
        return b""

    def chunk(self, i0: int, i1: int) -> bytes:
        n = len(self._rate)
        f = self.faults
        k = max(0, i1 - i0)
        invalid = (self.rng.random(k) < f.invalid_rate).tolist() if f.invalid_rate else [False] * k
        jumps = ((self.rng.random(k) < f.counter_jump_rate).tolist() if f.counter_jump_rate
                 else [False] * k)
        out = []
        binary = isinstance(self.codec, DspBinaryCodec)
        for j, i in enumerate(range(i0, i1)):
            row = i % n
            rate = self._rate[row]
            dt = self._dt[row]
            self.angle_rad += rate * dt
            if self.mode is KvhMode.RATE:
                value = rate
            elif self.mode is KvhMode.INCREMENT:
                value = rate * dt
            else:
                value = self.angle_rad
            if binary:
                self._counter_skip += int(jumps[j])
            out.append(self.codec.encode(value, not invalid[j], self.mode,
                                         counter=i + self._counter_skip))
        return b"".join(out)
