"""WGS-84 Earth model: gravity, Earth rate, radii of curvature, geodetic <-> local NED.

All angles in radians, heights in metres above the ellipsoid. Functions accept scalars or numpy
arrays (broadcasting), so the simulator and the metrics can call them on whole trajectories.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

A_M = 6378137.0  # semi-major axis
F = 1.0 / 298.257223563  # flattening
E2 = F * (2.0 - F)  # first eccentricity squared
B_M = A_M * (1.0 - F)  # semi-minor axis
GM_M3_S2 = 3.986004418e14
OMEGA_IE_RAD_S = 7.292115e-5  # Earth rotation rate (15.041 deg/h)
# Somigliana normal gravity at the equator and its latitude constant.
GAMMA_E_MPS2 = 9.7803253359
SOMIGLIANA_K = 0.00193185265241
_M = OMEGA_IE_RAD_S**2 * A_M**2 * B_M / GM_M3_S2

Num = TypeVar("Num", float, NDArray[np.float64])


def gravity_mps2(latitude_rad: Num, height_m: Num) -> Num:
    """Normal gravity magnitude (Somigliana with the second-order height correction)."""
    s2 = np.sin(latitude_rad) ** 2
    g0 = GAMMA_E_MPS2 * (1.0 + SOMIGLIANA_K * s2) / np.sqrt(1.0 - E2 * s2)
    h = height_m
    return g0 * (1.0 - 2.0 / A_M * (1.0 + F + _M - 2.0 * F * s2) * h + 3.0 * h * h / A_M**2)


def radii_m(latitude_rad: Num) -> tuple[Num, Num]:
    """Meridian (north-south) and prime-vertical (east-west) radii of curvature."""
    s2 = np.sin(latitude_rad) ** 2
    w = np.sqrt(1.0 - E2 * s2)
    r_meridian = A_M * (1.0 - E2) / w**3
    r_prime = A_M / w
    return r_meridian, r_prime


def earth_rate_ned(latitude_rad: float) -> NDArray[np.float64]:
    """Earth's rotation rate seen in the local NED frame, rad/s."""
    return np.array([OMEGA_IE_RAD_S * np.cos(latitude_rad), 0.0,
                     -OMEGA_IE_RAD_S * np.sin(latitude_rad)])


def transport_rate_ned(latitude_rad: float, height_m: float, vn: float, ve: float
                       ) -> NDArray[np.float64]:
    """Rotation rate of the NED frame over the ellipsoid caused by moving (rad/s)."""
    r_meridian, r_prime = radii_m(latitude_rad)
    return np.array([ve / (r_prime + height_m), -vn / (r_meridian + height_m),
                     -ve * np.tan(latitude_rad) / (r_prime + height_m)])


def geodetic_to_ecef(latitude_rad: Num, longitude_rad: Num, height_m: Num
                     ) -> NDArray[np.float64]:
    """ECEF position, shape (..., 3)."""
    _, r_prime = radii_m(latitude_rad)
    cl, sl = np.cos(latitude_rad), np.sin(latitude_rad)
    x = (r_prime + height_m) * cl * np.cos(longitude_rad)
    y = (r_prime + height_m) * cl * np.sin(longitude_rad)
    z = (r_prime * (1.0 - E2) + height_m) * sl
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef: NDArray[np.float64]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Latitude, longitude (rad) and height (m) from ECEF, by fixed-point iteration."""
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - E2))
    h = np.zeros_like(p)
    for _ in range(6):  # converges to well below a micrometre at ground level
        _, r_prime = radii_m(lat)
        h = p / np.cos(lat) - r_prime
        lat = np.arctan2(z, p * (1.0 - E2 * r_prime / (r_prime + h)))
    return lat, lon, h


def _ecef_to_ned_matrix(latitude_rad: float, longitude_rad: float) -> NDArray[np.float64]:
    sl, cl = np.sin(latitude_rad), np.cos(latitude_rad)
    so, co = np.sin(longitude_rad), np.cos(longitude_rad)
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])


def geodetic_to_ned(latitude_rad: Num, longitude_rad: Num, height_m: Num,
                    origin_lat_rad: float, origin_lon_rad: float, origin_height_m: float
                    ) -> NDArray[np.float64]:
    """Local NED coordinates (m, shape (..., 3)) about a geodetic origin (tangent plane)."""
    d = (geodetic_to_ecef(latitude_rad, longitude_rad, height_m)
         - geodetic_to_ecef(origin_lat_rad, origin_lon_rad, origin_height_m))
    return d @ _ecef_to_ned_matrix(origin_lat_rad, origin_lon_rad).T


def ned_to_geodetic(ned_m: NDArray[np.float64], origin_lat_rad: float, origin_lon_rad: float,
                    origin_height_m: float
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`geodetic_to_ned`."""
    ecef = (np.asarray(ned_m) @ _ecef_to_ned_matrix(origin_lat_rad, origin_lon_rad)
            + geodetic_to_ecef(origin_lat_rad, origin_lon_rad, origin_height_m))
    return ecef_to_geodetic(ecef)
