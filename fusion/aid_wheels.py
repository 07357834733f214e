"""Aiding by the rear wheels and the vehicle constraint (paper eqs. 20-26, 29).

Every wheel sample gives the velocity of the IMU in the body frame: ``v_x, v_y`` from the
rear-wheel kinematics (eqs. 20-23, :mod:`fusion.odometry`) and ``v_z = 0`` from the "virtual
sensor" of a vehicle that does not leave the road (eq. 24, white noise of variance σ_z²). The
observation is the INS velocity minus the aiding velocity (eq. 26); it is formed in the body
frame, ``z = Cᵀ v_INS - v_aid``, which is the paper's NED form (``v_INS - C v_aid``, eq. 25)
rotated by ``Cᵀ`` — the same update, since R rotates with it — and lets the two aids be tested
apart: the ``wheels`` source is the x and y rows (averaged over the samples of one update
window), the ``nhc`` source the z row (at the update time, so it works without wheels too, and
then takes the y row, the sideways constraint, as well). H maps δV through ``Cᵀ`` (eq. 29 in
the body frame).

The extended mode observes more of the error state through the same velocity: the attitude
error turns the INS velocity (``-Cᵀ [v×] φ``), the odometer scale factor scales the wheel speed
(``-V δs``), and the lever arm from the road contact to the IMU takes the body rates.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import numpy as np

from fusion.dataset import VehicleGeometry
from fusion.ekf import A0, SC, V0, FilterParams
from fusion.odometry import axle_speed, imu_velocity, planar_velocity
from fusion.rotation import Dcm, Vec3

FloatArray = np.ndarray


def lever_m(geo: VehicleGeometry) -> Vec3:
    """The IMU relative to the point that moves only along body x: the road contact under the
    rear-axle centre, one wheel radius below it."""
    return geo.imu_forward_m, geo.imu_right_m, geo.imu_down_m - geo.wheel_radius_m


def body_velocity(left_rad_s: float, right_rad_s: float, geo: VehicleGeometry, extended: bool,
                  scale_error: float, wb: Vec3) -> Vec3:
    """The IMU's velocity in the body frame from one wheel sample (eqs. 20-24)."""
    r = geo.wheel_radius_m
    if extended:
        speed = axle_speed(left_rad_s, right_rad_s, r)
        wx, wy, wz = wb
        fx, fy, fz = lever_m(geo)
        return imu_velocity(speed * (1.0 + scale_error), wx, wy, wz, fx, fy, fz)
    vx, vy = planar_velocity(left_rad_s, right_rad_s, r, geo.rear_track_m, geo.imu_forward_m,
                             geo.imu_right_m)  # eqs. 20-23
    return vx, vy, 0.0  # eq. 24: the virtual sensor says no motion along body z


def _rows(c: Dcm, vn: float, ve: float, vd: float, axes: tuple[int, ...], states: int,
          extended: bool) -> FloatArray:
    """H rows of the body-frame velocity components ``axes``: Cᵀ on δV and, in the extended
    mode, -Cᵀ [v×] on φ. The values in scalars, written with one np.put (item by item, or a
    3 x 3 product, cost several times the arithmetic)."""
    h = np.zeros((len(axes), states))
    values: list[float] = []
    at: list[int] = []
    for row, a in enumerate(axes):
        c0, c1, c2 = c[a], c[3 + a], c[6 + a]  # row ``a`` of Cᵀ
        values += (c0, c1, c2)
        base = row * states
        at += (base + V0, base + V0 + 1, base + V0 + 2)
        if extended:
            # -(Cᵀ row) [v×], [v×] = [[0, -vd, ve], [vd, 0, -vn], [-ve, vn, 0]]
            values += (c2 * ve - c1 * vd, c0 * vd - c2 * vn, c1 * vn - c0 * ve)
            at += (base + A0, base + A0 + 1, base + A0 + 2)
    np.put(h, at, values)
    return h


class WheelWindow:
    """The wheel samples of one update window: sums of the INS velocity in the body frame at
    the wheel times, of the aiding velocity (eqs. 22-24), of the rear-axle speed, and the
    largest speed and body rate seen (for the stationary test)."""

    n: int
    ins_x: float
    ins_y: float
    aid_x: float
    aid_y: float
    speed_sum: float
    speed_max: float
    rate_max: float

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.n = 0
        self.ins_x = self.ins_y = self.aid_x = self.aid_y = 0.0
        self.speed_sum = self.speed_max = self.rate_max = 0.0

    def add(self, vn: float, ve: float, vd: float, c: Dcm, v_body: Vec3, speed_mps: float,
            rate_rad_s: float) -> None:
        """One wheel sample: the INS velocity (NED) at its time, the attitude, its aiding
        velocity (body), the rear-axle speed and the body rate's magnitude."""
        self.ins_x += c[0] * vn + c[3] * ve + c[6] * vd
        self.ins_y += c[1] * vn + c[4] * ve + c[7] * vd
        self.aid_x += v_body[0]
        self.aid_y += v_body[1]
        self.speed_sum += speed_mps
        self.speed_max = max(self.speed_max, abs(speed_mps))
        self.rate_max = max(self.rate_max, rate_rad_s)
        self.n += 1

    def measurement(self, c: Dcm, vn: float, ve: float, vd: float, fp: FilterParams,
                    states: int, extra_var: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(z, H, R) of the ``wheels`` source: the window's mean body x and y velocity, INS
        minus aiding (eq. 26). R: the encoders' speed noise over the samples averaged (plus
        ``extra_var``, what the paper mode's missing scale state leaves in it) and the sideways
        constraint."""
        inv = 1.0 / self.n
        z = np.array([(self.ins_x - self.aid_x) * inv, (self.ins_y - self.aid_y) * inv])
        h = _rows(c, vn, ve, vd, (0, 1), states, fp.extended)
        if fp.extended:
            h[0, SC] = -self.speed_sum * inv
        r = np.array([[fp.wheel_speed_std ** 2 * inv + extra_var, 0.0],
                      [0.0, fp.nhc_lateral_std ** 2]])
        return z, h, r


def nhc_measurement(c: Dcm, vn: float, ve: float, vd: float, wb: Vec3, geo: VehicleGeometry,
                    fp: FilterParams, states: int, sideways: bool
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(z, H, R) of the ``nhc`` source at the update time: the body z velocity (and y with
    ``sideways``) of the INS against the vehicle constraint, under which the IMU moves only
    by the body's rotation about the road contact (eq. 24 and its sideways twin)."""
    wx, wy, wz = wb
    fx, fy, fz = lever_m(geo)
    lever = imu_velocity(0.0, wx, wy, wz, fx, fy, fz)
    body = ((c[0] * vn + c[3] * ve + c[6] * vd), (c[1] * vn + c[4] * ve + c[7] * vd),
            (c[2] * vn + c[5] * ve + c[8] * vd))
    vertical = body[2] - lever[2]
    if sideways:
        return (np.array([body[1] - lever[1], vertical]),
                _rows(c, vn, ve, vd, (1, 2), states, fp.extended),
                np.array([[fp.nhc_lateral_std ** 2, 0.0], [0.0, fp.nhc_vertical_std ** 2]]))
    return (np.array([vertical]), _rows(c, vn, ve, vd, (2,), states, fp.extended),
            np.array([[fp.nhc_vertical_std ** 2]]))
