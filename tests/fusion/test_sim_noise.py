"""The error models reproduce their configured specs, measured as an analyst would."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fusion.sim import SensorErrors, SimRun, simulate
from fusion.sim_sensors import _gauss_markov, draw_constants

DEG_H = np.pi / 180 / 3600
DEG_SQRT_H = np.pi / 180 / 60


@pytest.fixture(scope="module")
def parked() -> SimRun:
    return simulate("stationary", seed=21, duration_s=1800.0)


def allan_dev(x: np.ndarray, dt: float, m: int) -> np.ndarray:
    """Overlapping Allan deviation of rate samples ``x`` (n, k) at tau = m dt."""
    theta = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0) * dt])
    d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
    tau = m * dt
    return np.asarray(np.sqrt(np.mean(d * d, axis=0) / (2 * tau * tau)))


def test_white_noise_levels_match_the_datasheet(parked: SimRun) -> None:
    """Angle/velocity random walk from the Allan deviation at 1 s (N = sigma(tau) sqrt(tau)),
    with the engine tones, quantisation and drift all switched on."""
    specs = parked.dataset.meta.sensors
    imu = parked.dataset.imu
    dt = 1 / specs.imu_rate_hz
    # tau = 2 s holds whole cycles of both idle tones (12.5 and 25 Hz), which then cancel.
    gyro_n = allan_dev(imu[:, 4:7], dt, 400) * np.sqrt(2.0)
    accel_n = allan_dev(imu[:, 1:4], dt, 400) * np.sqrt(2.0)
    np.testing.assert_allclose(gyro_n, specs.gyro_arw_deg_sqrt_h * DEG_SQRT_H, rtol=0.1)
    np.testing.assert_allclose(accel_n, specs.accel_vrw_mps_sqrt_h / 60, rtol=0.1)
    kvh = parked.dataset.yaw_gyro[:, 1:2]
    kvh_n = allan_dev(kvh, 1 / specs.yaw_gyro_rate_hz, 200) * np.sqrt(2.0)
    np.testing.assert_allclose(kvh_n, specs.yaw_gyro_arw_deg_sqrt_h * DEG_SQRT_H, rtol=0.1)


def test_white_noise_check_can_fail() -> None:
    """The same measurement sees a doubled ARW (guards the test above against slack)."""
    errors = dataclasses.replace(SensorErrors(), gyro_arw_deg_sqrt_h=0.2)
    run = simulate("stationary", seed=21, errors=errors, duration_s=120.0)
    measured = allan_dev(run.dataset.imu[:, 4:7], 0.005, 200)
    assert (measured > 1.5 * 0.1 * DEG_SQRT_H).all()
    assert run.dataset.meta.sensors.gyro_arw_deg_sqrt_h == 0.2  # meta follows the model


def test_stationary_means_give_back_the_drawn_biases(parked: SimRun) -> None:
    """Mean of (measured - kinematic truth) over the parked run = turn-on bias + mean drift,
    to within the white noise's averaging error."""
    imu, clean, bias = parked.dataset.imu, parked.clean_imu, parked.imu_bias
    duration = imu[-1, 0]
    measured = (imu[:, 1:] - clean[:, 1:]).mean(axis=0)
    expected = bias[:, 1:].mean(axis=0)
    specs = parked.dataset.meta.sensors
    sigma_gyro = specs.gyro_arw_deg_sqrt_h * DEG_SQRT_H / np.sqrt(duration)
    sigma_accel = specs.accel_vrw_mps_sqrt_h / 60 / np.sqrt(duration)
    assert np.abs(measured[3:] - expected[3:]).max() < 4 * sigma_gyro
    assert np.abs(measured[:3] - expected[:3]).max() < 4 * sigma_accel
    # Within 10 % of the bias spec, as the issue asks.
    assert np.abs(measured[3:] - expected[3:]).max() < 0.1 * specs.gyro_bias_deg_h * DEG_H
    assert np.abs(measured[:3] - expected[:3]).max() < 0.1 * specs.accel_bias_mps2
    kvh = parked.dataset.yaw_gyro
    earth_z = clean[::2, 6]  # the KVH senses Earth rate about body z like the IMU z gyro
    kvh_bias = (kvh[:, 1] - earth_z).mean()
    sigma_kvh = specs.yaw_gyro_arw_deg_sqrt_h * DEG_SQRT_H / np.sqrt(duration)
    # (10 % of 1 deg/h would need hours of averaging at this ARW: 4 sigma it is.)
    assert abs(kvh_bias - parked.drawn.yaw_gyro_bias_rad_s) < 4 * sigma_kvh


def test_drawn_biases_and_radii_have_the_datasheet_spread() -> None:
    errors = SensorErrors()
    draws = [draw_constants(errors, seed, 0.36) for seed in range(1500)]
    gyro = np.array([d.gyro_bias_rad_s for d in draws]).ravel()
    accel = np.array([d.accel_bias_mps2 for d in draws]).ravel()
    kvh = np.array([d.yaw_gyro_bias_rad_s for d in draws])
    left = np.array([d.wheel_radius_left_m for d in draws]) / 0.36 - 1
    right = np.array([d.wheel_radius_right_m for d in draws]) / 0.36 - 1
    assert gyro.std() == pytest.approx(errors.gyro_bias_deg_h * DEG_H, rel=0.1)
    assert accel.std() == pytest.approx(errors.accel_bias_mps2, rel=0.1)
    assert kvh.std() == pytest.approx(errors.yaw_gyro_bias_deg_h * DEG_H, rel=0.1)
    assert ((left + right) / 2).std() == pytest.approx(errors.wheel_radius_rel_std, rel=0.1)
    assert (left - right).std() == pytest.approx(errors.wheel_radius_lr_rel_std, rel=0.1)
    assert abs(gyro.mean()) < 0.1 * gyro.std()


