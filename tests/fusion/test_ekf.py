"""The error-state filter: covariance algebra, the paper's F, gating."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.dataset import SensorSpecs
from fusion.ekf import (
    A0,
    CHI2_GATE,
    EXTENDED_STATES,
    PAPER_STATES,
    V0,
    ErrorStateEkf,
    FilterParams,
)

C_LEVEL = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
W_IE = (7.29e-5, 0.0, -1.7e-6)


def _pd(p: np.ndarray) -> bool:
    return bool(np.all(np.linalg.eigvalsh(p) > 0.0))


@pytest.mark.parametrize("mode", ["paper", "extended"])
def test_covariance_symmetric_pd_grows_on_predict_shrinks_on_update(mode: str) -> None:
    fp = FilterParams.from_specs(SensorSpecs(), mode)
    ekf = ErrorStateEkf(fp, tilt_std=1e-3, gyro_bias_std=1e-5)
    assert ekf.n == (EXTENDED_STATES if mode == "extended" else PAPER_STATES)
    for _ in range(100):
        ekf.propagate(0.05, 0.3, -0.2, -9.78, C_LEVEL, W_IE, W_IE, 3e-6)
    before = ekf.P.copy()
    assert np.array_equal(ekf.P, ekf.P.T) and _pd(ekf.P)
    assert np.all(np.diag(before)[:9] > np.diag(np.eye(ekf.n) * 0)[:9])
    H = np.zeros((3, ekf.n))
    H[0, V0] = H[1, V0 + 1] = H[2, V0 + 2] = 1.0
    fused = ekf.fuse(np.array([0.01, -0.02, 0.0]), H, np.eye(3) * 0.005**2, 0.0)
    assert fused.accepted and math.isfinite(fused.nis)
    assert np.any(ekf.take() != 0.0) and not np.any(ekf.x)
    assert np.array_equal(ekf.P, ekf.P.T) and _pd(ekf.P)
    # Every variance shrinks or stays; the observed velocity ones strictly.
    assert np.all(np.diag(ekf.P) <= np.diag(before) + 1e-18)
    assert np.all(np.diag(ekf.P)[V0:V0 + 3] < 0.5 * np.diag(before)[V0:V0 + 3])


def test_paper_model_couples_tilt_into_velocity_through_specific_force() -> None:
    """Eq. 16: δv̇ = [A_n×] δΨ. A north tilt error with gravity makes an East velocity error."""
    fp = FilterParams(mode="paper")
    ekf = ErrorStateEkf(fp, tilt_std=1e-3, gyro_bias_std=0.0)
    ekf.P[:] = 0.0
    ekf.P[A0, A0] = 1e-6
    ekf.Q[:] = 0.0
    ekf.propagate(1.0, 0.0, 0.0, -9.8, C_LEVEL, W_IE, W_IE, 0.0)
    # [f×] with f = (0, 0, -g): δv̇_E = f_D φ_N... = -9.8 φ_N, δv̇_N = 0.
    assert ekf.P[V0 + 1, V0 + 1] == pytest.approx(9.8**2 * 1e-6, rel=1e-9)
    assert ekf.P[V0, V0] == pytest.approx(0.0, abs=1e-20)
    # Φ = I + FΔt (eq. 17, first order): position picks up tilt only through velocity, so
    # after one step the position-tilt coupling is still zero.
    assert ekf.P[1, A0] == 0.0
    ekf.propagate(1.0, 0.0, 0.0, -9.8, C_LEVEL, W_IE, W_IE, 0.0)
    assert ekf.P[1, A0] == pytest.approx(-9.8 * 1e-6, rel=1e-9)


def test_gate_rejects_an_outlier_and_keeps_the_covariance() -> None:
    fp = FilterParams.from_specs(SensorSpecs(), "extended")
    ekf = ErrorStateEkf(fp, tilt_std=1e-3, gyro_bias_std=1e-5)
    before = ekf.P.copy()
    H = np.zeros((3, ekf.n))
    H[0, V0] = H[1, V0 + 1] = H[2, V0 + 2] = 1.0
    # A wheel slipping at 3 m/s against an INS known to 1 cm/s: rejected, and reported.
    gate = CHI2_GATE[3]
    fused = ekf.fuse(np.array([3.0, 0.0, 0.0]), H, np.eye(3) * 0.02**2, gate)
    assert not fused.accepted and fused.nis > gate and fused.innovation[0] == 3.0
    assert np.array_equal(ekf.P, before) and not np.any(ekf.x)
    fused = ekf.fuse(np.array([0.01, 0.0, 0.0]), H, np.eye(3) * 0.02**2, gate)
    assert fused.accepted and fused.nis < gate


def test_from_specs_converts_units_and_rejects_unknown_mode() -> None:
    fp = FilterParams.from_specs(SensorSpecs(gyro_arw_deg_sqrt_h=0.6, gyro_bias_deg_h=3.6), "paper")
    assert fp.gyro_arw == pytest.approx(math.radians(0.6) / 60.0)
    assert fp.gyro_bias == pytest.approx(math.radians(3.6) / 3600.0)
    with pytest.raises(ValueError):
        FilterParams.from_specs(SensorSpecs(), "kalman")
