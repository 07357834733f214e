"""Stationary alignment on a tilted truck."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.earth import gravity
from fusion.rotation import euler_quat, quat_to_dcm
from fusion.start import Aligner, AlignmentResult
from tests.fusion.oracles import earth_rate_ned

LAT = math.radians(1.3483)


def _stationary_imu(roll: float, pitch: float, yaw: float, bias: np.ndarray, n: int,
                    seed: int) -> np.ndarray:
    c = np.array(quat_to_dcm(*euler_quat(roll, pitch, yaw))).reshape(3, 3)
    f = c.T @ np.array([0.0, 0.0, -gravity(math.sin(LAT), -20.0)])
    w = c.T @ earth_rate_ned(LAT) + bias
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.005
    acc = f + rng.normal(0.0, 0.02, (n, 3))
    gyr = w + rng.normal(0.0, 4e-4, (n, 3))
    return np.column_stack([t, acc, gyr])


def align_stationary(imu: np.ndarray, latitude_rad: float, yaw_rad: float) -> AlignmentResult:
    aligner = Aligner()
    for r in imu.tolist():
        aligner.add(r[1], r[2], r[3], r[4], r[5], r[6])
    return aligner.solve(latitude_rad, yaw_rad)


def test_tilted_truck_roll_pitch_and_gyro_bias() -> None:
    roll, pitch, yaw = math.radians(4.0), math.radians(-3.0), math.radians(120.0)
    bias = np.radians(np.array([5.0, -3.0, 4.0]) / 3600.0)
    imu = _stationary_imu(roll, pitch, yaw, bias, 200 * 60, seed=1)
    res = align_stationary(imu, LAT, yaw)
    assert res.roll_rad == pytest.approx(roll, abs=1e-4)
    assert res.pitch_rad == pytest.approx(pitch, abs=1e-4)
    assert res.yaw_rad == yaw
    # Noise 4e-4 rad/s per sample over 12000 samples: the mean is good to ~4e-6 rad/s.
    assert np.allclose(res.gyro_bias_rad_s, bias, atol=1.5e-5)
    assert res.samples == 12000
    assert res.accel_std_mps2 == pytest.approx(0.02, rel=0.1)


def test_streaming_equals_batch_and_wrong_heading_shows_in_bias() -> None:
    imu = _stationary_imu(0.01, 0.02, 0.5, np.zeros(3), 500, seed=2)
    a = Aligner()
    for r in imu:
        a.add(*r[1:])
    assert a.solve(LAT, 0.5) == align_stationary(imu, LAT, 0.5)
    # Earth rate is removed with the given heading: a wrong heading leaves an apparent bias.
    wrong = align_stationary(imu, LAT, 0.5 + math.pi)
    assert np.linalg.norm(wrong.gyro_bias_rad_s) > 1e-4


def test_no_samples_is_an_error() -> None:
    with pytest.raises(ValueError):
        Aligner().solve(LAT, 0.0)
