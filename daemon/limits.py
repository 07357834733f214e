"""Physical bounds of the vehicle and sensors tables, shared by the configuration and meta.toml.

The tables are fusion's own dataclasses (``fusion.dataset.VehicleGeometry`` / ``SensorSpecs``);
fusion keeps no validation rules, so they live here, once, and ``daemon.config`` and
``daemon.dataset_files`` both apply them. The bounds are wide (any ground vehicle, any IMU a
truck could carry) but finite: a value outside them is a typo or an attack, and letting it
through ends later in a singular matrix, an overflow or a pose kilometres off.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from daemon.schema import SchemaError, check_bounds
from fusion.dataset import Origin, SensorSpecs, VehicleGeometry

# The schema's metadata keys: "min" / "max" inclusive, "gt" an exclusive lower bound.
Bound = dict[str, float]

VEHICLE_BOUNDS: Mapping[str, Bound] = {
    "wheel_radius_m": {"min": 0.05, "max": 2.0},
    "rear_track_m": {"min": 0.2, "max": 5.0},
    "imu_forward_m": {"min": -15.0, "max": 15.0},
    "imu_right_m": {"min": -5.0, "max": 5.0},
    "imu_down_m": {"min": -5.0, "max": 5.0},
    "ticks_per_rev": {"min": 1, "max": 1 << 24},
    "max_speed_mps": {"gt": 0.0, "max": 100.0},
    "max_accel_mps2": {"gt": 0.0, "max": 100.0},
    "nhc_lateral_std_mps": {"gt": 0.0, "max": 10.0},
    "nhc_vertical_std_mps": {"gt": 0.0, "max": 10.0},
}

# Rates: the range of devices a truck carries (a 200 Hz DMARS, a 1 kHz binary KVH). Noise and
# bias figures: zero (ideal) up to far worse than any navigation sensor. Correlation times
# divide, so they must be positive. Ranges are full scales, from a slow gyro to a shock sensor.
SENSOR_BOUNDS: Mapping[str, Bound] = {
    "imu_rate_hz": {"min": 10.0, "max": 5000.0},
    "gyro_arw_deg_sqrt_h": {"min": 0.0, "max": 100.0},
    "gyro_bias_deg_h": {"min": 0.0, "max": 10000.0},
    "accel_vrw_mps_sqrt_h": {"min": 0.0, "max": 100.0},
    "accel_bias_mps2": {"min": 0.0, "max": 10.0},
    "yaw_gyro_rate_hz": {"min": 1.0, "max": 5000.0},
    "yaw_gyro_arw_deg_sqrt_h": {"min": 0.0, "max": 100.0},
    "yaw_gyro_bias_deg_h": {"min": 0.0, "max": 10000.0},
    "wheel_rate_hz": {"min": 1.0, "max": 2000.0},
    "wheel_radius_rel_std": {"min": 0.0, "max": 0.5},
    "gyro_bias_drift_deg_h": {"min": 0.0, "max": 10000.0},
    "gyro_bias_drift_tau_s": {"gt": 0.0, "max": 1e6},
    "accel_bias_drift_mps2": {"min": 0.0, "max": 10.0},
    "accel_bias_drift_tau_s": {"gt": 0.0, "max": 1e6},
    "wheel_radius_lr_rel_std": {"min": 0.0, "max": 0.5},
    "gyro_range_deg_s": {"min": 1.0, "max": 20000.0},
    "accel_range_mps2": {"min": 1.0, "max": 2000.0},
    "yaw_gyro_range_deg_s": {"min": 1.0, "max": 20000.0},
    "accel_vibration_mps2_sqrt_hz": {"min": 0.0, "max": 10.0},
    "gyro_vibration_rad_s_sqrt_hz": {"min": 0.0, "max": 1.0},
}

ORIGIN_BOUNDS: Mapping[str, Bound] = {
    "latitude_deg": {"min": -90.0, "max": 90.0},
    "longitude_deg": {"min": -180.0, "max": 180.0},
    "height_m": {"min": -1000.0, "max": 10000.0},
}


def check_table(obj: Any, bounds: Mapping[str, Bound], prefix: str) -> None:
    """Every field of dataclass ``obj`` within ``bounds``; a field without a bound is a bug."""
    for f in dataclasses.fields(obj):
        if f.name not in bounds:
            raise SchemaError(f"{prefix}.{f.name}", "has no physical bound (a bug: add one "
                              "to daemon/limits.py)")
        check_bounds(f"{prefix}.{f.name}", getattr(obj, f.name), bounds[f.name])


def check_vehicle(vehicle: VehicleGeometry, prefix: str = "vehicle") -> None:
    check_table(vehicle, VEHICLE_BOUNDS, prefix)


def check_sensors(sensors: SensorSpecs, prefix: str = "sensors") -> None:
    check_table(sensors, SENSOR_BOUNDS, prefix)


def check_origin(origin: Origin, prefix: str = "origin") -> None:
    check_table(origin, ORIGIN_BOUNDS, prefix)
