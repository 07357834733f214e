"""Strapdown mechanization: rotating-Earth rest, coning-free rotation, geodesy helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion import sim_earth
from fusion.earth import LocalFrame, gravity, radii
from fusion.rotation import euler_quat, quat_euler, quat_to_dcm, rotvec_quat
from fusion.strapdown import Strapdown
from tests.fusion import oracles as rotation
from tests.fusion.oracles import earth_rate_ned

LAT = math.radians(1.3483)
LON = math.radians(103.6831)
H = -20.0


def _body_earth_rate(q: tuple[float, float, float, float], lat: float) -> tuple[float, ...]:
    c = np.array(quat_to_dcm(*q)).reshape(3, 3)
    return tuple(c.T @ earth_rate_ned(lat))


def test_scalar_helpers_match_numpy_earth_model() -> None:
    for lat in (0.0, 0.4, -1.1):
        s = math.sin(lat)
        g = float(sim_earth.gravity_mps2(lat, 120.0))
        assert gravity(s, 120.0) == pytest.approx(g, rel=1e-14)
        rm, rn = radii(s)
        erm, ern = sim_earth.radii_m(lat)
        assert rm == pytest.approx(float(erm), rel=1e-14)
        assert rn == pytest.approx(float(ern), rel=1e-14)
    q = euler_quat(0.1, -0.2, 2.5)
    dcm = np.array(quat_to_dcm(*q)).reshape(3, 3)
    assert np.allclose(dcm, rotation.euler_to_dcm(0.1, -0.2, 2.5))
    assert quat_euler(*q) == pytest.approx((0.1, -0.2, 2.5), abs=1e-12)
    for v in ((1e-4, -2e-4, 3e-5), (0.3, 0.1, -0.7)):
        assert np.allclose(rotvec_quat(*v), rotation.quat_from_rotvec(np.array(v)), atol=1e-15)


def test_local_frame_matches_earth_model_and_inverts() -> None:
    frame = LocalFrame(LAT, LON, H)
    lat, lon, h = LAT + 1e-4, LON - 2e-4, H + 30.0
    expected = sim_earth.geodetic_to_ned(lat, lon, h, LAT, LON, H)
    assert np.allclose(frame.ned(lat, lon, h), expected, atol=1e-6)
    back = frame.geodetic(*frame.ned(lat, lon, h))
    assert back == pytest.approx((lat, lon, h), abs=1e-11)


def test_stationary_on_the_rotating_earth_stays_put() -> None:
    """Gyros reading Earth rate and accelerometers reading gravity's reaction: no drift."""
    q0 = euler_quat(0.02, -0.03, 1.0)
    nav = Strapdown(q0, (0.0, 0.0, 0.0), LAT, LON, H)
    w = _body_earth_rate(q0, LAT)
    c = np.array(quat_to_dcm(*q0)).reshape(3, 3)
    f = tuple(c.T @ np.array([0.0, 0.0, -gravity(math.sin(LAT), H)]))
    dt = 0.005
    for _ in range(200 * 120):
        nav.step(dt, w[0] * dt, w[1] * dt, w[2] * dt, f[0] * dt, f[1] * dt, f[2] * dt)
    frame = LocalFrame(LAT, LON, H)
    assert np.max(np.abs(frame.ned(nav.lat, nav.lon, nav.h))) < 0.01
    assert max(abs(nav.vn), abs(nav.ve), abs(nav.vd)) < 1e-4
    assert np.allclose(nav.euler(), quat_euler(*q0), atol=1e-8)


def test_stationary_with_wrong_gyro_drifts_like_schuler() -> None:
    """The test above can fail: a 10 deg/h gyro error must move the solution."""
    q0 = euler_quat(0.0, 0.0, 0.0)
    nav = Strapdown(q0, (0.0, 0.0, 0.0), LAT, LON, H)
    w = np.array(_body_earth_rate(q0, LAT)) + np.radians(10.0 / 3600.0)
    g = gravity(math.sin(LAT), H)
    dt = 0.005
    for _ in range(200 * 60):
        nav.step(dt, w[0] * dt, w[1] * dt, w[2] * dt, 0.0, 0.0, -g * dt)
    assert math.hypot(nav.vn, nav.ve) > 0.01


def test_constant_rotation_is_coning_free_and_exact() -> None:
    """Rotation about a fixed body axis: q(T) = exp(-ω_ie T) q0 exp(ω_b T) exactly."""
    q0 = euler_quat(0.1, 0.2, -0.3)
    wb = np.array([0.3, -0.5, 0.8])
    g = gravity(math.sin(LAT), H)
    nav = Strapdown(q0, (0.0, 0.0, 0.0), LAT, LON, H)
    wie = earth_rate_ned(LAT)
    dt, steps = 0.005, 2000

    def truth_q(t: float) -> np.ndarray:
        left = rotation.quat_from_rotvec(-wie * t)
        right = rotation.quat_from_rotvec(wb * t)
        return rotation.quat_multiply(rotation.quat_multiply(left, np.array(q0)), right)

    for k in range(steps):
        qm = truth_q((k + 0.5) * dt)
        f = rotation.quat_to_dcm(qm).T @ np.array([0.0, 0.0, -g])
        d = wb * dt
        nav.step(dt, d[0], d[1], d[2], f[0] * dt, f[1] * dt, f[2] * dt)
    q_true = truth_q(steps * dt)
    q_est = np.array([nav.qw, nav.qx, nav.qy, nav.qz])
    err = rotation.quat_multiply(q_est, q_true * np.array([1.0, -1.0, -1.0, -1.0]))
    assert 2.0 * np.linalg.norm(err[1:]) < 1e-7
    assert max(abs(nav.vn), abs(nav.ve), abs(nav.vd)) < 2e-3


def test_correct_removes_known_errors() -> None:
    nav = Strapdown(euler_quat(0.0, 0.0, 0.5), (1.0, 2.0, 0.1), LAT, LON, H)
    frame = LocalFrame(LAT, LON, H)
    nav.correct(1.0, -2.0, 0.5, 0.1, 0.2, 0.1, 0.0, 0.0, 0.01)
    assert frame.ned(nav.lat, nav.lon, nav.h) == pytest.approx((-1.0, 2.0, -0.5), abs=1e-6)
    assert (nav.vn, nav.ve, nav.vd) == pytest.approx((0.9, 1.8, 0.0))
    # C_est = (I - [φ×]) C_true: yaw error = -φ_D, so removing φ_D = 0.01 adds 0.01 rad.
    assert nav.euler()[2] == pytest.approx(0.5 + 0.01, abs=1e-12)
