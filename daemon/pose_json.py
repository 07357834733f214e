"""The published pose as JSON: the wire schema of ``<prefix>/pose``.

One UTF-8 JSON object per sample (encoding ``application/json``); its JSON Schema, with units
and descriptions, is ``daemon/data/pose.schema.json`` (package data, :func:`pose_schema`), and
the MCAP channel of the pose uses the same schema::

    {
      "version": 3,                       # of this format (see below for 1 and 2)
      "seq": 1234,                        # publication counter since the daemon started
      "t_mono": 5123.455,                 # s, host CLOCK_MONOTONIC at which the pose is valid
      "utc": "2026-12-13T19:23:22.123456Z",  # the same instant in UTC (ISO 8601)
      "state": "navigating",              # initializing | aligning | navigating | degraded | lost
      "ned_m": [north, east, down],       # position about the configured origin, m
      "lat_deg": 1.3483, "lon_deg": 103.6831,       # WGS-84 geodetic
      "height_m": -20.0,                  # m above the WGS-84 ellipsoid (not mean sea level)
      "vel_ned_mps": [vn, ve, vd],        # velocity, m/s, NED
      "rpy_deg": [roll, pitch, yaw],      # ZYX Euler body (FRD) -> NED; yaw 0..360 from north
      "quat_wxyz": [w, x, y, z],          # the same attitude as a unit quaternion
      "std": {                            # one-sigma standard deviations
        "ned_m": [sn, se, sd], "vel_ned_mps": [svn, sve, svd], "rpy_deg": [sr, sp, sy]
      },
      "frames": {"nav": "NED", "body": "FRD"},  # the axes of the numbers above
      "origin": {"lat_deg": .., "lon_deg": .., "height_m": ..},  # of ned_m (WGS-84, ellipsoidal)
      "start": "in motion at 15.0 m/s, heading from the saved state"  # how navigation started
    }

Version 2 had no ``start``; version 1 neither ``version``, ``frames`` nor ``origin``.

Only ``state`` says whether the pose may be used: ``lost`` means the IMU is gone and the
numbers are the last ones kept, not a navigation solution. Floats are written with the
precision of float64 (``repr``), so a replay can compare them exactly.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cache
from importlib import resources
from typing import Any

from fusion.measurements import Estimate, NavState

POSE_VERSION = 3
POSE_SCHEMA_NAME = "aided_ins.Pose"
# The keys each version added; a recording in an older version replays without them.
_ADDED_KEYS = {2: ("version", "frames", "origin"), 3: ("start",)}


@dataclass(frozen=True, slots=True)
class PoseFrame:
    """What every pose of one daemon shares: the origin of its NED position (WGS-84, degrees
    and m above the ellipsoid) and the version of the format written."""

    origin_lat_deg: float = 0.0
    origin_lon_deg: float = 0.0
    origin_height_m: float = 0.0
    version: int = POSE_VERSION


@cache
def pose_schema_text() -> str:
    """The pose's JSON Schema as shipped (``daemon/data/pose.schema.json``)."""
    return resources.files("daemon").joinpath("data/pose.schema.json").read_text("utf-8")


def pose_schema() -> dict[str, Any]:
    schema: dict[str, Any] = json.loads(pose_schema_text())
    return schema


