"""The start of navigation (DESIGN.md 4.2): how the filter gets its first state.

Stationary alignment: roll and pitch from the mean specific force, gyro biases from the mean
rate less Earth rate, heading given (configuration, meta.toml or a ``set_pose`` message).
Stationary, the accelerometers read the reaction to gravity, ``f_b = C_nᵇ (0, 0, -g)``, so
``roll = atan2(-f_y, -f_z)`` and ``pitch = atan2(f_x, hypot(f_y, f_z))``; the gyros read the
Earth rate seen in the body, ``C_nᵇ ω_ie``, plus their biases. An accelerometer bias is not
separable from a tilt here (it shows as a tilt of bias/g); the aided filter takes it from there.
The KVH's mean over the same span, less the Earth rate about body z, is its bias.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from fusion.earth import OMEGA_IE_RAD_S, earth_rate
from fusion.ekf import ErrorStateEkf
from fusion.pipeline_config import PipelineConfig
from fusion.rotation import euler_quat, quat_to_dcm
from fusion.strapdown import Strapdown

log = logging.getLogger(__name__)

_DEG = math.pi / 180.0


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
        wie_n, wie_d = earth_rate(math.sin(latitude_rad), math.cos(latitude_rad))
        # Earth rate in the body: C_bⁿᵀ ω_ie (ω_ie has no East component).
        ex = c[0] * wie_n + c[6] * wie_d
        ey = c[1] * wie_n + c[7] * wie_d
        ez = c[2] * wie_n + c[8] * wie_d
        var_f = max(self._sf2 / n - (fx * fx + fy * fy + fz * fz), 0.0) / 3.0
        var_w = max(self._sw2 / n - (wx * wx + wy * wy + wz * wz), 0.0) / 3.0
        return AlignmentResult(roll, pitch, yaw_rad, (wx - ex, wy - ey, wz - ez),
                               (fx, fy, fz), math.sqrt(var_f), math.sqrt(var_w), n)


@dataclass(slots=True)
class StartState:
    """What navigation starts from: the strapdown state, its covariance, the biases."""

    nav: Strapdown
    ekf: ErrorStateEkf
    gyro_bias_rad_s: list[float]
    kvh_bias_rad_s: float
    alignment: AlignmentResult


class Initialiser:
    """Before navigation: the stationary alignment span and what it gathers."""

    def __init__(self, config: PipelineConfig) -> None:
        self.config = config
        self.aligner = Aligner()
        self._kvh_sum = 0.0
        self._kvh_n = 0
        # Stationary alignment span (sample time); without an end, the configured duration
        # from the first IMU sample.
        self.align_end = math.inf if config.alignment_end_s is None else config.alignment_end_s
        self.align_start = config.alignment_start_s
        # Where navigation starts and which way it faces: the origin and the configured heading
        # unless a set_pose says otherwise.
        self.position = (config.origin_latitude_deg * _DEG, config.origin_longitude_deg * _DEG,
                         config.origin_height_m)
        self.heading_rad = config.initial_heading_deg * _DEG

    def aligning(self, t: float) -> bool:
        start = self.align_start
        return (start is None or t >= start) and t <= self.align_end

    def imu(self, t: float, ax: float, ay: float, az: float, gx: float, gy: float, gz: float
            ) -> bool:
        """An IMU sample before navigation; True while it is part of the alignment."""
        if self.align_end == math.inf:
            self.align_end = t + self.config.alignment_duration_s
            if self.align_start is None:
                self.align_start = t
        if self.aligning(t):
            self.aligner.add(ax, ay, az, gx, gy, gz)
            return True
        return False

    def yaw(self, t: float, rate: float) -> None:
        if self.aligning(t):
            self._kvh_sum += rate
            self._kvh_n += 1

    def ready(self, t: float) -> bool:
        return t >= self.align_end and self.aligner.samples > 0

    def start(self, t: float) -> StartState:
        cfg = self.config
        fp = cfg.filter
        lat0, lon0, h0 = self.position
        al = self.aligner.solve(lat0, self.heading_rad)
        q = euler_quat(al.roll_rad, al.pitch_rad, al.yaw_rad)
        nav = Strapdown(q, (0.0, 0.0, 0.0), lat0, lon0, h0)
        # Residual gyro bias: the mean of the alignment span is good to ARW/√T.
        span = max(al.samples / cfg.imu_rate_hz, 1.0)
        bias_std = math.hypot(fp.gyro_arw / math.sqrt(span), 0.1 * fp.gyro_bias)
        tilt_std = max(fp.accel_bias / nav.g, 1e-4)
        ekf = ErrorStateEkf(fp, tilt_std, bias_std)
        c = quat_to_dcm(*q)
        ez = c[2] * OMEGA_IE_RAD_S * math.cos(lat0) - c[8] * OMEGA_IE_RAD_S * math.sin(lat0)
        kvh_bias = self._kvh_sum / self._kvh_n - ez if self._kvh_n else 0.0
        log.info("aligned: roll %.3f deg pitch %.3f deg heading %.3f deg over %d samples",
                 al.roll_rad / _DEG, al.pitch_rad / _DEG, al.yaw_rad / _DEG, al.samples)
        return StartState(nav, ekf, list(al.gyro_bias_rad_s), kvh_bias, al)
