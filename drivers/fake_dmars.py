"""A fake DMARS-I (or any ``drivers.layout`` preset): IMU samples in, device frames out.

``imu`` has the dataset's columns ``t, ax, ay, az, gx, gy, gz`` (m/s², rad/s) in vehicle axes;
``mounting`` rotates them into the device's axes (the inverse of what the reader applies). The
counter advances by one per sample from ``start_counter``. No command of the real DMARS-I is
publicly documented, so host bytes are read and ignored. Sample faults: ``invalid_rate`` clears
the status' "initialised" bit, ``counter_jump_rate`` makes the counter skip ahead.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drivers.dmars import FrameCodec
from drivers.fake_base import Faults
from drivers.layout import FrameLayout
from drivers.mounting import Mounting

STATUS_OK = 0xC0  # initialised, gyro enabled
STATUS_INITIALISED = 0x80


class FakeDmars:
    def __init__(self, imu: NDArray[np.float64], *, preset: str | FrameLayout = "dmars-19",
                 mounting: Mounting | None = None, start_counter: int = 0,
                 status: int = STATUS_OK, faults: Faults | None = None, seed: int = 0) -> None:
        imu = np.asarray(imu, dtype=np.float64)
        if imu.ndim != 2 or imu.shape[1] != 7 or imu.shape[0] == 0:
            raise ValueError("imu must have shape (n, 7): t, ax, ay, az, gx, gy, gz")
        self.codec = FrameCodec(preset)
        lay = self.codec.layout
        self.wire_s = lay.length * 10 / lay.baudrate  # a frame on the UART, 8N1
        m = mounting or Mounting()
        self._times = imu[:, 0].copy()
        self._accel = m.to_device(imu[:, 1:4])
        self._gyro = m.to_device(imu[:, 4:7])
        self.start_counter = start_counter
        self.status = status
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(seed)
        self._jump_total = 0
        self.commands = b""  # what the host sent (kept for tests, bounded)

    @property
    def times(self) -> NDArray[np.float64]:
        return self._times

    def chunk(self, i0: int, i1: int) -> bytes:
        """The frames of samples ``i0 .. i1-1`` (looping over the stream)."""
        if i1 <= i0:
            return b""
        idx = np.arange(i0, i1)
        rows = idx % self._times.shape[0]
        f = self.faults
        counter = self.start_counter + idx + self._jump_total
        if f.counter_jump_rate:
            jumps = np.cumsum(self.rng.random(idx.shape[0]) < f.counter_jump_rate) * f.counter_jump
            counter = counter + jumps
            self._jump_total += int(jumps[-1])
        status = np.full(idx.shape[0], self.status, dtype=np.int64)
        if f.invalid_rate:
            bad = self.rng.random(idx.shape[0]) < f.invalid_rate
            status[bad] &= ~STATUS_INITIALISED
        return self.codec.encode_block(counter, status, self._gyro[rows], self._accel[rows])

    def command(self, data: bytes) -> bytes:
        self.commands = (self.commands + data)[-256:]
        return b""