def utc_iso(unix_s: float) -> str:
    return datetime.fromtimestamp(unix_s, UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def pose_dict(est: Estimate, seq: int, utc_offset_s: float,
              frame: PoseFrame | None = None, start: str = "") -> dict[str, Any]:
    """The pose object; ``utc_offset_s`` = UTC (unix s) minus monotonic s at publication;
    ``start``: how navigation started, in words (empty before it has)."""
    d = math.degrees
    f = frame or PoseFrame()
    obj: dict[str, Any] = {
        "version": f.version,
        "seq": seq,
        "t_mono": est.t,
        "utc": utc_iso(est.t + utc_offset_s),
        "state": str(est.state),
        "ned_m": [est.north_m, est.east_m, est.down_m],
        "lat_deg": d(est.latitude_rad),
        "lon_deg": d(est.longitude_rad),
        "height_m": est.height_m,
        "vel_ned_mps": [est.vn, est.ve, est.vd],
        "rpy_deg": [d(est.roll_rad), d(est.pitch_rad), d(est.yaw_rad) % 360.0],
        "quat_wxyz": [est.qw, est.qx, est.qy, est.qz],
        "std": {
            "ned_m": [est.std_north_m, est.std_east_m, est.std_down_m],
            "vel_ned_mps": [est.std_vn, est.std_ve, est.std_vd],
            "rpy_deg": [d(est.std_roll_rad), d(est.std_pitch_rad), d(est.std_yaw_rad)],
        },
        "frames": {"nav": "NED", "body": "FRD"},
        "origin": {"lat_deg": f.origin_lat_deg, "lon_deg": f.origin_lon_deg,
                   "height_m": f.origin_height_m},
        "start": start,
    }
    for version, keys in _ADDED_KEYS.items():
        if f.version < version:
            for key in keys:
                del obj[key]
    return obj


_FLOAT_TEXT = float.__repr__  # what json.dumps writes for a finite float


def _num(x: float) -> str:
    """One number as ``json.dumps(..., allow_nan=True)`` writes it (``NaN``, ``Infinity``)."""
    if x.__class__ is float and x - x == 0.0:  # finite (inf - inf and NaN give NaN)
        return _FLOAT_TEXT(x)
    return json.dumps(x, allow_nan=True)


def encode_pose(est: Estimate, seq: int, utc_offset_s: float,
                frame: PoseFrame | None = None, start: str = "") -> bytes:
    """The bytes of ``json.dumps(pose_dict(...))`` with compact separators. The current version
    is written out directly: it is published 50 times a second, and the dict and the encoder
    cost a fifth more (``tests/benchmarks/bench_pose_forms.py``: 34 against 28 µs)."""
    f = frame or PoseFrame()
    if f.version != POSE_VERSION:
        return json.dumps(pose_dict(est, seq, utc_offset_s, f, start), separators=(",", ":"),
                          allow_nan=True).encode()
    d, n = math.degrees, _num
    return (
        f'{{"version":{f.version},"seq":{seq},"t_mono":{n(est.t)},'
        f'"utc":"{utc_iso(est.t + utc_offset_s)}","state":{json.dumps(str(est.state))},'
        f'"ned_m":[{n(est.north_m)},{n(est.east_m)},{n(est.down_m)}],'
        f'"lat_deg":{n(d(est.latitude_rad))},"lon_deg":{n(d(est.longitude_rad))},'
        f'"height_m":{n(est.height_m)},"vel_ned_mps":[{n(est.vn)},{n(est.ve)},{n(est.vd)}],'
        f'"rpy_deg":[{n(d(est.roll_rad))},{n(d(est.pitch_rad))},{n(d(est.yaw_rad) % 360.0)}],'
        f'"quat_wxyz":[{n(est.qw)},{n(est.qx)},{n(est.qy)},{n(est.qz)}],'
        f'"std":{{"ned_m":[{n(est.std_north_m)},{n(est.std_east_m)},{n(est.std_down_m)}],'
        f'"vel_ned_mps":[{n(est.std_vn)},{n(est.std_ve)},{n(est.std_vd)}],'
        f'"rpy_deg":[{n(d(est.std_roll_rad))},{n(d(est.std_pitch_rad))},'
        f'{n(d(est.std_yaw_rad))}]}},'
        f'"frames":{{"nav":"NED","body":"FRD"}},'
        f'"origin":{{"lat_deg":{n(f.origin_lat_deg)},"lon_deg":{n(f.origin_lon_deg)},'
        f'"height_m":{n(f.origin_height_m)}}},"start":{json.dumps(start)}}}').encode()


def decode_pose(payload: bytes | str) -> dict[str, Any]:
    """Parse a pose payload and check its shape; raises ValueError on anything else."""
    obj = json.loads(payload)
    if not isinstance(obj, dict):
        raise ValueError("pose is not a JSON object")
    for key, n in (("ned_m", 3), ("vel_ned_mps", 3), ("rpy_deg", 3), ("quat_wxyz", 4)):
        value = obj.get(key)
        if not isinstance(value, list) or len(value) != n:
            raise ValueError(f"pose.{key} must be an array of {n} numbers")
    if obj.get("state") not in {s.value for s in NavState}:
        raise ValueError(f"pose.state {obj.get('state')!r} is not a navigation state")
    return obj


def estimate_from_pose(obj: dict[str, Any]) -> Estimate:
    """The Estimate a pose object was made from (UTC and seq dropped)."""
    r = math.radians
    std = obj["std"]
    return Estimate(
        t=obj["t_mono"],
        north_m=obj["ned_m"][0], east_m=obj["ned_m"][1], down_m=obj["ned_m"][2],
        latitude_rad=r(obj["lat_deg"]), longitude_rad=r(obj["lon_deg"]),
        height_m=obj["height_m"],
        vn=obj["vel_ned_mps"][0], ve=obj["vel_ned_mps"][1], vd=obj["vel_ned_mps"][2],
        qw=obj["quat_wxyz"][0], qx=obj["quat_wxyz"][1], qy=obj["quat_wxyz"][2],
        qz=obj["quat_wxyz"][3],
        roll_rad=r(obj["rpy_deg"][0]), pitch_rad=r(obj["rpy_deg"][1]),
        yaw_rad=r(obj["rpy_deg"][2]),
        std_north_m=std["ned_m"][0], std_east_m=std["ned_m"][1], std_down_m=std["ned_m"][2],
        std_vn=std["vel_ned_mps"][0], std_ve=std["vel_ned_mps"][1],
        std_vd=std["vel_ned_mps"][2],
        std_roll_rad=r(std["rpy_deg"][0]), std_pitch_rad=r(std["rpy_deg"][1]),
        std_yaw_rad=r(std["rpy_deg"][2]),
        state=NavState(obj["state"]),
    )
