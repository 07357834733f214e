"""Sample and estimate types: the input and output vocabulary of the fusion core.

Every sample carries ``t``: seconds on the host monotonic clock at which it was *measured*
(transports remove transport delay where the device gives a counter). Axes are vehicle FRD
(x forward, y right, z down) once the mounting rotation is applied; codecs emit device axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


@dataclass(slots=True, frozen=True)
class ImuSample:
    """One IMU measurement.

    ``ax, ay, az``: specific force in m/s²; ``gx, gy, gz``: angular rate in rad/s.
    ``status``: the device status byte (0 where the device has none); ``counter``: the device's
    own sample counter (DMARS ticks at 200 Hz, KVH-format sequence), or -1 where it has none.
    """

    t: float
    ax: float
    ay: float
    az: float
    gx: float
    gy: float
    gz: float
    status: int = 0
    counter: int = -1


@dataclass(slots=True, frozen=True)
class YawGyroSample:
    """One single-axis (KVH) gyro measurement about the vehicle z axis (down).

    ``rate_rad_s``: angular rate in rad/s, positive turning right (clockwise seen from above).
    ``valid``: the device's built-in-test bit; an invalid sample must not aid the filter.
    """

    t: float
    rate_rad_s: float
    valid: bool = True


@dataclass(slots=True, frozen=True)
class WheelSample:
    """Rear-wheel angular speeds in rad/s (positive rolling forward), from the encoder ticks.

    ``valid`` is false when either wheel's delta could not be formed (counter gap, invalid bit).
    ``left_ticks``, ``right_ticks``: the encoders' raw cumulative counters as the frame carried
    them (modulo ``tick_modulus``; -1 and 0 where the source has none, e.g. a dataset). They
    survive a restart of the daemon, so the distance driven while it was down can be recovered.
    """

    t: float
    left_rad_s: float
    right_rad_s: float
    valid: bool = True
    left_ticks: int = -1
    right_ticks: int = -1
    tick_modulus: int = 0


class NavState(StrEnum):
    """What the navigation solution can claim (published in every pose and status)."""

    INITIALIZING = "initializing"
    ALIGNING = "aligning"
    NAVIGATING = "navigating"
    DEGRADED = "degraded"
    LOST = "lost"


@dataclass(slots=True, frozen=True)
class Estimate:
    """The navigation solution at time ``t`` (s, host monotonic).

    Position: ``north_m, east_m, down_m`` about the configured origin, and geodetic
    ``latitude_rad, longitude_rad, height_m`` (WGS-84). Velocity NED ``vn, ve, vd`` in m/s.
    Attitude body (FRD) -> NED as quaternion ``qw, qx, qy, qz`` and ZYX Euler angles
    ``roll_rad, pitch_rad, yaw_rad``. One-sigma standard deviations of each position
    (m), velocity (m/s) and attitude (rad) component. ``rate_*_rad_s``: the body's angular rate
    (FRD, rad/s: the newest gyro sample less the estimated biases, Earth rate included) and
    ``std_rate_rad_s`` its one sigma per axis (gyro noise at the sample rate and the bias's
    uncertainty).
    """

    t: float
    north_m: float
    east_m: float
    down_m: float
    latitude_rad: float
    longitude_rad: float
    height_m: float
    vn: float
    ve: float
    vd: float
    qw: float
    qx: float
    qy: float
    qz: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    std_north_m: float
    std_east_m: float
    std_down_m: float
    std_vn: float
    std_ve: float
    std_vd: float
    std_roll_rad: float
    std_pitch_rad: float
    std_yaw_rad: float
    state: NavState = NavState.NAVIGATING
    rate_x_rad_s: float = 0.0
    rate_y_rad_s: float = 0.0
    rate_z_rad_s: float = 0.0
    std_rate_rad_s: float = 0.0
