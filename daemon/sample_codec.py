"""Byte form of the fusion inputs, so a recording can replay them bit for bit.

One record per sample, little endian, floats as IEEE float64 (exact):

- ``b"I"`` ImuSample: t, ax, ay, az, gx, gy, gz (7 × f64), status (i32), counter (i64)
- ``b"Y"`` YawGyroSample: t, rate_rad_s (2 × f64), valid (u8)
- ``b"T"`` WheelSample: t, left_rad_s, right_rad_s (3 × f64), valid (u8), left_ticks,
  right_ticks, tick_modulus (3 × i64); ``b"W"`` is the same without the tick counters (older
  recordings)
"""

from __future__ import annotations

import struct

from fusion.measurements import ImuSample, WheelSample, YawGyroSample

Sample = ImuSample | YawGyroSample | WheelSample

_IMU = struct.Struct("<c7diq")
_YAW = struct.Struct("<c2dB")
_WHEEL = struct.Struct("<c3dB")
_WHEEL_TICKS = struct.Struct("<c3dB3q")


def encode_sample(s: Sample) -> bytes:
    if isinstance(s, ImuSample):
        return _IMU.pack(b"I", s.t, s.ax, s.ay, s.az, s.gx, s.gy, s.gz, s.status, s.counter)
    if isinstance(s, YawGyroSample):
        return _YAW.pack(b"Y", s.t, s.rate_rad_s, s.valid)
    return _WHEEL_TICKS.pack(b"T", s.t, s.left_rad_s, s.right_rad_s, s.valid, s.left_ticks,
                             s.right_ticks, s.tick_modulus)


def decode_sample(data: bytes) -> Sample:
    kind = data[:1]
    if kind == b"I":
        _, t, ax, ay, az, gx, gy, gz, status, counter = _IMU.unpack(data)
        return ImuSample(t, ax, ay, az, gx, gy, gz, status, counter)
    if kind == b"Y":
        _, t, rate, valid = _YAW.unpack(data)
        return YawGyroSample(t, rate, bool(valid))
    if kind == b"W":
        _, t, left, right, valid = _WHEEL.unpack(data)
        return WheelSample(t, left, right, bool(valid))
    if kind == b"T":
        _, t, left, right, valid, lt, rt, mod = _WHEEL_TICKS.unpack(data)
        return WheelSample(t, left, right, bool(valid), lt, rt, mod)
    raise ValueError(f"unknown sample record kind {kind!r}")
