"""Strapdown mechanization in incremental form: quaternion attitude, NED velocity, geodesy.

Each step takes the angle and velocity increments of one IMU interval (``Δθ = ω·dt``,
``Δv = f·dt``, vehicle FRD) and advances the state on the rotating WGS-84 Earth: Earth rate and
transport rate rotate the NED frame, Coriolis acts on the velocity, Somigliana gravity (with
height) pulls down. The hot path is written with scalar float math (``math``), not numpy:
one step is a few hundred float operations and numpy's per-call overhead would dominate.

The state is the attitude quaternion ``q`` (body -> NED, w first), the velocity ``v`` (NED, m/s)
and latitude/longitude (rad) and ellipsoidal height (m). Local NED coordinates about an origin
come from :class:`LocalFrame`, a scalar tangent-plane conversion (the same formula as
``fusion.earth.geodetic_to_ned``) so that streaming and batch paths give the same bits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fusion import earth

_OMEGA = earth.OMEGA_IE_RAD_S
_A = earth.A_M
_E2 = earth.E2
_F = earth.F
_M = earth.OMEGA_IE_RAD_S**2 * earth.A_M**2 * earth.B_M / earth.GM_M3_S2
_GE = earth.GAMMA_E_MPS2
_K = earth.SOMIGLIANA_K


def gravity(sin_lat: float, height_m: float) -> float:
    """Somigliana normal gravity (scalar twin of :func:`fusion.earth.gravity_mps2`)."""
    s2 = sin_lat * sin_lat
    g0 = _GE * (1.0 + _K * s2) / math.sqrt(1.0 - _E2 * s2)
    return g0 * (1.0 - 2.0 / _A * (1.0 + _F + _M - 2.0 * _F * s2) * height_m
                 + 3.0 * height_m * height_m / (_A * _A))


def radii(sin_lat: float) -> tuple[float, float]:
    """Meridian and prime-vertical radii of curvature (m)."""
    w2 = 1.0 - _E2 * sin_lat * sin_lat
    w = math.sqrt(w2)
    return _A * (1.0 - _E2) / (w2 * w), _A / w


def quat_to_dcm(qw: float, qx: float, qy: float, qz: float
                ) -> tuple[float, float, float, float, float, float, float, float, float]:
    """C_b^n row by row (c00, c01, ..., c22) from a unit quaternion."""
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
            2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
            2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


def rotvec_quat(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Quaternion of a rotation vector; a series below 0.01 rad (exact to rounding there)."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-4:
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        k = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        a = math.sqrt(a2)
        c = math.cos(0.5 * a)
        k = math.sin(0.5 * a) / a
    return c, x * k, y * k, z * k


def quat_euler(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, ZYX) of a unit quaternion."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def euler_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion of ZYX Euler angles (rad)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


class LocalFrame:
    """Tangent-plane NED coordinates about a geodetic origin, in scalar float math."""

    __slots__ = ("_r", "h0", "lat0", "lon0", "x0", "y0", "z0")

    def __init__(self, latitude_rad: float, longitude_rad: float, height_m: float) -> None:
        self.lat0, self.lon0, self.h0 = latitude_rad, longitude_rad, height_m
        self.x0, self.y0, self.z0 = self._ecef(latitude_rad, longitude_rad, height_m)
        sl, cl = math.sin(latitude_rad), math.cos(latitude_rad)
        so, co = math.sin(longitude_rad), math.cos(longitude_rad)
        self._r = (-sl * co, -sl * so, cl, -so, co, 0.0, -cl * co, -cl * so, -sl)

    @staticmethod
    def _ecef(lat: float, lon: float, h: float) -> tuple[float, float, float]:
        sl = math.sin(lat)
        cl = math.cos(lat)
        rn = _A / math.sqrt(1.0 - _E2 * sl * sl)
        return ((rn + h) * cl * math.cos(lon), (rn + h) * cl * math.sin(lon),
                (rn * (1.0 - _E2) + h) * sl)

    def ned(self, lat: float, lon: float, h: float) -> tuple[float, float, float]:
        x, y, z = self._ecef(lat, lon, h)
        dx, dy, dz = x - self.x0, y - self.y0, z - self.z0
        r = self._r
        return (r[0] * dx + r[1] * dy + r[2] * dz, r[3] * dx + r[4] * dy + r[5] * dz,
                r[6] * dx + r[7] * dy + r[8] * dz)

    def geodetic(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """Inverse of :meth:`ned` (fixed-point iteration, well below a micrometre)."""
        r = self._r
        x = self.x0 + r[0] * north + r[3] * east + r[6] * down
        y = self.y0 + r[1] * north + r[4] * east + r[7] * down
        z = self.z0 + r[2] * north + r[5] * east + r[8] * down
        lon = math.atan2(y, x)
        p = math.hypot(x, y)
        lat = math.atan2(z, p * (1.0 - _E2))
        h = 0.0
        for _ in range(5):
            sl = math.sin(lat)
            rn = _A / math.sqrt(1.0 - _E2 * sl * sl)
            h = p / math.cos(lat) - rn
            lat = math.atan2(z, p * (1.0 - _E2 * rn / (rn + h)))
        return lat, lon, h


@dataclass(slots=True)
class NavSolution:
    """A snapshot of the strapdown state (for tests, tools and the output predictor)."""

    qw: float
    qx: float
    qy: float
    qz: float
    vn: float
    ve: float
    vd: float
    latitude_rad: float
    longitude_rad: float
    height_m: float


class Strapdown:
    """The mechanization. Mutable state is public floats so the pipeline can read it cheaply.

    After each :meth:`step`, ``fn, fe, fd`` hold the specific force of the last interval in NED
    (m/s², for the error model's ``A_n ×`` term).
    """

    __slots__ = ("fd", "fe", "fn", "g", "h", "lat", "lon", "qw", "qx", "qy", "qz", "rm", "rn",
                 "vd", "ve", "vn")

    def __init__(self, q: tuple[float, float, float, float], v: tuple[float, float, float],
                 latitude_rad: float, longitude_rad: float, height_m: float) -> None:
        self.qw, self.qx, self.qy, self.qz = q
        self.vn, self.ve, self.vd = v
        self.lat, self.lon, self.h = latitude_rad, longitude_rad, height_m
        self.fn = self.fe = self.fd = 0.0
        sl = math.sin(latitude_rad)
        self.rm, self.rn = radii(sl)
        self.g = gravity(sl, height_m)

    def snapshot(self) -> NavSolution:
        return NavSolution(self.qw, self.qx, self.qy, self.qz, self.vn, self.ve, self.vd,
                           self.lat, self.lon, self.h)

    def euler(self) -> tuple[float, float, float]:
        return quat_euler(self.qw, self.qx, self.qy, self.qz)

    def nav_rate(self) -> tuple[float, float, float]:
        """Rotation rate of NED w.r.t. inertial space, ω_ie + ω_en (rad/s, NED)."""
        sl, cl = math.sin(self.lat), math.cos(self.lat)
        rnh = self.rn + self.h
        return (_OMEGA * cl + self.ve / rnh, -self.vn / (self.rm + self.h),
                -_OMEGA * sl - self.ve * sl / (cl * rnh))

    def step(self, dt: float, dtx: float, dty: float, dtz: float,
             dvx: float, dvy: float, dvz: float) -> None:
        """Advance by one interval ``dt`` with body increments Δθ (rad) and Δv (m/s)."""
        qw, qx, qy, qz = self.qw, self.qx, self.qy, self.qz
        vn, ve, vd = self.vn, self.ve, self.vd
        lat, h = self.lat, self.h
        sl, cl = math.sin(lat), math.cos(lat)
        rm, rn = self.rm, self.rn
        rnh = rn + h
        rmh = rm + h
        # Earth rate and transport rate in NED.
        wie_n, wie_d = _OMEGA * cl, -_OMEGA * sl
        wen_n, wen_e, wen_d = ve / rnh, -vn / rmh, -ve * sl / (cl * rnh)
        # Specific-force increment with the rotation (sculling-free) correction ½ Δθ × Δv.
        bx = dvx + 0.5 * (dty * dvz - dtz * dvy)
        by = dvy + 0.5 * (dtz * dvx - dtx * dvz)
        bz = dvz + 0.5 * (dtx * dvy - dty * dvx)
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = quat_to_dcm(qw, qx, qy, qz)
        un = c00 * bx + c01 * by + c02 * bz
        ue = c10 * bx + c11 * by + c12 * bz
        ud = c20 * bx + c21 * by + c22 * bz
        # The NED frame turns by -ω_in dt over the interval: rotate the increment by half.
        hn, he, hd = 0.5 * (wie_n + wen_n) * dt, 0.5 * wen_e * dt, 0.5 * (wie_d + wen_d) * dt
        dfn = un - (he * ud - hd * ue)
        dfe = ue - (hd * un - hn * ud)
        dfd = ud - (hn * ue - he * un)
        # Coriolis (2 ω_ie + ω_en) × v and gravity.
        an, ad = 2.0 * wie_n + wen_n, 2.0 * wie_d + wen_d
        ae = wen_e
        cor_n = ae * vd - ad * ve
        cor_e = ad * vn - an * vd
        cor_d = an * ve - ae * vn
        nvn = vn + dfn - cor_n * dt
        nve = ve + dfe - cor_e * dt
        nvd = vd + dfd + (self.g - cor_d) * dt
        # Attitude: body rotation on the right, NED-frame rotation on the left.
        pw, px, py, pz = rotvec_quat(dtx, dty, dtz)
        rw = qw * pw - qx * px - qy * py - qz * pz
        rx = qw * px + qx * pw + qy * pz - qz * py
        ry = qw * py - qx * pz + qy * pw + qz * px
        rz = qw * pz + qx * py - qy * px + qz * pw
        nw, nx, ny, nz = rotvec_quat(-(wie_n + wen_n) * dt, -wen_e * dt, -(wie_d + wen_d) * dt)
        qw = nw * rw - nx * rx - ny * ry - nz * rz
        qx = nw * rx + nx * rw + ny * rz - nz * ry
        qy = nw * ry - nx * rz + ny * rw + nz * rx
        qz = nw * rz + nx * ry - ny * rx + nz * rw
        norm = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self.qw, self.qx, self.qy, self.qz = qw * norm, qx * norm, qy * norm, qz * norm
        # Position by the trapezoid of the velocities.
        mvn, mve, mvd = 0.5 * (vn + nvn), 0.5 * (ve + nve), 0.5 * (vd + nvd)
        self.lat = lat + mvn / rmh * dt
        self.lon += mve / (rnh * cl) * dt
        self.h = h - mvd * dt
        self.vn, self.ve, self.vd = nvn, nve, nvd
        if dt > 0.0:
            inv = 1.0 / dt
            self.fn, self.fe, self.fd = dfn * inv, dfe * inv, dfd * inv
        sl = math.sin(self.lat)
        self.rm, self.rn = radii(sl)
        self.g = gravity(sl, self.h)

    def correct(self, dn: float, de: float, dd: float, dvn: float, dve: float, dvd: float,
                phin: float, phie: float, phid: float) -> None:
        """Remove estimated errors (estimate minus truth): position (m NED), velocity, and the
        attitude error φ (NED rotation vector, C_est = (I - [φ×]) C_true)."""
        self.lat -= dn / (self.rm + self.h)
        self.lon -= de / ((self.rn + self.h) * math.cos(self.lat))
        self.h += dd
        self.vn -= dvn
        self.ve -= dve
        self.vd -= dvd
        pw, px, py, pz = rotvec_quat(phin, phie, phid)
        qw, qx, qy, qz = self.qw, self.qx, self.qy, self.qz
        qw, qx, qy, qz = (pw * qw - px * qx - py * qy - pz * qz,
                          pw * qx + px * qw + py * qz - pz * qy,
                          pw * qy - px * qz + py * qw + pz * qx,
                          pw * qz + px * qy - py * qx + pz * qw)
        norm = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        self.qw, self.qx, self.qy, self.qz = qw * norm, qx * norm, qy * norm, qz * norm
        sl = math.sin(self.lat)
        self.rm, self.rn = radii(sl)
        self.g = gravity(sl, self.h)
