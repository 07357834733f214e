"""Aiding by the rear wheels and the vehicle constraint (paper eqs. 20-26, 29).

Every wheel sample gives the velocity of the IMU in the body frame: ``v_x, v_y`` from the
rear-wheel kinematics (eqs. 20-23, :mod:`fusion.odometry`) and ``v_z = 0`` from the "virtual
sensor" of a vehicle that does not leave the road (eq. 24, white noise of variance σ_z²). The
samples of one update window are averaged; the observation is the INS velocity minus the aiding
velocity in NED (eqs. 25-26), with H selecting δV (eq. 29).

The extended mode observes more of the error state through the same velocity: the attitude
error turns the aiding velocity (``z = δv + φ × (C v_b) - C x̂ V δs``), the odometer scale
factor scales it, and the lever arm from the road contact to the IMU takes the body rates.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import numpy as np

from fusion.dataset import VehicleGeometry
from fusion.ekf import A0, SC, FilterParams
from fusion.odometry import axle_speed, imu_velocity, planar_velocity
from fusion.rotation import Dcm, Vec3

FloatArray = np.ndarray


def body_velocity(left_rad_s: float, right_rad_s: float, geo: VehicleGeometry, extended: bool,
                  scale_error: float, wb: Vec3) -> Vec3:
    """The IMU's velocity in the body frame from one wheel sample (eqs. 20-24)."""
    r = geo.wheel_radius_m
    if extended:
        speed = axle_speed(left_rad_s, right_rad_s, r)
        wx, wy, wz = wb
        # The point that moves only along body x is the road contact under the axle
        # centre, one wheel radius below it.
        return imu_velocity(speed * (1.0 + scale_error), wx, wy, wz, geo.imu_forward_m,
                            geo.imu_right_m, geo.imu_down_m - r)
    vx, vy = planar_velocity(left_rad_s, right_rad_s, r, geo.rear_track_m, geo.imu_forward_m,
                             geo.imu_right_m)  # eqs. 20-23
    return vx, vy, 0.0  # eq. 24: the virtual sensor says no motion along body z


class WheelWindow:
    """The wheel samples of one update window: sums of the INS velocity at the wheel times,
    of the aiding velocity in NED (eq. 25), of C x̂ V (the scale-factor column), and the
    largest speed and body rate seen (for the stationary test)."""

    n: int
    ins_n: float
    ins_e: float
    ins_d: float
    aid_n: float
    aid_e: float
    aid_d: float
    cxv_n: float
    cxv_e: float
    cxv_d: float
    speed_max: float
    rate_max: float

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.n = 0
        self.ins_n = self.ins_e = self.ins_d = 0.0
        self.aid_n = self.aid_e = self.aid_d = 0.0
        self.cxv_n = self.cxv_e = self.cxv_d = 0.0
        self.speed_max = self.rate_max = 0.0

    def add(self, ins_n: float, ins_e: float, ins_d: float, c: Dcm, v_body: Vec3,
            speed_mps: float, rate_rad_s: float) -> None:
        vx, vy, vz = v_body
        self.ins_n += ins_n
        self.ins_e += ins_e
        self.ins_d += ins_d
        # eq. 25: the aiding velocity in NED, C_bⁿ [v_x, v_y, v_z]
        self.aid_n += c[0] * vx + c[1] * vy + c[2] * vz
        self.aid_e += c[3] * vx + c[4] * vy + c[5] * vz
        self.aid_d += c[6] * vx + c[7] * vy + c[8] * vz
        self.cxv_n += c[0] * speed_mps
        self.cxv_e += c[3] * speed_mps
        self.cxv_d += c[6] * speed_mps
        self.speed_max = max(self.speed_max, abs(speed_mps))
        self.rate_max = max(self.rate_max, rate_rad_s)
        self.n += 1

    def measurement(self, cm: FloatArray, fp: FilterParams, states: int
                    ) -> tuple[list[float], FloatArray, FloatArray]:
        """(z, H, R) of the window's mean velocity: INS minus aiding in NED (eq. 26), H
        selecting δV (eq. 29), R the body-frame noise (wheel speed, lateral, the virtual
        sensor's σ_z of eq. 24) rotated into NED and divided by the samples averaged."""
        inv = 1.0 / self.n
        z = [(self.ins_n - self.aid_n) * inv, (self.ins_e - self.aid_e) * inv,
             (self.ins_d - self.aid_d) * inv]
        h = _velocity_rows(states)
        if fp.extended:
            van = np.array([self.aid_n, self.aid_e, self.aid_d]) * inv
            # z = δv + φ × (C v_b) - C x̂ V δs
            h[:, A0:A0 + 3] = -np.array([[0.0, -van[2], van[1]], [van[2], 0.0, -van[0]],
                                         [-van[1], van[0], 0.0]])
            h[:, SC] = -np.array([self.cxv_n, self.cxv_e, self.cxv_d]) * inv
        rb = np.diag([fp.wheel_speed_std ** 2, fp.lateral_std ** 2,
                      fp.vertical_std ** 2]) * inv
        return z, h, cm @ rb @ cm.T


def _velocity_rows(states: int) -> FloatArray:
    h = np.zeros((3, states))
    h[0, 3] = h[1, 4] = h[2, 5] = 1.0
    return h
