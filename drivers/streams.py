"""Sample streams for the fakes: the arrays they send, and a small synthetic drive.

The truck simulator's streams come from ``daemon.commands.fake`` (drivers never import the
simulator: DESIGN 1, drivers depend on ``fusion.measurements`` only).

Arrays follow ``fusion.dataset``: ``imu`` (n, 7) ``t, ax, ay, az, gx, gy, gz`` at 200 Hz,
``yaw`` (m, 2) ``t, rate`` at 100 Hz, ``ticks`` (m, 3) ``t, left_ticks, right_ticks``
cumulative at 100 Hz, all in vehicle FRD.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(slots=True)
class Streams:
    imu: FloatArray
    yaw: FloatArray
    ticks: FloatArray
    source: str  # "sim:<scenario>" or "synthetic"


def synthetic(duration_s: float = 60.0, seed: int = 0, *, wheel_radius_m: float = 0.36,
              rear_track_m: float = 1.6, ticks_per_rev: int = 2048) -> Streams:
    """Level ground: accelerate, drive a slow weave, brake; noise from ``seed``."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * 200) + 1) / 200.0
    speed = np.clip(t / 10.0, 0, 1) * 8.0 * np.clip((duration_s - t) / 10.0, 0, 1)
    accel_x = np.gradient(speed, t)
    yaw_rate = 0.15 * np.sin(2 * np.pi * t / 20.0) * (speed > 0.5)
    n = t.shape[0]
    imu = np.column_stack([
        t, accel_x, speed * yaw_rate, np.full(n, -9.78),
        np.zeros(n), np.zeros(n), yaw_rate,
    ])
    imu[:, 1:4] += rng.normal(0, 0.02, (n, 3))
    imu[:, 4:7] += rng.normal(0, 2e-4, (n, 3))
    sub = slice(None, None, 2)
    ty = t[sub]
    yaw = np.column_stack([ty, yaw_rate[sub] + rng.normal(0, 1e-4, ty.shape[0])])
    v_left = speed[sub] + yaw_rate[sub] * rear_track_m / 2  # left wheel outside a right turn
    v_right = speed[sub] - yaw_rate[sub] * rear_track_m / 2
    dt = np.diff(ty, prepend=ty[0])
    per_m = ticks_per_rev / (2 * np.pi * wheel_radius_m)
    ticks = np.column_stack([ty, np.cumsum(v_left * dt) * per_m, np.cumsum(v_right * dt) * per_m])
    return Streams(imu, yaw, ticks, "synthetic")


def resample(stream: FloatArray, rate_hz: float) -> FloatArray:
    """Linear interpolation of every column onto a ``rate_hz`` grid (e.g. KVH binary 1000 Hz)."""
    t = stream[:, 0]
    grid = np.arange(t[0], t[-1] + 1e-9, 1.0 / rate_hz)
    cols = [np.interp(grid, t, stream[:, j]) for j in range(1, stream.shape[1])]
    return np.column_stack([grid, *cols])
