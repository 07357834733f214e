"""The simulator's WGS-84 model, vectorised over whole trajectories (numpy arrays).

Kept apart from the filter's scalar model (:mod:`fusion.earth`) on purpose: the truth
generator shares no code with the filter it checks, so a slip in one shows against the other.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from fusion.earth import A_M, B_M, E2, GAMMA_E_MPS2, GM_M3_S2, OMEGA_IE_RAD_S, SOMIGLIANA_K, F

Num = TypeVar("Num", float, NDArray[np.float64])

_M = OMEGA_IE_RAD_S**2 * A_M**2 * B_M / GM_M3_S2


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
    return A_M * (1.0 - E2) / w**3, A_M / w


def geodetic_to_ecef(latitude_rad: Num, longitude_rad: Num, height_m: Num
                     ) -> NDArray[np.float64]:
    """ECEF position, shape (..., 3)."""
    _, r_prime = radii_m(latitude_rad)
    cl, sl = np.cos(latitude_rad), np.sin(latitude_rad)
    x = (r_prime + height_m) * cl * np.cos(longitude_rad)
    y = (r_prime + height_m) * cl * np.sin(longitude_rad)
    z = (r_prime * (1.0 - E2) + height_m) * sl
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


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


def _ned_to_ecef_offsets(ned_m: NDArray[np.float64], lat: float, lon: float
                         ) -> NDArray[np.float64]:
    return np.asarray(ned_m) @ _ecef_to_ned_matrix(lat, lon)


def ned_to_ned(ned_m: NDArray[np.float64], lat0: float, lon0: float, h0: float, i: int
               ) -> tuple[NDArray[np.float64], tuple[float, float, float]]:
    """Tangent-plane NED rows about (lat0, lon0, h0) re-expressed about the geodetic point of
    row ``i``; and that point (lat, lon rad; h m)."""
    ecef = geodetic_to_ecef(lat0, lon0, h0) + _ned_to_ecef_offsets(ned_m, lat0, lon0)
    x, y, z = ecef[i]
    lon = float(np.arctan2(y, x))
    p = float(np.hypot(x, y))
    lat = float(np.arctan2(z, p * (1.0 - E2)))
    h = 0.0
    for _ in range(6):
        _, rn = radii_m(lat)
        h = p / np.cos(lat) - float(rn)
        lat = float(np.arctan2(z, p * (1.0 - E2 * float(rn) / (float(rn) + h))))
    ned = (ecef - geodetic_to_ecef(lat, lon, h)) @ _ecef_to_ned_matrix(lat, lon).T
    return ned, (lat, lon, h)
