"""Byte forms of the fusion inputs, so a recording can replay them bit for bit.

JSON (what recordings write; ``/samples/imu``, ``/samples/yaw_gyro``, ``/samples/wheels``): one
object per sample whose keys are the sample type's fields (:mod:`fusion.measurements`), with a
JSON Schema each (:data:`SAMPLE_SCHEMAS`), so Foxglove and any JSON tool show and plot them.
Floats are written with ``repr`` (the shortest text that reads back as the same float64), so
they round-trip exactly; a non-finite value, which JSON cannot hold, is the string ``"NaN"``,
``"Infinity"`` or ``"-Infinity"``.

Binary (recordings made before the JSON channels, one ``/samples`` channel): one record per
sample, little endian, floats as IEEE float64 (exact):

- ``b"I"`` ImuSample: t, ax, ay, az, gx, gy, gz (7 × f64), status (i32), counter (i64)
- ``b"Y"`` YawGyroSample: t, rate_rad_s (2 × f64), valid (u8)
- ``b"T"`` WheelSample: t, left_rad_s, right_rad_s (3 × f64), valid (u8), left_ticks,
  right_ticks, tick_modulus (3 × i64); ``b"W"`` is the same without the tick counters (older
  recordings)
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any

from fusion.measurements import ImuSample, WheelSample, YawGyroSample

Sample = ImuSample | YawGyroSample | WheelSample

# ---- JSON -----------------------------------------------------------------------------------
SAMPLE_TOPICS = {ImuSample: "/samples/imu", YawGyroSample: "/samples/yaw_gyro",
                 WheelSample: "/samples/wheels"}
_TYPES = {topic: kind for kind, topic in SAMPLE_TOPICS.items()}
_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def _real(description: str) -> dict[str, Any]:
    return {"description": description,
            "oneOf": [{"type": "number"}, {"enum": sorted(_NONFINITE)}]}


_T = _real("measurement time, s on the host monotonic clock (device time on the bench)")
SAMPLE_SCHEMAS: dict[str, dict[str, Any]] = {
    "/samples/imu": {
        "title": "aided_ins.ImuSample", "type": "object",
        "description": "One IMU sample as the fusion thread took it, vehicle FRD axes (mounting "
                       "applied).",
        "required": ["t", "ax", "ay", "az", "gx", "gy", "gz", "status", "counter"],
        "additionalProperties": False,
        "properties": {
            "t": _T,
            **{f"a{a}": _real(f"specific force along {a}, m/s²") for a in "xyz"},
            **{f"g{a}": _real(f"angular rate about {a}, rad/s") for a in "xyz"},
            "status": {"type": "integer", "description": "the device's status byte"},
            "counter": {"type": "integer", "description": "the device's sample counter, -1 "
                                                          "where it has none"}}},
    "/samples/yaw_gyro": {
        "title": "aided_ins.YawGyroSample", "type": "object",
        "description": "One yaw-gyro (KVH) sample about vehicle z (down).",
        "required": ["t", "rate_rad_s", "valid"], "additionalProperties": False,
        "properties": {
            "t": _T,
            "rate_rad_s": _real("yaw rate, rad/s, positive turning right"),
            "valid": {"type": "boolean", "description": "the device's built-in-test bit"}}},
    "/samples/wheels": {
        "title": "aided_ins.WheelSample", "type": "object",
        "description": "Rear-wheel angular speeds from the encoder ticks.",
        "required": ["t", "left_rad_s", "right_rad_s", "valid", "left_ticks", "right_ticks",
                     "tick_modulus"], "additionalProperties": False,
        "properties": {
            "t": _T,
            "left_rad_s": _real("rear left wheel, rad/s, positive rolling forward"),
            "right_rad_s": _real("rear right wheel, rad/s, positive rolling forward"),
            "valid": {"type": "boolean", "description": "false when a delta could not be formed"},
            "left_ticks": {"type": "integer", "description": "raw cumulative counter, -1: none"},
            "right_ticks": {"type": "integer", "description": "raw cumulative counter, -1: none"},
            "tick_modulus": {"type": "integer", "description": "the counters' modulus, 0: none"}}},
}


def _in(x: float | str) -> float:
    return _NONFINITE[x] if isinstance(x, str) else float(x)


_FLOAT_TEXT = float.__repr__  # what json.dumps writes for a float


def _num(x: float) -> str:
    """One float as :func:`json.dumps` writes it, a non-finite one as its string."""
    x = float(x)
    if x - x == 0.0:  # finite (inf - inf and NaN give NaN)
        return _FLOAT_TEXT(x)
    return '"NaN"' if x != x else ('"Infinity"' if x > 0.0 else '"-Infinity"')


def _bool(x: object) -> str:
    return "true" if x else "false"


def sample_json(s: Sample) -> tuple[str, bytes]:
    """(topic, JSON bytes) of one sample: the bytes ``json.dumps`` writes for the object of
    the sample's fields (compact separators), written out directly: every sample is
    recorded, and the dict and the encoder took as long as fusing it (when it was encoded in
    the fusion thread, a fifth of that thread's CPU on the bench)."""
    if isinstance(s, ImuSample):
        text = (f'{{"t":{_num(s.t)},"ax":{_num(s.ax)},"ay":{_num(s.ay)},"az":{_num(s.az)},'
                f'"gx":{_num(s.gx)},"gy":{_num(s.gy)},"gz":{_num(s.gz)},'
                f'"status":{int(s.status)},"counter":{int(s.counter)}}}')
    elif isinstance(s, YawGyroSample):
        text = f'{{"t":{_num(s.t)},"rate_rad_s":{_num(s.rate_rad_s)},"valid":{_bool(s.valid)}}}'
    else:
        text = (f'{{"t":{_num(s.t)},"left_rad_s":{_num(s.left_rad_s)},'
                f'"right_rad_s":{_num(s.right_rad_s)},"valid":{_bool(s.valid)},'
                f'"left_ticks":{int(s.left_ticks)},"right_ticks":{int(s.right_ticks)},'
                f'"tick_modulus":{int(s.tick_modulus)}}}')
    return SAMPLE_TOPICS[type(s)], text.encode()


def decode_sample_json(topic: str, data: bytes) -> Sample:
    kind = _TYPES.get(topic)
    if kind is None:
        raise ValueError(f"{topic!r} is not a sample channel")
    obj = json.loads(data)
    if kind is ImuSample:
        return ImuSample(_in(obj["t"]), _in(obj["ax"]), _in(obj["ay"]), _in(obj["az"]),
                         _in(obj["gx"]), _in(obj["gy"]), _in(obj["gz"]), int(obj["status"]),
                         int(obj["counter"]))
    if kind is YawGyroSample:
        return YawGyroSample(_in(obj["t"]), _in(obj["rate_rad_s"]), bool(obj["valid"]))
    return WheelSample(_in(obj["t"]), _in(obj["left_rad_s"]), _in(obj["right_rad_s"]),
                       bool(obj["valid"]), int(obj["left_ticks"]), int(obj["right_ticks"]),
                       int(obj["tick_modulus"]))


# ---- binary (older recordings) --------------------------------------------------------------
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
