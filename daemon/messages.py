"""Messages the daemon takes from other processes, parsed and validated without zenoh.

``set_pose`` (JSON ``{"lat_deg", "lon_deg", "height_m", "heading_deg"}``, each key optional, at
least one) sets the initial or a corrected pose. The fusion side (``daemon.navcore``) and replay
use these types; only ``daemon.zenoh_io`` receives them from the network.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass


@dataclass(slots=True, frozen=True)
class SetPose:
    """A requested initial or corrected pose; None leaves that part as it is."""

    latitude_deg: float | None = None
    longitude_deg: float | None = None
    height_m: float | None = None
    heading_deg: float | None = None


_SET_POSE_KEYS = {"lat_deg": (-90.0, 90.0), "lon_deg": (-180.0, 180.0),
                  "height_m": (-1000.0, 10000.0), "heading_deg": (-360.0, 360.0)}


def parse_set_pose(payload: bytes) -> SetPose:
    """Validate a ``set_pose`` message; raises ValueError naming the offending key."""
    try:
        obj = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"set_pose is not JSON: {exc}") from exc
    if not isinstance(obj, dict):
        raise ValueError("set_pose must be a JSON object")
    unknown = set(obj) - set(_SET_POSE_KEYS)
    if unknown:
        raise ValueError(f"set_pose: unknown keys {sorted(unknown)}")
    if not obj:
        raise ValueError("set_pose: give at least one of " + ", ".join(_SET_POSE_KEYS))
    values: dict[str, float] = {}
    for key, (lo, hi) in _SET_POSE_KEYS.items():
        if key not in obj:
            continue
        v = obj[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"set_pose.{key} must be a finite number")
        if not lo <= v <= hi:
            raise ValueError(f"set_pose.{key} must be within [{lo}, {hi}]")
        values[key] = float(v)
    return SetPose(values.get("lat_deg"), values.get("lon_deg"), values.get("height_m"),
                   values.get("heading_deg"))
