"""Strapdown mechanization in incremental form: quaternion attitude, NED velocity, geodesy.

Each step takes the angle and velocity increments of one IMU interval (``Δθ = ω·dt``,
``Δv = f·dt``, vehicle FRD) and advances the state on the rotating WGS-84 Earth: Earth rate and
transport rate rotate the NED frame, Coriolis acts on the velocity, Somigliana gravity (with
height) pulls down. Scalar float math, compiled with mypyc (one step is a few hundred float
operations; numpy's per-call overhead would dominate).

The state is the attitude quaternion ``q`` (body -> NED, w first), the velocity ``v`` (NED, m/s)
and latitude/longitude (rad) and ellipsoidal height (m).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

from fusion.earth import earth_rate, gravity, radii, transport_rate
from fusion.rotation import (
    Vec3,
    quat_euler,
    quat_mul,
    quat_normalized,
    quat_roll_pitch,
    quat_to_dcm,
    rotvec_quat,
    sculling_dv,
)


class Strapdown:
    """The mechanization. Mutable state is public floats so the filter can read it cheaply.

    After each :meth:`step`, ``fn, fe, fd`` hold the specific force of the last interval in NED
    (m/s², for the error model's ``A_n ×`` term).
    """

    __slots__ = ("fd", "fe", "fn", "g", "h", "lat", "lon", "qw", "qx", "qy", "qz", "rm", "rn",
                 "vd", "ve", "vn")

    def __init__(self, q: tuple[float, float, float, float], v: Vec3,
                 latitude_rad: float, longitude_rad: float, height_m: float) -> None:
        self.qw, self.qx, self.qy, self.qz = q
        self.vn, self.ve, self.vd = v
        self.lat, self.lon, self.h = latitude_rad, longitude_rad, height_m
        self.fn = self.fe = self.fd = 0.0
        sl = math.sin(latitude_rad)
        self.rm, self.rn = radii(sl)
        self.g = gravity(sl, height_m)

    def euler(self) -> Vec3:
        return quat_euler(self.qw, self.qx, self.qy, self.qz)

    def roll_pitch(self) -> tuple[float, float]:
        return quat_roll_pitch(self.qw, self.qx, self.qy, self.qz)

    def dcm(self) -> tuple[float, float, float, float, float, float, float, float, float]:
        return quat_to_dcm(self.qw, self.qx, self.qy, self.qz)

    def nav_rate(self) -> Vec3:
        """Rotation rate of NED w.r.t. inertial space, ω_ie + ω_en (rad/s, NED)."""
        sl, cl = math.sin(self.lat), math.cos(self.lat)
        wn, wd = earth_rate(sl, cl)
        en, ee, ed = transport_rate(self.vn, self.ve, sl, cl, self.rm + self.h, self.rn + self.h)
        return wn + en, ee, wd + ed

    def step(self, dt: float, dtx: float, dty: float, dtz: float,
             dvx: float, dvy: float, dvz: float) -> None:
        """Advance by one interval ``dt`` with body increments Δθ (rad) and Δv (m/s)."""
        qw, qx, qy, qz = self.qw, self.qx, self.qy, self.qz
        vn, ve, vd = self.vn, self.ve, self.vd
        lat, h = self.lat, self.h
        sl, cl = math.sin(lat), math.cos(lat)
        rnh = self.rn + h
        rmh = self.rm + h
        wie_n, wie_d = earth_rate(sl, cl)
        wen_n, wen_e, wen_d = transport_rate(vn, ve, sl, cl, rmh, rnh)
        bx, by, bz = sculling_dv(dtx, dty, dtz, dvx, dvy, dvz)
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
        rw, rx, ry, rz = quat_mul(qw, qx, qy, qz, pw, px, py, pz)
        nw, nx, ny, nz = rotvec_quat(-(wie_n + wen_n) * dt, -wen_e * dt, -(wie_d + wen_d) * dt)
        qw, qx, qy, qz = quat_mul(nw, nx, ny, nz, rw, rx, ry, rz)
        self.qw, self.qx, self.qy, self.qz = quat_normalized(qw, qx, qy, qz)
        # Position by the trapezoid of the velocities.
        mvn, mve, mvd = 0.5 * (vn + nvn), 0.5 * (ve + nve), 0.5 * (vd + nvd)
        self.lat = lat + mvn / rmh * dt
        self.lon += mve / (rnh * cl) * dt
        self.h = h - mvd * dt
        self.vn, self.ve, self.vd = nvn, nve, nvd
        if dt > 0.0:
            inv = 1.0 / dt
            self.fn, self.fe, self.fd = dfn * inv, dfe * inv, dfd * inv
        self._new_position()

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
        qw, qx, qy, qz = quat_mul(pw, px, py, pz, self.qw, self.qx, self.qy, self.qz)
        self.qw, self.qx, self.qy, self.qz = quat_normalized(qw, qx, qy, qz)
        self._new_position()

    def moved_to(self, latitude_rad: float, longitude_rad: float, height_m: float) -> None:
        """Put the position somewhere else (a ``set_pose``, a restored state)."""
        self.lat, self.lon, self.h = latitude_rad, longitude_rad, height_m
        self._new_position()

    def moved_by(self, north_m: float, east_m: float, down_m: float) -> None:
        """Move the position by a small offset in the local tangent plane."""
        self.moved_to(self.lat + north_m / (self.rm + self.h),
                      self.lon + east_m / ((self.rn + self.h) * math.cos(self.lat)),
                      self.h - down_m)

    def _new_position(self) -> None:
        sl = math.sin(self.lat)
        self.rm, self.rn = radii(sl)
        self.g = gravity(sl, self.h)
