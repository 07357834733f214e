"""The navigation state kept across restarts (DESIGN.md 4.2, "restored"), as plain data.

:class:`SavedState` is what the daemon writes to its state directory once a second and at stop
(``daemon.state_store`` does the file, atomically) and what a new pipeline takes as the prior
of its start: position, attitude, velocity, biases, odometer scale, covariance, the time, the
encoders' raw counters and whether the truck stood still. :meth:`SavedState.from_dict` checks
everything a foreign, truncated or corrupt file could get wrong and raises ``ValueError``
naming it; nothing here trusts the file.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

KIND = "aided-ins navigation state"
VERSION = 1


@dataclass(slots=True)
class SavedState:
    """One snapshot of the filter. Angles rad, SI units; ``t`` host monotonic s (the sample
    clock), ``utc`` the wall clock at the same moment (s since the epoch)."""

    t: float
    utc: float
    mode: str
    at_rest: bool
    latitude_rad: float
    longitude_rad: float
    height_m: float
    quaternion: tuple[float, float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    gyro_bias_rad_s: tuple[float, float, float]
    accel_bias_mps2: tuple[float, float, float]
    kvh_bias_rad_s: float
    odometer_scale: float
    yaw_rate_rad_s: float
    covariance: list[list[float]]
    left_ticks: int = -1
    right_ticks: int = -1
    tick_modulus: int = 0
    # What outages left of the heading that no aid sees (fusion.unseen_heading), kept out of
    # the covariance; absent from files written before it (read as none).
    unseen_heading_var_rad2: float = 0.0
    kind: str = field(default=KIND)
    version: int = field(default=VERSION)

    @property
    def states(self) -> int:
        return len(self.covariance)

    @property
    def speed_mps(self) -> float:
        return math.sqrt(sum(v * v for v in self.velocity_ned_mps))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, obj: object) -> SavedState:
        """Check and build; ``ValueError`` names what is wrong."""
        if not isinstance(obj, dict):
            raise ValueError("not a JSON object")
        if obj.get("kind") != KIND:
            raise ValueError(f"not an aided-ins navigation state (kind {obj.get('kind')!r})")
        if obj.get("version") != VERSION:
            raise ValueError(f"version {obj.get('version')!r}, this build reads {VERSION}")
        names = {f for f in cls.__dataclass_fields__}
        missing = sorted(names - set(obj) - {"unseen_heading_var_rad2"})
        if missing:
            raise ValueError(f"missing {', '.join(missing)}")
        unknown = sorted(set(obj) - names)
        if unknown:
            raise ValueError(f"unknown {', '.join(unknown)}")

        def num(key: str, value: object) -> float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{key} must be a number")
            if not math.isfinite(value):
                raise ValueError(f"{key} must be finite")
            return float(value)

        def vec(key: str, n: int) -> tuple[float, ...]:
            v = obj[key]
            if not isinstance(v, list) or len(v) != n:
                raise ValueError(f"{key} must be a list of {n} numbers")
            return tuple(num(key, x) for x in v)

        def integer(key: str) -> int:
            v = obj[key]
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"{key} must be an integer")
            return v

        mode = obj["mode"]
        if mode not in ("paper", "extended"):
            raise ValueError(f"mode {mode!r}")
        if not isinstance(obj["at_rest"], bool):
            raise ValueError("at_rest must be true or false")
        q = vec("quaternion", 4)
        if abs(math.sqrt(sum(x * x for x in q)) - 1.0) > 1e-6:
            raise ValueError("quaternion is not a unit quaternion")
        lat = num("latitude_rad", obj["latitude_rad"])
        lon = num("longitude_rad", obj["longitude_rad"])
        if abs(lat) > math.pi / 2 or abs(lon) > math.pi:
            raise ValueError("latitude or longitude out of range")
        scale = num("odometer_scale", obj["odometer_scale"])
        if abs(scale) > 0.5:
            raise ValueError("odometer_scale is not a few per cent")
        cov = obj["covariance"]
        n = 18 if mode == "extended" else 9
        if (not isinstance(cov, list) or len(cov) != n
                or not all(isinstance(r, list) and len(r) == n for r in cov)):
            raise ValueError(f"covariance must be {n} x {n} for the {mode} mode")
        P = np.array([[num("covariance", x) for x in row] for row in cov])
        if not np.allclose(P, P.T, rtol=1e-9, atol=1e-18) or np.any(np.diag(P) < 0.0):
            raise ValueError("covariance is not symmetric with a non-negative diagonal")
        try:
            np.linalg.cholesky(P + np.eye(n) * 1e-18)
        except np.linalg.LinAlgError:
            raise ValueError("covariance is not positive definite") from None
        ticks = (integer("left_ticks"), integer("right_ticks"), integer("tick_modulus"))
        if ticks[2] < 0 or (ticks[2] and not all(0 <= t < ticks[2] for t in ticks[:2])):
            raise ValueError("tick counters out of their modulus")
        unseen = num("unseen_heading_var_rad2", obj.get("unseen_heading_var_rad2", 0.0))
        if unseen < 0.0:
            raise ValueError("unseen_heading_var_rad2 must not be negative")
        v = vec("velocity_ned_mps", 3)
        if math.sqrt(sum(x * x for x in v)) > 100.0:
            raise ValueError("velocity beyond any truck's")
        return cls(
            t=num("t", obj["t"]), utc=num("utc", obj["utc"]), mode=mode,
            at_rest=obj["at_rest"], latitude_rad=lat, longitude_rad=lon,
            height_m=num("height_m", obj["height_m"]),
            quaternion=(q[0], q[1], q[2], q[3]), velocity_ned_mps=(v[0], v[1], v[2]),
            gyro_bias_rad_s=_three(vec("gyro_bias_rad_s", 3)),
            accel_bias_mps2=_three(vec("accel_bias_mps2", 3)),
            kvh_bias_rad_s=num("kvh_bias_rad_s", obj["kvh_bias_rad_s"]),
            odometer_scale=scale, yaw_rate_rad_s=num("yaw_rate_rad_s", obj["yaw_rate_rad_s"]),
            covariance=P.tolist(), left_ticks=ticks[0], right_ticks=ticks[1],
            tick_modulus=ticks[2], unseen_heading_var_rad2=unseen)


def _three(v: tuple[float, ...]) -> tuple[float, float, float]:
    return v[0], v[1], v[2]


@dataclass(slots=True)
class Prior:
    """A saved state to start from, as the daemon judged it: ``elapsed_s`` since it was
    written on the same clock as the samples (None: another boot, the time between unknown)."""

    state: SavedState
    elapsed_s: float | None
