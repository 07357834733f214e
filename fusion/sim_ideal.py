"""Error-free sensor outputs and truth from a trajectory (the simulator's physics).

Conventions (the INS developer relies on these):

- IMU sample k is stamped ``t_k = k * dt`` and carries the AVERAGE specific force and angular
  rate over ``(t_k - dt, t_k]``, i.e. the increments ``dv_k / dt`` and ``dtheta_k / dt`` in body
  axes, as an incremental (delta-output) IMU reports them. An INS propagating from t_{k-1} to t_k
  uses sample k. Averages are exact to round-off: 3-point Gauss-Legendre per interval on C3
  functions.
- Specific force at the IMU point: f_b = C_n^b (a_n + (2 w_ie + w_en) x v_n - g_n), with v_n the
  IMU point's Earth-relative velocity, w_ie / w_en / g at the truth position (WGS-84 normal
  gravity along the local ellipsoid normal of the IMU point). Angular rate
  w_ib = w_nb + C_n^b (w_ie + w_en).
- Truth is the IMU point: geodetic position, then tangent-plane NED about the origin
  (:func:`fusion.sim_earth.geodetic_to_ned`); velocity in the IMU point's own local NED; attitude
  body -> the IMU point's local NED.
- Wheels: the road-contact points of the rear wheels sit at -/+ track/2 along body y from O;
  each encoder turns by (distance its contact point rolls along body x) / (its true radius).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fusion.dataset import FloatArray, Origin, VehicleGeometry
from fusion.earth import OMEGA_IE_RAD_S
from fusion.sim_earth import geodetic_to_ned, gravity_mps2, radii_m
from fusion.sim_trajectory import Trajectory, dcm_from_euler, evaluate

_GL_NODES = np.array([0.5 - np.sqrt(0.15), 0.5, 0.5 + np.sqrt(0.15)])
_GL_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18.0


@dataclass(slots=True)
class IdealOutputs:
    """Noise-free outputs at the IMU sample times ``t`` (n,)."""

    t: FloatArray
    specific_force: FloatArray  # (n, 3) interval averages, body axes, m/s²
    rate: FloatArray  # (n, 3) interval averages, body axes, rad/s
    truth: FloatArray  # (n, 10) TRUTH_COLUMNS at t
    rolled_left_m: FloatArray  # (n,) distance rolled by the left rear wheel since t = 0
    rolled_right_m: FloatArray
    speed_mps: FloatArray  # (n,) road speed of O (for speed-dependent vibration)
    latitude_rad: FloatArray  # (n,) truth latitude of the IMU point


def _ecef_to_ned_rows(lat: FloatArray, lon: FloatArray) -> FloatArray:
    """(m, 3, 3) ECEF -> NED rotation at each point."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    m = np.empty((lat.size, 3, 3))
    m[:, 0] = np.stack([-sl * co, -sl * so, cl], axis=-1)
    m[:, 1] = np.stack([-so, co, np.zeros_like(lat)], axis=-1)
    m[:, 2] = np.stack([-cl * co, -cl * so, -sl], axis=-1)
    return m


