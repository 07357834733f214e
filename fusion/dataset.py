"""In-memory form of a dataset directory (DESIGN.md section 6): arrays plus metadata.

The arrays are column-major by meaning, one row per sample, ``t`` first:

- ``imu``: shape (n, 7) ``t, ax, ay, az, gx, gy, gz`` (m/s² specific force, rad/s; vehicle FRD)
- ``yaw_gyro``: shape (n, 2) ``t, rate`` (rad/s about vehicle z, positive turning right)
- ``wheels``: shape (n, 3) ``t, left_rad_s, right_rad_s`` (rear wheels)
- ``truth``: shape (n, 10) ``t, north_m, east_m, down_m, vn, ve, vd, roll_deg, pitch_deg,
  yaw_deg`` or None

``meta`` holds only what a datasheet or a tape measure would tell the filter: nominal geometry
and sensor specifications, never the values a simulator drew.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

IMU_COLUMNS = ("t", "ax", "ay", "az", "gx", "gy", "gz")
YAW_GYRO_COLUMNS = ("t", "rate")
WHEELS_COLUMNS = ("t", "left_rad_s", "right_rad_s")
TRUTH_COLUMNS = (
    "t", "north_m", "east_m", "down_m", "vn", "ve", "vd", "roll_deg", "pitch_deg", "yaw_deg",
)


@dataclass(slots=True)
class Origin:
    """Geodetic origin of the local NED frame (WGS-84)."""

    latitude_deg: float = 1.3483
    longitude_deg: float = 103.6831
    height_m: float = -20.0


@dataclass(slots=True)
class VehicleGeometry:
    """Nominal vehicle geometry (the tape measure's values).

    ``rear_track_m``: distance between the rear wheels (the paper's L in eq. 21).
    ``imu_forward_m`` / ``imu_right_m``: IMU offset from the rear-axle centre, forward and right
    (the paper's P and Q); ``imu_down_m`` below the axle centre.
    """

    wheel_radius_m: float = 0.36
    rear_track_m: float = 1.6
    imu_forward_m: float = 1.2
    imu_right_m: float = 0.0
    imu_down_m: float = -1.5
    ticks_per_rev: int = 2048
    # The fastest the truck can go (m/s): a wheel speed beyond it is no measurement.
    max_speed_mps: float = 45.0
    # The largest acceleration it can have (braking, cornering; m/s²): what the IMU could
    # have shown during an outage, which bounds the error of bridging it.
    max_accel_mps2: float = 6.0
    # How far the body violates the vehicle constraint (one sigma, m/s): sideways and
    # vertical velocity of the rear-axle centre (tyre scrub, suspension travel, bumps).
    nhc_lateral_std_mps: float = 0.05
    nhc_vertical_std_mps: float = 0.3


@dataclass(slots=True)
class SensorSpecs:
    """Datasheet figures the filter may use (one-sigma, continuous-time densities).

    Gyro angle random walk in deg/sqrt(h), bias (in-run stability) in deg/h; accelerometer
    velocity random walk in m/s/sqrt(h), bias in m/s²; rates in Hz. The ranges (full scale,
    each axis) bound what a device can measure: a value beyond one is not a measurement.
    """

    imu_rate_hz: float = 200.0
    gyro_arw_deg_sqrt_h: float = 0.1
    gyro_bias_deg_h: float = 5.0
    accel_vrw_mps_sqrt_h: float = 0.03
    accel_bias_mps2: float = 0.01
    yaw_gyro_rate_hz: float = 100.0
    yaw_gyro_arw_deg_sqrt_h: float = 0.0667
    yaw_gyro_bias_deg_h: float = 1.0
    wheel_rate_hz: float = 100.0
    wheel_radius_rel_std: float = 0.005
    # Added for the simulator's error models (first-order Gauss-Markov bias drift: one-sigma
    # and correlation time; the left-right wheel radius difference, relative one-sigma).
    gyro_bias_drift_deg_h: float = 1.0
    gyro_bias_drift_tau_s: float = 300.0
    accel_bias_drift_mps2: float = 0.002
    accel_bias_drift_tau_s: float = 300.0
    wheel_radius_lr_rel_std: float = 0.001
    # Measurement ranges: the DMARS frame's full scale (int16 counts of 90/2^15 deg/s and
    # 19.6/2^15 m/s^2) and the DSP-3000 family's documented +-375 deg/s.
    gyro_range_deg_s: float = 90.0
    accel_range_mps2: float = 19.6
    yaw_gyro_range_deg_s: float = 375.0
    # The installed IMU's vibration and what noise reduction leaves of it, as a white
    # acceleration noise density (m/s²/√Hz) beyond the datasheet's velocity random walk.
    accel_vibration_mps2_sqrt_hz: float = 0.002
    # The same for the gyros (rad/s/√Hz): road and engine vibration on the installed IMU.
    gyro_vibration_rad_s_sqrt_hz: float = 1e-4


@dataclass(slots=True)
class DatasetMeta:
    """``meta.toml``: origin, initial heading, stationary alignment span, geometry, specs."""

    origin: Origin = field(default_factory=Origin)
    initial_heading_deg: float = 0.0
    # How well the start pose is known (one sigma): position (m) and heading (deg).
    initial_position_std_m: float = 0.01
    initial_heading_std_deg: float = 0.05
    alignment_start_s: float = 0.0
    alignment_end_s: float = 0.0
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    sensors: SensorSpecs = field(default_factory=SensorSpecs)
    scenario: str = ""
    seed: int = 0


FloatArray = NDArray[np.float64]


@dataclass(slots=True)
class Dataset:
    """One run: sensor streams (and truth where known) with their metadata."""

    imu: FloatArray
    yaw_gyro: FloatArray
    wheels: FloatArray
    meta: DatasetMeta = field(default_factory=DatasetMeta)
    truth: FloatArray | None = None

# ``poses.csv`` written by replay: the truth columns plus one-sigma standard deviations.
POSES_COLUMNS = (
    *TRUTH_COLUMNS,
    "std_north_m", "std_east_m", "std_down_m", "std_vn", "std_ve", "std_vd",
    "std_roll_deg", "std_pitch_deg", "std_yaw_deg",
)
