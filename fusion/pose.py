"""The published pose as a record with named fields (compiled: the floats are stored unboxed).

The output predictor writes one :class:`Pose` in place per IMU sample; :meth:`Pose.estimate`
freezes it into the public :class:`fusion.measurements.Estimate`, :meth:`Pose.row` gives the
``poses.csv`` row (``POSES_COLUMNS``, angles in degrees).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

from fusion.floats import finite
from fusion.measurements import Estimate, NavState

_DEG = math.pi / 180.0


class Pose:
    """Time (s), NED position about the origin (m), NED velocity (m/s), ZYX attitude (rad),
    their one-sigma standard deviations, the attitude quaternion (body FRD -> NED), the
    geodetic position (rad, m above the ellipsoid) and the body rate (FRD, rad/s) with its
    one sigma."""

    t: float
    north_m: float
    east_m: float
    down_m: float
    vn: float
    ve: float
    vd: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    std_north_m: float
    std_east_m: float
    std_down_m: float
    std_vn: float
    std_ve: float
    std_vd: float
    std_roll_rad: float
    std_pitch_rad: float
    std_yaw_rad: float
    qw: float
    qx: float
    qy: float
    qz: float
    latitude_rad: float
    longitude_rad: float
    height_m: float
    rate_x_rad_s: float
    rate_y_rad_s: float
    rate_z_rad_s: float
    std_rate_rad_s: float

    def __init__(self) -> None:
        self.t = self.north_m = self.east_m = self.down_m = 0.0
        self.vn = self.ve = self.vd = 0.0
        self.roll_rad = self.pitch_rad = self.yaw_rad = 0.0
        self.std_north_m = self.std_east_m = self.std_down_m = 0.0
        self.std_vn = self.std_ve = self.std_vd = 0.0
        self.std_roll_rad = self.std_pitch_rad = self.std_yaw_rad = 0.0
        self.qw, self.qx, self.qy, self.qz = 1.0, 0.0, 0.0, 0.0
        self.latitude_rad = self.longitude_rad = self.height_m = 0.0
        self.rate_x_rad_s = self.rate_y_rad_s = self.rate_z_rad_s = self.std_rate_rad_s = 0.0

    def is_finite(self) -> bool:
        # One check for all: a NaN or infinity anywhere makes the sum non-finite.
        return finite(
            self.t + self.north_m + self.east_m + self.down_m + self.vn + self.ve + self.vd
            + self.roll_rad + self.pitch_rad + self.yaw_rad + self.std_north_m + self.std_east_m
            + self.std_down_m + self.std_vn + self.std_ve + self.std_vd + self.std_roll_rad
            + self.std_pitch_rad + self.std_yaw_rad + self.qw + self.qx + self.qy + self.qz
            + self.latitude_rad + self.longitude_rad + self.height_m)

    def estimate(self, state: NavState) -> Estimate:
        return Estimate(self.t, self.north_m, self.east_m, self.down_m, self.latitude_rad,
                        self.longitude_rad, self.height_m, self.vn, self.ve, self.vd, self.qw,
                        self.qx, self.qy, self.qz, self.roll_rad, self.pitch_rad, self.yaw_rad,
                        self.std_north_m, self.std_east_m, self.std_down_m, self.std_vn,
                        self.std_ve, self.std_vd, self.std_roll_rad, self.std_pitch_rad,
                        self.std_yaw_rad, state, self.rate_x_rad_s, self.rate_y_rad_s,
                        self.rate_z_rad_s, self.std_rate_rad_s)

    def row(self) -> list[float]:
        """The ``poses.csv`` row (POSES_COLUMNS order, angles in degrees)."""
        return [self.t, self.north_m, self.east_m, self.down_m, self.vn, self.ve, self.vd,
                self.roll_rad / _DEG, self.pitch_rad / _DEG, self.yaw_rad / _DEG,
                self.std_north_m, self.std_east_m, self.std_down_m, self.std_vn, self.std_ve,
                self.std_vd, self.std_roll_rad / _DEG, self.std_pitch_rad / _DEG,
                self.std_yaw_rad / _DEG]


def estimate_row(e: Estimate) -> list[float]:
    """A streaming :class:`Estimate` as a ``poses.csv`` row (to compare the two paths)."""
    return [e.t, e.north_m, e.east_m, e.down_m, e.vn, e.ve, e.vd, e.roll_rad / _DEG,
            e.pitch_rad / _DEG, e.yaw_rad / _DEG, e.std_north_m, e.std_east_m, e.std_down_m,
            e.std_vn, e.std_ve, e.std_vd, e.std_roll_rad / _DEG, e.std_pitch_rad / _DEG,
            e.std_yaw_rad / _DEG]
