"""Messages the daemon takes from other processes, parsed and validated without zenoh.

``set_pose`` (JSON ``{"lat_deg", "lon_deg", "height_m", "heading_deg"}``, each key optional, at
least one) sets the initial or a corrected pose. The fusion side (``daemon.navcore``) and replay
use these types; only ``daemon.zenoh_io`` receives them from the network.
"""

from __future__ import annotations

import json
import math
import threading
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


# A set_pose is under 100 bytes; anything much longer is not one and is not parsed.
MAX_SET_POSE_BYTES = 1024


@dataclass(slots=True)
class SetPoseCounters:
    """What arrived on ``set_pose``: the status shows these, a flood costs only them."""

    received: int = 0
    accepted: int = 0
    rejected: int = 0  # read and found invalid (or too long to be one)
    rate_limited: int = 0  # dropped unread: more than the budget per second
    last_error: str = ""

    def as_dict(self) -> dict[str, int | str]:
        return {"received": self.received, "accepted": self.accepted,
                "rejected": self.rejected, "rate_limited": self.rate_limited,
                "last_error": self.last_error}


class SetPoseInbox:
    """Admission of ``set_pose`` messages from the network: cheap, bounded, counted, quiet.

    A legitimate set_pose comes from a person or a fleet system, at most a few per second, so
    at most ``rate_hz`` (bursts of ``burst``) are parsed and the rest are counted and dropped
    unread: a flood costs a counter increment per message, never a JSON parse or a log line.
    Rejections are logged by :meth:`take_log`: the first at once, then one summary line per
    ``log_period_s`` with the count. Not thread-safe by itself except ``take_log``: ``offer``
    runs in the one zenoh callback thread of the subscriber.
    """

    def __init__(self, rate_hz: float = 10.0, burst: int = 10,
                 log_period_s: float = 10.0) -> None:
        self.counters = SetPoseCounters()
        self._rate = rate_hz
        self._burst = float(burst)
        self._tokens = float(burst)
        self._t_tokens = -math.inf
        self._log_period = log_period_s
        self._lock = threading.Lock()
        self._logged_t = -math.inf
        self._logged_dropped = 0  # rejected + rate_limited at the last log line

    def offer(self, payload: bytes, now: float) -> SetPose | None:
        c = self.counters
        c.received += 1
        self._tokens = min(self._burst, self._tokens + (now - self._t_tokens) * self._rate)
        self._t_tokens = now
        if self._tokens < 1.0:
            c.rate_limited += 1
            return None
        self._tokens -= 1.0
        if len(payload) > MAX_SET_POSE_BYTES:
            c.rejected += 1
            c.last_error = f"set_pose of {len(payload)} bytes (at most {MAX_SET_POSE_BYTES})"
            return None
        try:
            request = parse_set_pose(payload)
        except ValueError as exc:
            c.rejected += 1
            c.last_error = str(exc)
            return None
        c.accepted += 1
        return request

    def take_log(self, now: float) -> str | None:
        """A line to log about rejected messages, or None (at most one per period)."""
        with self._lock:
            c = self.counters
            dropped = c.rejected + c.rate_limited
            new = dropped - self._logged_dropped
            if new <= 0 or now - self._logged_t < self._log_period:
                return None
            first = self._logged_t == -math.inf
            self._logged_t = now
            self._logged_dropped = dropped
        if first:
            return (f"set_pose rejected: {c.last_error} (further rejections are counted in "
                    f"the status and summarised every {self._log_period:g} s)")
        return (f"set_pose: {new} more messages dropped since the last report "
                f"({c.rejected} rejected, {c.rate_limited} over the rate limit in all; "
                f"last: {c.last_error})")
