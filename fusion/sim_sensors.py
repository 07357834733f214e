"""Sensor error models of the simulator: each a named, configurable assumption.

Every random quantity comes from its own seeded stream (``numpy.random.SeedSequence(seed)``
spawned per source), so switching one model off leaves the draws of the others unchanged.

Assumptions (source or reason):

- DMARS-I gyro: turn-on bias N(0, 5 deg/h) per axis (the paper's bias level), a first-order
  Gauss-Markov drift (assumed 1 deg/h, 300 s: in-run instability of a tactical MEMS gyro is a
  fraction of its bias), white rate noise = angle random walk 0.1 deg/sqrt(h) (assumed, typical
  tactical MEMS; the datasheet default in :class:`fusion.dataset.SensorSpecs`).
- DMARS-I accelerometer: turn-on bias N(0, 0.01 m/s²) (1 mg, assumed), Gauss-Markov drift
  0.002 m/s² / 300 s, velocity random walk 0.03 m/s/sqrt(h) (assumed).
- Engine vibration (the spikes of the paper's Fig. 1 with the truck stationary): tones at the
  crank and firing frequencies of a four-cylinder four-stroke engine (firing = 2 x crank),
  idle 750 rpm (25 Hz firing) rising with speed in one fixed gear; amplitude grows with rpm.
- Road vibration: a wheel-rotation tone (tyre non-uniformity) at V / (2 pi R) and broadband
  roughness, both proportional to speed.
- Quantisation by the ``dmars-19`` frame's counts (gyro 90/2^15 deg/s, accel 19.6/2^15 m/s²,
  int16 range). The IMU is taken to integrate internally and output increments, so the residue
  carries from sample to sample: the summed output never strays from the summed input by more
  than one count (an assumption; a rate-sampling IMU would round each sample instead).
- KVH DSP-5000: turn-on bias N(0, 1 deg/h), angle random walk 0.0667 deg/sqrt(h) (DESIGN 3.2,
  the paper), rate printed with 6 decimals in deg/s; no vibration (a fibre-optic gyro).
- Wheel encoders: ``ticks_per_rev`` counts per turn with a random start phase and counter
  value; true radius = nominal (1 + e), e ~ N(0, 0.5 %) common to both wheels, plus a
  left-right difference N(0, 0.1 %) (tyre wear and pressure); optional slip episodes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.signal import lfilter

from fusion.dataset import FloatArray

_DEG_H = np.pi / 180.0 / 3600.0  # deg/h -> rad/s
_DEG_SQRT_H = np.pi / 180.0 / 60.0  # deg/sqrt(h) -> rad/sqrt(s)
_MPS_SQRT_H = 1.0 / 60.0  # m/s/sqrt(h) -> m/s/sqrt(s) = (m/s²)/sqrt(Hz)

# Seed streams, one per error source (append only, so old seeds keep their meaning).
(_S_GYRO_BIAS, _S_GYRO_DRIFT, _S_GYRO_WHITE, _S_ACCEL_BIAS, _S_ACCEL_DRIFT, _S_ACCEL_WHITE,
 _S_VIBRATION, _S_ROAD, _S_KVH_BIAS, _S_WHEELS, _S_KVH_WHITE) = range(11)
_STREAMS = 11


@dataclass(slots=True, frozen=True)
class SlipEpisode:
    """Between ``start_s`` and ``start_s + duration_s`` the wheel turns ``slip_ratio`` more
    than it rolls (positive: spinning, negative: skidding), with 0.2 s smooth edges."""

    start_s: float
    duration_s: float
    slip_ratio: float
    wheel: str = "both"  # "left", "right" or "both"


@dataclass(slots=True, frozen=True)
class SensorErrors:
    """One-sigma sizes of every error source; ``SensorErrors.none()`` switches all off."""

    gyro_bias_deg_h: float = 5.0
    gyro_drift_deg_h: float = 1.0
    gyro_drift_tau_s: float = 300.0
    gyro_arw_deg_sqrt_h: float = 0.1
    accel_bias_mps2: float = 0.01
    accel_drift_mps2: float = 0.002
    accel_drift_tau_s: float = 300.0
    accel_vrw_mps_sqrt_h: float = 0.03
    # Engine: tone amplitudes at idle per IMU axis (x, y, z), firing tone; crank tone scaled.
    engine_idle_rpm: float = 750.0
    engine_rpm_per_mps: float = 110.0
    engine_max_rpm: float = 3000.0
    engine_accel_mps2: tuple[float, float, float] = (0.03, 0.02, 0.06)
    engine_gyro_rad_s: tuple[float, float, float] = (3e-4, 3e-4, 1.5e-4)
    engine_crank_ratio: float = 0.4
    # Road: wheel-rotation tone and broadband roughness per m/s of speed (x, y, z).
    road_tone_mps2_per_mps: tuple[float, float, float] = (0.002, 0.002, 0.006)
    road_noise_mps2_per_mps: tuple[float, float, float] = (0.002, 0.002, 0.005)
    road_gyro_rad_s_per_mps: tuple[float, float, float] = (1e-4, 1e-4, 2e-5)
    quantise: bool = True
    gyro_lsb_rad_s: float = float(np.radians(90.0 / 2**15))
    accel_lsb_mps2: float = 19.6 / 2**15
    yaw_gyro_bias_deg_h: float = 1.0
    yaw_gyro_arw_deg_sqrt_h: float = 0.0667
    yaw_gyro_lsb_rad_s: float = float(np.radians(1e-6))
    wheel_radius_rel_std: float = 0.005
    wheel_radius_lr_rel_std: float = 0.001
    slip_episodes: tuple[SlipEpisode, ...] = field(default_factory=tuple)

    @classmethod
    def none(cls) -> SensorErrors:
        """No errors at all: the outputs equal the clean ones (wheels still tick-quantised)."""
        zero3 = (0.0, 0.0, 0.0)
        return cls(
            gyro_bias_deg_h=0.0, gyro_drift_deg_h=0.0, gyro_arw_deg_sqrt_h=0.0,
            accel_bias_mps2=0.0, accel_drift_mps2=0.0, accel_vrw_mps_sqrt_h=0.0,
            engine_accel_mps2=zero3, engine_gyro_rad_s=zero3, road_tone_mps2_per_mps=zero3,
            road_noise_mps2_per_mps=zero3, road_gyro_rad_s_per_mps=zero3, quantise=False,
            yaw_gyro_bias_deg_h=0.0, yaw_gyro_arw_deg_sqrt_h=0.0, yaw_gyro_lsb_rad_s=0.0,
            wheel_radius_rel_std=0.0, wheel_radius_lr_rel_std=0.0,
        )

    def without_vibration(self) -> SensorErrors:
        zero3 = (0.0, 0.0, 0.0)
        return replace(self, engine_accel_mps2=zero3, engine_gyro_rad_s=zero3,
                       road_tone_mps2_per_mps=zero3, road_noise_mps2_per_mps=zero3,
                       road_gyro_rad_s_per_mps=zero3)


@dataclass(slots=True)
class DrawnValues:
    """What the simulator drew (for tests and evaluation only, never for the filter)."""

    gyro_bias_rad_s: FloatArray  # (3,) turn-on bias
    accel_bias_mps2: FloatArray  # (3,)
    yaw_gyro_bias_rad_s: float
    wheel_radius_left_m: float
    wheel_radius_right_m: float
    tick_offset: FloatArray  # (2,) left, right counter value (with phase) at t = 0


def _streams(seed: int) -> list[np.random.Generator]:
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(_STREAMS)]


def draw_constants(errors: SensorErrors, seed: int, wheel_radius_m: float) -> DrawnValues:
    """The turn-on biases, the true wheel radii and the encoder start counts."""
    rng = _streams(seed)
    common = rng[_S_WHEELS].normal(0.0, errors.wheel_radius_rel_std)
    diff = rng[_S_WHEELS].normal(0.0, errors.wheel_radius_lr_rel_std)
    return DrawnValues(
        gyro_bias_rad_s=rng[_S_GYRO_BIAS].normal(0.0, errors.gyro_bias_deg_h * _DEG_H, 3),
        accel_bias_mps2=rng[_S_ACCEL_BIAS].normal(0.0, errors.accel_bias_mps2, 3),
        yaw_gyro_bias_rad_s=float(rng[_S_KVH_BIAS].normal(0.0,
                                                          errors.yaw_gyro_bias_deg_h * _DEG_H)),
        wheel_radius_left_m=wheel_radius_m * (1.0 + common + diff / 2.0),
        wheel_radius_right_m=wheel_radius_m * (1.0 + common - diff / 2.0),
        tick_offset=rng[_S_WHEELS].uniform(0.0, 65536.0, 2),
    )


def _gauss_markov(rng: np.random.Generator, n: int, sigma: float, tau_s: float, dt: float
                  ) -> FloatArray:
    """(n, 3) stationary first-order Gauss-Markov processes with std ``sigma``."""
    if sigma == 0.0:
        return np.zeros((n, 3))
    phi = np.exp(-dt / tau_s)
    drive = rng.normal(0.0, sigma * np.sqrt(1.0 - phi * phi), (n, 3))
    start = rng.normal(0.0, sigma, 3)
    out = lfilter([1.0], [1.0, -phi], drive, axis=0)
    return np.asarray(out + start[None, :] * phi ** np.arange(1, n + 1)[:, None])


def _quantise_carry(x: FloatArray, lsb: float) -> FloatArray:
    """Delta-output quantisation: round the running sum, output its differences (int16)."""
    counts = np.round(np.cumsum(x, axis=0) / lsb)
    deltas = np.diff(counts, axis=0, prepend=np.zeros((1, x.shape[1])))
    return np.clip(deltas, -32768, 32767) * lsb


@dataclass(slots=True)
class ImuErrorsOut:
    specific_force: FloatArray  # (n, 3)
    rate: FloatArray  # (n, 3)
    bias: FloatArray  # (n, 6) turn-on + drift: accel x, y, z, gyro x, y, z


def imu_with_errors(errors: SensorErrors, drawn: DrawnValues, seed: int, t: FloatArray,
                    f_clean: FloatArray, w_clean: FloatArray, speed_mps: FloatArray,
                    wheel_radius_m: float) -> ImuErrorsOut:
    rng = _streams(seed)
    n = t.size
    dt = float(t[1] - t[0])
    gyro_bias = drawn.gyro_bias_rad_s[None, :] + _gauss_markov(
        rng[_S_GYRO_DRIFT], n, errors.gyro_drift_deg_h * _DEG_H, errors.gyro_drift_tau_s, dt)
    accel_bias = drawn.accel_bias_mps2[None, :] + _gauss_markov(
        rng[_S_ACCEL_DRIFT], n, errors.accel_drift_mps2, errors.accel_drift_tau_s, dt)
    # White noise of an interval average: density / sqrt(dt).
    w_white = rng[_S_GYRO_WHITE].normal(
        0.0, errors.gyro_arw_deg_sqrt_h * _DEG_SQRT_H / np.sqrt(dt), (n, 3))
    f_white = rng[_S_ACCEL_WHITE].normal(
        0.0, errors.accel_vrw_mps_sqrt_h * _MPS_SQRT_H / np.sqrt(dt), (n, 3))

    # Engine: rpm rises with speed; tones at crank (1x) and firing (2x) frequency.
    vib = rng[_S_VIBRATION]
    rpm = np.minimum(errors.engine_idle_rpm + errors.engine_rpm_per_mps * speed_mps,
                     errors.engine_max_rpm)
    crank_hz = rpm / 60.0
    level = rpm / errors.engine_idle_rpm
    crank_phase = 2.0 * np.pi * np.cumsum(crank_hz) * dt
    nyquist = 0.5 / dt

    def tones(amplitudes: tuple[float, float, float]) -> FloatArray:
        out = np.zeros((n, 3))
        if not any(amplitudes):
            return out
        for order, scale in ((2.0, 1.0), (1.0, errors.engine_crank_ratio)):
            # Above ~0.9 Nyquist the IMU's anti-alias filter is assumed to remove the tone.
            passed = (order * crank_hz < 0.9 * nyquist) * level * scale
            phase0 = vib.uniform(0.0, 2.0 * np.pi, 3)
            out += (np.asarray(amplitudes)[None, :] * passed[:, None]
                    * np.sin(order * crank_phase[:, None] + phase0[None, :]))
        return out

    f_vib = tones(errors.engine_accel_mps2)
    w_vib = tones(errors.engine_gyro_rad_s)

    road = rng[_S_ROAD]
    wheel_phase = np.cumsum(speed_mps) * dt / wheel_radius_m
    phase0 = road.uniform(0.0, 2.0 * np.pi, 3)
    tone = np.sin(wheel_phase[:, None] + phase0[None, :]) * speed_mps[:, None]
    f_vib += tone * np.asarray(errors.road_tone_mps2_per_mps)[None, :]
    f_vib += (road.normal(0.0, 1.0, (n, 3)) * speed_mps[:, None]
              * np.asarray(errors.road_noise_mps2_per_mps)[None, :])
    w_vib += (road.normal(0.0, 1.0, (n, 3)) * speed_mps[:, None]
              * np.asarray(errors.road_gyro_rad_s_per_mps)[None, :])

    f = f_clean + accel_bias + f_white + f_vib
    w = w_clean + gyro_bias + w_white + w_vib
    if errors.quantise:
        f = _quantise_carry(f, errors.accel_lsb_mps2)
        w = _quantise_carry(w, errors.gyro_lsb_rad_s)
    return ImuErrorsOut(specific_force=f, rate=w, bias=np.hstack([accel_bias, gyro_bias]))


def yaw_gyro_with_errors(errors: SensorErrors, drawn: DrawnValues, seed: int,
                         rate_clean: FloatArray, dt: float) -> FloatArray:
    rng = _streams(seed)[_S_KVH_WHITE]
    white = rng.normal(0.0, errors.yaw_gyro_arw_deg_sqrt_h * _DEG_SQRT_H / np.sqrt(dt),
                       rate_clean.size)
    rate = rate_clean + drawn.yaw_gyro_bias_rad_s + white
    if errors.yaw_gyro_lsb_rad_s > 0.0:
        rate = np.round(rate / errors.yaw_gyro_lsb_rad_s) * errors.yaw_gyro_lsb_rad_s
    return np.asarray(rate)


def slip_angle_rad(episodes: tuple[SlipEpisode, ...], wheel: str, t: FloatArray,
                   speed_mps: FloatArray, radius_m: float) -> FloatArray:
    """Extra wheel rotation (rad) accumulated by slip episodes, at times ``t``."""
    extra = np.zeros_like(t)
    dt = float(t[1] - t[0])
    edge = 0.2
    for ep in episodes:
        if ep.wheel not in (wheel, "both"):
            continue
        rise = np.clip((t - ep.start_s) / edge, 0.0, 1.0)
        fall = np.clip((ep.start_s + ep.duration_s - t) / edge, 0.0, 1.0)
        window = 0.5 - 0.5 * np.cos(np.pi * np.minimum(rise, fall))
        extra += np.cumsum(window * ep.slip_ratio * speed_mps) * dt / radius_m
    return extra
