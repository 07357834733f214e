"""WGS-84 Earth model in scalar float math: gravity, Earth rate, transport rate, radii of
curvature, and tangent-plane NED coordinates about an origin.

The filter's one home of these (compiled with mypyc). Angles in radians, heights in metres
above the ellipsoid. The simulator keeps its own vectorised model (:mod:`fusion.sim_earth`):
the truth generator deliberately shares no code with the filter it checks.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math
from typing import Final

from fusion.rotation import Vec3

A_M: Final = 6378137.0  # semi-major axis
F: Final = 1.0 / 298.257223563  # flattening
E2: Final = F * (2.0 - F)  # first eccentricity squared
B_M: Final = A_M * (1.0 - F)  # semi-minor axis
GM_M3_S2: Final = 3.986004418e14
OMEGA_IE_RAD_S: Final = 7.292115e-5  # Earth rotation rate (15.041 deg/h)
# Somigliana normal gravity at the equator and its latitude constant.
GAMMA_E_MPS2: Final = 9.7803253359
SOMIGLIANA_K: Final = 0.00193185265241
# m = ω² a² b / GM of the height correction.
_M: Final = OMEGA_IE_RAD_S**2 * A_M**2 * B_M / GM_M3_S2


def gravity(sin_lat: float, height_m: float) -> float:
    """Normal gravity magnitude (Somigliana with the second-order height correction)."""
    s2 = sin_lat * sin_lat
    g0 = GAMMA_E_MPS2 * (1.0 + SOMIGLIANA_K * s2) / math.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A_M * (1.0 + F + _M - 2.0 * F * s2) * height_m
                 + 3.0 * height_m * height_m / (A_M * A_M))


def radii(sin_lat: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature (m)."""
    w2 = 1.0 - E2 * sin_lat * sin_lat
    w = math.sqrt(w2)
    return A_M * (1.0 - E2) / (w2 * w), A_M / w


def earth_rate(sin_lat: float, cos_lat: float) -> tuple[float, float]:
    """Earth's rotation seen in NED: its North and Down components (East is zero), rad/s."""
    return OMEGA_IE_RAD_S * cos_lat, -OMEGA_IE_RAD_S * sin_lat


def transport_rate(vn: float, ve: float, sin_lat: float, cos_lat: float, rm_h: float,
                   rn_h: float) -> Vec3:
    """Rotation of the NED frame over the ellipsoid caused by moving, ω_en (rad/s, NED);
    ``rm_h``, ``rn_h``: the radii of curvature plus the height."""
    return ve / rn_h, -vn / rm_h, -ve * sin_lat / (cos_lat * rn_h)


class LocalFrame:
    """Tangent-plane NED coordinates about a geodetic origin."""

    __slots__ = ("_r", "h0", "lat0", "lon0", "x0", "y0", "z0")

    def __init__(self, latitude_rad: float, longitude_rad: float, height_m: float) -> None:
        self.lat0, self.lon0, self.h0 = latitude_rad, longitude_rad, height_m
        self.x0, self.y0, self.z0 = self._ecef(latitude_rad, longitude_rad, height_m)
        sl, cl = math.sin(latitude_rad), math.cos(latitude_rad)
        so, co = math.sin(longitude_rad), math.cos(longitude_rad)
        self._r = (-sl * co, -sl * so, cl, -so, co, 0.0, -cl * co, -cl * so, -sl)

    @staticmethod
    def _ecef(lat: float, lon: float, h: float) -> Vec3:
        sl = math.sin(lat)
        cl = math.cos(lat)
        rn = A_M / math.sqrt(1.0 - E2 * sl * sl)
        return ((rn + h) * cl * math.cos(lon), (rn + h) * cl * math.sin(lon),
                (rn * (1.0 - E2) + h) * sl)

    def ned(self, lat: float, lon: float, h: float) -> Vec3:
        x, y, z = self._ecef(lat, lon, h)
        dx, dy, dz = x - self.x0, y - self.y0, z - self.z0
        r = self._r
        return (r[0] * dx + r[1] * dy + r[2] * dz, r[3] * dx + r[4] * dy + r[5] * dz,
                r[6] * dx + r[7] * dy + r[8] * dz)

    def geodetic(self, north: float, east: float, down: float) -> Vec3:
        """Inverse of :meth:`ned` (fixed-point iteration, well below a micrometre)."""
        r = self._r
        x = self.x0 + r[0] * north + r[3] * east + r[6] * down
        y = self.y0 + r[1] * north + r[4] * east + r[7] * down
        z = self.z0 + r[2] * north + r[5] * east + r[8] * down
        lon = math.atan2(y, x)
        p = math.hypot(x, y)
        lat = math.atan2(z, p * (1.0 - E2))
        h = 0.0
        for _ in range(5):
            sl = math.sin(lat)
            rn = A_M / math.sqrt(1.0 - E2 * sl * sl)
            h = p / math.cos(lat) - rn
            lat = math.atan2(z, p * (1.0 - E2 * rn / (rn + h)))
        return lat, lon, h
