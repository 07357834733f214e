"""Stationary alignment: roll and pitch from the mean specific force, gyro biases from the mean
rate less Earth rate, heading given (configuration, meta.toml or a ``set_pose`` message).

Stationary, the accelerometers read the reaction to gravity, ``f_b = C_nᵇ (0, 0, -g)``, so
``roll = atan2(-f_y, -f_z)`` and ``pitch = atan2(f_x, hypot(f_y, f_z))``; the gyros read the
Earth rate seen in the body, ``C_nᵇ ω_ie``, plus their biases. An accelerometer bias is not
separable from a tilt here (it shows as a tilt of bias/g); the aided filter takes it from there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fusion import earth
from fusion.strapdown import euler_quat, quat_to_dcm


@dataclass(slots=True, frozen=True)
class AlignmentResult:
    """Initial attitude (rad), gyro biases (rad/s) and the spread seen while stationary."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    gyro_bias_rad_s: tuple[float, float, float]
    mean_specific_force_mps2: tuple[float, float, float]
    accel_std_mps2: float
    gyro_std_rad_s: float
    samples: int


class Aligner:
    """Accumulates stationary IMU samples (streaming) and solves for the initial attitude."""

    __slots__ = ("_n", "_sf", "_sf2", "_sw", "_sw2")

    def __init__(self) -> None:
        self._n = 0
        self._sf = [0.0, 0.0, 0.0]
        self._sw = [0.0, 0.0, 0.0]
        self._sf2 = 0.0
        self._sw2 = 0.0

    @property
    def samples(self) -> int:
        return self._n

    def add(self, ax: float, ay: float, az: float, gx: float, gy: float, gz: float) -> None:
        self._n += 1
        sf, sw = self._sf, self._sw
        sf[0] += ax
        sf[1] += ay
        sf[2] += az
        sw[0] += gx
        sw[1] += gy
        sw[2] += gz
        self._sf2 += ax * ax + ay * ay + az * az
        self._sw2 += gx * gx + gy * gy + gz * gz

    def solve(self, latitude_rad: float, yaw_rad: float) -> AlignmentResult:
        if self._n == 0:
            raise ValueError("alignment needs at least one stationary IMU sample")
        n = self._n
        fx, fy, fz = (s / n for s in self._sf)
        wx, wy, wz = (s / n for s in self._sw)
        roll = math.atan2(-fy, -fz)
        pitch = math.atan2(fx, math.hypot(fy, fz))
        c = quat_to_dcm(*euler_quat(roll, pitch, yaw_rad))
        wie_n = earth.OMEGA_IE_RAD_S * math.cos(latitude_rad)
        wie_d = -earth.OMEGA_IE_RAD_S * math.sin(latitude_rad)
        # Earth rate in the body: C_bⁿᵀ ω_ie (ω_ie has no East component).
        ex = c[0] * wie_n + c[6] * wie_d
        ey = c[1] * wie_n + c[7] * wie_d
        ez = c[2] * wie_n + c[8] * wie_d
        var_f = max(self._sf2 / n - (fx * fx + fy * fy + fz * fz), 0.0) / 3.0
        var_w = max(self._sw2 / n - (wx * wx + wy * wy + wz * wz), 0.0) / 3.0
        return AlignmentResult(roll, pitch, yaw_rad, (wx - ex, wy - ey, wz - ez),
                               (fx, fy, fz), math.sqrt(var_f), math.sqrt(var_w), n)


def align_stationary(imu_rows: object, latitude_rad: float, yaw_rad: float) -> AlignmentResult:
    """Batch form: ``imu_rows`` is an (n, 7) array ``t, ax, ay, az, gx, gy, gz``."""
    import numpy as np

    rows = np.asarray(imu_rows, dtype=np.float64)
    aligner = Aligner()
    for r in rows.tolist():
        aligner.add(r[1], r[2], r[3], r[4], r[5], r[6])
    return aligner.solve(latitude_rad, yaw_rad)
