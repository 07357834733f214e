"""The simulator is kinematically exact: a textbook strapdown fed its clean IMU follows truth.

The strapdown here is deliberately independent of fusion/ (only the WGS-84 constants and the
tangent-plane conversion are shared): quaternion attitude updated by the body increment and by
the navigation frame's rotation (Earth rate + transport rate), velocity by the increment
rotated with the mid-interval attitude plus gravity and Coriolis at mid-interval, position by
the trapezoid on geodetic latitude, longitude and height.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.earth import OMEGA_IE_RAD_S
from fusion.sim import SensorErrors, simulate
from fusion.sim_earth import geodetic_to_ned, gravity_mps2, radii_m

Quat = tuple[float, float, float, float]


def _qmul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _qexp(x: float, y: float, z: float) -> Quat:
    """Quaternion of the rotation vector (x, y, z)."""
    a = math.sqrt(x * x + y * y + z * z)
    k = 0.5 - a * a / 48.0 if a < 1e-6 else math.sin(a / 2.0) / a
    return (math.cos(a / 2.0), x * k, y * k, z * k)


def _rotate(q: Quat, v: tuple[float, float, float]) -> tuple[float, float, float]:
    w, x, y, z = q
    c00, c01, c02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    c10, c11, c12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    c20, c21, c22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return (c00 * v[0] + c01 * v[1] + c02 * v[2], c10 * v[0] + c11 * v[1] + c12 * v[2],
            c20 * v[0] + c21 * v[1] + c22 * v[2])


def _euler_quat(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def strapdown(imu: np.ndarray, truth0: np.ndarray, lat0: float, lon0: float, h0: float
              ) -> np.ndarray:
    """Integrate averaged-increment IMU samples.

    Returns (n, 10): lat, lon, h (rad, rad, m), vn, ve, vd (m/s), quaternion w, x, y, z.
    """
    dt = float(imu[1, 0] - imu[0, 0])
    roll, pitch, yaw = np.radians(truth0[7:10])
    q = _euler_quat(float(roll), float(pitch), float(yaw))
    vn, ve, vd = (float(v) for v in truth0[4:7])
    lat, lon, h = lat0, lon0, h0
    out = np.empty((imu.shape[0], 10))
    out[0] = (lat, lon, h, vn, ve, vd, *q)
    for k in range(1, imu.shape[0]):
        _, ax, ay, az, gx, gy, gz = imu[k]
        rm, rn = radii_m(lat)
        # Nav-frame rate at mid-interval, from the previous velocity (second order is enough).
        cl, sl = math.cos(lat), math.sin(lat)
        w_in = (OMEGA_IE_RAD_S * cl + ve / (rn + h), -vn / (rm + h),
                -OMEGA_IE_RAD_S * sl - ve * math.tan(lat) / (rn + h))
        half_b = _qexp(gx * dt / 2, gy * dt / 2, gz * dt / 2)
        half_n = _qexp(-w_in[0] * dt / 2, -w_in[1] * dt / 2, -w_in[2] * dt / 2)
        q_mid = _qmul(half_n, _qmul(q, half_b))
        q = _qmul(half_n, _qmul(q_mid, half_b))
        dvn, dve, dvd = _rotate(q_mid, (ax * dt, ay * dt, az * dt))
        g = float(gravity_mps2(lat, h))
        # Coriolis with the mid-interval velocity: predict, then correct once.
        new = (vn + dvn, ve + dve, vd + dvd + g * dt)
        for _ in range(2):
            mn, me, md = ((vn + new[0]) / 2, (ve + new[1]) / 2, (vd + new[2]) / 2)
            wx = 2 * OMEGA_IE_RAD_S * cl + me / (rn + h)
            wy = -mn / (rm + h)
            wz = -2 * OMEGA_IE_RAD_S * sl - me * math.tan(lat) / (rn + h)
            cor = (wy * md - wz * me, wz * mn - wx * md, wx * me - wy * mn)
            new = (vn + dvn - cor[0] * dt, ve + dve - cor[1] * dt, vd + dvd + (g - cor[2]) * dt)
        lat += 0.5 * (vn + new[0]) / (rm + h) * dt
        lon += 0.5 * (ve + new[1]) / ((rn + h) * math.cos(lat)) * dt
        h -= 0.5 * (vd + new[2]) * dt
        vn, ve, vd = new
        out[k] = (lat, lon, h, vn, ve, vd, *q)
    return out


@pytest.mark.parametrize("scenario", ["ntu-loop", "figure-eight"])
def test_clean_imu_integrates_to_truth_over_the_whole_run(scenario: str) -> None:
    run = simulate(scenario, seed=3, errors=SensorErrors.none())
    meta = run.dataset.meta
    truth = run.dataset.truth
    assert truth is not None
    lat0, lon0 = math.radians(meta.origin.latitude_deg), math.radians(meta.origin.longitude_deg)
    h0 = meta.origin.height_m
    geo = strapdown(run.clean_imu, truth[0], lat0, lon0, h0)
    ned = geodetic_to_ned(geo[:, 0], geo[:, 1], geo[:, 2], lat0, lon0, h0)
    err = np.linalg.norm(ned - truth[:, 1:4], axis=1)
    assert err.max() < 0.5, f"strapdown leaves truth by {err.max():.3f} m"
    # Velocity and attitude stay on truth too (this INS's own second-order error: ~2e-4 m/s).
    assert np.abs(geo[:, 3:6] - truth[:, 4:7]).max() < 2e-3
    q = geo[:, 6:10]
    roll = np.arctan2(2 * (q[:, 0] * q[:, 1] + q[:, 2] * q[:, 3]),
                      1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
    pitch = np.arcsin(np.clip(2 * (q[:, 0] * q[:, 2] - q[:, 3] * q[:, 1]), -1, 1))
    yaw = np.arctan2(2 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]),
                     1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2))
    att_err = np.stack([roll, pitch, yaw], axis=1) - np.radians(truth[:, 7:10])
    att_err = (att_err + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(att_err).max() < 2e-6  # rad (measured ~2e-7 after five minutes)
    assert truth[-1, 0] > 180.0


def test_the_strapdown_check_would_see_a_tiny_gyro_error() -> None:
    """0.5 deg/h on the roll gyro (a tenth of the DMARS bias) breaks the 0.5 m bound."""
    run = simulate("ntu-loop", seed=3, errors=SensorErrors.none())
    meta, truth = run.dataset.meta, run.dataset.truth
    assert truth is not None
    imu = run.clean_imu.copy()
    imu[:, 4] += math.radians(0.5) / 3600
    lat0, lon0 = math.radians(meta.origin.latitude_deg), math.radians(meta.origin.longitude_deg)
    geo = strapdown(imu, truth[0], lat0, lon0, meta.origin.height_m)
    ned = geodetic_to_ned(geo[:, 0], geo[:, 1], geo[:, 2], lat0, lon0, meta.origin.height_m)
    assert np.linalg.norm(ned[-1] - truth[-1, 1:4]) > 5.0