def test_gauss_markov_drift_has_its_sigma_and_correlation_time() -> None:
    rng = np.random.default_rng(0)
    x = _gauss_markov(rng, 400_000, sigma=2.0, tau_s=50.0, dt=1.0)
    assert x.std(axis=0) == pytest.approx(np.full(3, 2.0), rel=0.1)
    lag = 50
    corr = (x[lag:] * x[:-lag]).mean(axis=0) / x.var(axis=0)
    np.testing.assert_allclose(corr, np.exp(-1.0), atol=0.06)


def test_outputs_are_whole_counts_of_the_dmars_frame(parked: SimRun) -> None:
    errors = SensorErrors()
    imu = parked.dataset.imu
    accel_counts = imu[:, 1:4] / errors.accel_lsb_mps2
    gyro_counts = imu[:, 4:7] / errors.gyro_lsb_rad_s
    np.testing.assert_allclose(accel_counts, np.round(accel_counts), atol=1e-6)
    np.testing.assert_allclose(gyro_counts, np.round(gyro_counts), atol=1e-6)
    # Residue carries over: the summed output tracks the summed input within half a count.
    noise_free = simulate("stationary", seed=21, duration_s=20.0, errors=dataclasses.replace(
        SensorErrors.none(), quantise=True))
    q_sum = np.cumsum(noise_free.dataset.imu[:, 1:] - noise_free.clean_imu[:, 1:], axis=0)
    lsb = np.array([errors.accel_lsb_mps2] * 3 + [errors.gyro_lsb_rad_s] * 3)
    assert (np.abs(q_sum) <= 0.5 * lsb + 1e-12).all()
    assert np.abs(q_sum).max(axis=0)[0] > 0.1 * lsb[0]  # it does quantise


def _tone_amplitude(x: np.ndarray, t: np.ndarray, freq_hz: float) -> float:
    c = np.exp(-2j * np.pi * freq_hz * t)
    return float(2 * np.abs(np.mean(x * c)))


def test_engine_idle_tones_are_where_and_as_large_as_configured(parked: SimRun) -> None:
    errors = SensorErrors()
    t = parked.dataset.imu[:, 0]
    firing = 2 * errors.engine_idle_rpm / 60  # 25 Hz
    for axis in range(3):
        x = parked.dataset.imu[:, 1 + axis]
        amp = _tone_amplitude(x, t, firing)
        assert amp == pytest.approx(errors.engine_accel_mps2[axis], rel=0.1)
        crank = _tone_amplitude(x, t, firing / 2)
        assert crank == pytest.approx(errors.engine_accel_mps2[axis] * errors.engine_crank_ratio,
                                      rel=0.15)
        off = _tone_amplitude(x, t, 31.0)  # no tone there: only white noise leaks in
        assert off < 0.1 * amp


def test_vibration_tones_move_with_speed() -> None:
    errors = SensorErrors()
    run = simulate("straight", seed=3)
    truth = run.dataset.truth
    assert truth is not None
    speed = np.linalg.norm(truth[:, 4:7], axis=1)
    imu, clean = run.dataset.imu, run.clean_imu
    radius = run.dataset.meta.vehicle.wheel_radius_m
    cruise = np.flatnonzero(speed > 14.99)
    moving, idle, road = [], [], []
    # 10 s windows: the grade changes the road speed slightly, so the tones wander.
    for start in range(cruise[0], cruise[-1] - 2000, 2000):
        w = slice(start, start + 2000)
        t, az = imu[w, 0], imu[w, 3] - clean[w, 3]
        v = float(speed[w].mean())
        rpm = errors.engine_idle_rpm + errors.engine_rpm_per_mps * v
        moving.append(_tone_amplitude(az, t, 2 * rpm / 60) / (rpm / errors.engine_idle_rpm))
        idle.append(_tone_amplitude(az, t, 2 * errors.engine_idle_rpm / 60))
        road.append(_tone_amplitude(az, t, v / (2 * np.pi * radius)) / v)
    assert len(moving) >= 8
    # The firing tone sits at the speed's rpm and grows with rpm; none is left at idle's.
    assert np.mean(moving) == pytest.approx(errors.engine_accel_mps2[2], rel=0.1)
    assert max(idle) < 0.1 * errors.engine_accel_mps2[2]
    assert np.mean(road) == pytest.approx(errors.road_tone_mps2_per_mps[2], rel=0.15)


def test_no_errors_means_the_clean_imu_exactly() -> None:
    run = simulate("straight", seed=3, errors=SensorErrors.none())
    np.testing.assert_array_equal(run.dataset.imu, run.clean_imu)
    assert not run.imu_bias[:, 1:].any()
    kvh = run.dataset.yaw_gyro[:, 1]
    np.testing.assert_allclose(kvh[1:], (run.clean_imu[1:-1:2, 6] + run.clean_imu[2::2, 6]) / 2)