def _offset_geodetic(lat: FloatArray, h: FloatArray, d_ned: FloatArray
                     ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Latitude, longitude and height changes of a small NED offset (metres)."""
    rm, rn = radii_m(lat)
    return (d_ned[:, 0] / (rm + h), d_ned[:, 1] / ((rn + h) * np.cos(lat)), -d_ned[:, 2])


def _interp_cum(cum: FloatArray, frac: FloatArray) -> FloatArray:
    """Cumulative values (n,) at interval nodes (n, 3): linear between t_{k-1} and t_k."""
    prev = np.concatenate([cum[:1], cum[:-1]])
    return prev[:, None] + (cum - prev)[:, None] * frac[None, :]


def ideal_outputs(traj: Trajectory, vehicle: VehicleGeometry, radius_left_m: float,
                  radius_right_m: float, origin: Origin, n: int, dt: float) -> IdealOutputs:
    t = np.arange(n, dtype=np.float64) * dt
    if traj.speed.evaluate(np.zeros(1))[0][0] != 0.0 or traj.speed.y[0] != 0.0:
        raise ValueError("a scenario must start stationary")
    tn = (t[:, None] - dt + dt * _GL_NODES[None, :]).ravel()  # 3 nodes per interval
    tq = np.concatenate([tn, t])
    kin = evaluate(traj, tq)
    m = tq.size

    lat0, lon0 = np.radians(origin.latitude_deg), np.radians(origin.longitude_deg)
    radius_mean = 0.5 * (radius_left_m + radius_right_m)
    lever = np.array([vehicle.imu_forward_m, vehicle.imu_right_m,
                      vehicle.imu_down_m - radius_mean])
    c_bn = dcm_from_euler(kin.euler)

    # Place O's start so that the IMU point starts exactly at the origin.
    d0 = (c_bn[-n] @ lever)[None, :]
    lat_o0, h_o0 = lat0, origin.height_m
    for _ in range(2):  # the radii at O's start, not the origin's
        dlat, dlon, dh = _offset_geodetic(np.array([lat_o0]), np.array([h_o0]), d0)
        lat_o0, lon_o0, h_o0 = lat0 - dlat[0], lon0 - dlon[0], origin.height_m - dh[0]

    h_o = h_o0 + kin.height
    vel = kin.vel_n

    def integrate(rate: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Cumulative integral at t_k and its linear interpolation at the nodes."""
        per = dt * (rate[: 3 * n].reshape(n, 3) @ _GL_WEIGHTS)
        per[0] = 0.0  # the interval before t = 0 is not part of the run
        cum = np.cumsum(per)
        return cum, _interp_cum(cum, _GL_NODES).ravel()

    # First pass: latitude for the radii from the origin's radii; second pass: exact radii.
    rm0, _ = radii_m(lat_o0)
    north_k, north_nodes = integrate(vel[:, 0])
    lat_approx = lat_o0 + np.concatenate([north_nodes, north_k]) / (rm0 + h_o0)
    rm, rn = radii_m(lat_approx)
    lat_k, lat_nodes = integrate(vel[:, 0] / (rm + h_o))
    lat_o = lat_o0 + np.concatenate([lat_nodes, lat_k])
    rm, rn = radii_m(lat_o)
    lon_k, lon_nodes = integrate(vel[:, 1] / ((rn + h_o) * np.cos(lat_o)))
    lon_o = lon_o0 + np.concatenate([lon_nodes, lon_k])

    # Earth rate and transport rate at O, NED (m, 3).
    zero = np.zeros(m)
    w_ie = OMEGA_IE_RAD_S * np.stack([np.cos(lat_o), zero, -np.sin(lat_o)], axis=-1)
    w_en = np.stack([vel[:, 1] / (rn + h_o), -vel[:, 0] / (rm + h_o),
                     -vel[:, 1] * np.tan(lat_o) / (rn + h_o)], axis=-1)

    # The IMU point: rigid-body lever arm from O.
    w, dw = kin.w_nb_b, kin.dw_nb_b
    w_x_l = np.cross(w, lever)
    v_imu = vel + np.einsum("mij,mj->mi", c_bn, w_x_l)
    a_imu = kin.acc_n + np.einsum("mij,mj->mi", c_bn,
                                  np.cross(dw, lever) + np.cross(w, w_x_l))
    d_ned = c_bn @ lever
    dlat, dlon, dh = _offset_geodetic(lat_o, h_o, d_ned)
    lat_i, lon_i, h_i = lat_o + dlat, lon_o + dlon, h_o + dh

    # Gravity at the IMU point is along its own ellipsoid normal; express it in O's NED frame
    # (the frames differ by ~2e-7 rad; ignoring that costs a strapdown ~5 cm over the loop).
    down_i = -np.stack([np.cos(lat_i) * np.cos(lon_i), np.cos(lat_i) * np.sin(lon_i),
                        np.sin(lat_i)], axis=-1)
    m_o = _ecef_to_ned_rows(lat_o, lon_o)
    g_n = gravity_mps2(lat_i, h_i)[:, None] * np.einsum("mij,mj->mi", m_o, down_i)

    f_n = a_imu + np.cross(2.0 * w_ie + w_en, v_imu) - g_n
    c_nb = np.transpose(c_bn, (0, 2, 1))
    f_b = np.einsum("mij,mj->mi", c_nb, f_n)
    w_in_b = np.einsum("mij,mj->mi", c_nb, w_ie + w_en)
    w_ib = w + w_in_b

    def average(x: FloatArray) -> FloatArray:
        return np.einsum("kji,j->ki", x[: 3 * n].reshape(n, 3, 3), _GL_WEIGHTS)

    # Wheels: Earth-relative yaw rate of the body moves the contact points apart.
    w_eb_z = w[:, 2] + np.einsum("mj,mj->m", c_nb[:, 2, :], w_en)
    half_track = 0.5 * vehicle.rear_track_m
    rolled_left, _ = integrate(kin.speed + w_eb_z * half_track)
    rolled_right, _ = integrate(kin.speed - w_eb_z * half_track)

    # Truth at t_k in the IMU point's own NED frame.
    k = slice(3 * n, m)
    ned = geodetic_to_ned(lat_i[k], lon_i[k], h_i[k], lat0, lon0, origin.height_m)
    m_i = _ecef_to_ned_rows(lat_i[k], lon_i[k])
    c_oi = m_i @ np.transpose(m_o[k], (0, 2, 1))  # O's NED -> IMU's NED
    v_truth = np.einsum("kij,kj->ki", c_oi, v_imu[k])
    c_truth = c_oi @ c_bn[k]
    roll = np.arctan2(c_truth[:, 2, 1], c_truth[:, 2, 2])
    pitch = -np.arcsin(np.clip(c_truth[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(c_truth[:, 1, 0], c_truth[:, 0, 0])
    truth = np.column_stack([t, ned, v_truth, np.degrees(roll), np.degrees(pitch),
                             np.degrees(yaw)])
    return IdealOutputs(
        t=t, specific_force=average(f_b), rate=average(w_ib), truth=truth,
        rolled_left_m=rolled_left, rolled_right_m=rolled_right,
        speed_mps=kin.speed[k], latitude_rad=lat_i[k],
    )
