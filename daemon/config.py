"""The daemon's configuration: one TOML file, validated on load in one place.

Every key has a default that runs the hardware-in-loop bench (fake devices on pseudo-terminals
under /tmp/aided-ins), except ``version``, which a file must state. A bad file gets one message
naming the key and the rule; the command line turns it into exit status 78 (EX_CONFIG), which
the systemd unit does not restart on. ``systemd/aided-ins.toml`` is the commented example.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from daemon.schema import SchemaError, build
from drivers.presets import IMU_PRESETS, YAW_GYRO_PRESETS
from fusion.dataset import SensorSpecs, VehicleGeometry
from fusion.mcra import McraParams

CONFIG_VERSION = 1
BENCH_DIR = "/tmp/aided-ins"


class ConfigError(ValueError):
    """The configuration is unusable; the message names the file, the key and the rule."""


@dataclass(slots=True)
class ImuDevice:
    """The DMARS-I (or any layout preset) on a serial port."""

    enabled: bool = True
    preset: str = field(default=IMU_PRESETS[0], metadata={"choices": IMU_PRESETS})
    port: str = field(default=f"{BENCH_DIR}/dmars", metadata={"nonempty": True})
    baudrate: int = field(default=115200, metadata={"min": 1200, "max": 4_000_000})
    # Device axes -> vehicle FRD as ZYX roll, pitch, yaw in degrees.
    mounting_rpy_deg: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), metadata={"min": -360.0, "max": 360.0})


@dataclass(slots=True)
class YawGyroDevice:
    """The KVH DSP-5000 on a serial port."""

    enabled: bool = True
    preset: str = field(default=YAW_GYRO_PRESETS[0], metadata={"choices": YAW_GYRO_PRESETS})
    port: str = field(default=f"{BENCH_DIR}/kvh", metadata={"nonempty": True})
    baudrate: int = field(default=38400, metadata={"min": 1200, "max": 4_000_000})
    # Output mode commanded at start: R rate, A incremental angle, P integrated angle.
    mode: str = field(default="R", metadata={"choices": ("R", "A", "P")})
    # +1 when the gyro's sensitive axis points down (vehicle z), -1 when mounted upside down.
    axis_sign: int = field(default=1, metadata={"min": -1, "max": 1})


@dataclass(slots=True)
class WheelDevice:
    """The rear-wheel encoder node on CAN, decoded through a DBC."""

    enabled: bool = True
    # Any python-can interface: socketcan on the truck; slcan, virtual or udp_multicast on a bench.
    interface: str = field(default="slcan", metadata={"nonempty": True})
    channel: str = field(default=f"{BENCH_DIR}/wheels", metadata={"nonempty": True})
    bitrate: int = field(default=500_000, metadata={"min": 10_000, "max": 8_000_000})
    dbc: str = ""  # empty: the DBC shipped with the package
    message: str = field(default="REAR_WHEEL_TICKS", metadata={"nonempty": True})
    left_signal: str = field(default="RL_TICKS", metadata={"nonempty": True})
    right_signal: str = field(default="RR_TICKS", metadata={"nonempty": True})
    counter_bits: int = field(default=16, metadata={"min": 8, "max": 32})


@dataclass(slots=True)
class Devices:
    imu: ImuDevice = field(default_factory=ImuDevice)
    yaw_gyro: YawGyroDevice = field(default_factory=YawGyroDevice)
    wheels: WheelDevice = field(default_factory=WheelDevice)


@dataclass(slots=True)
class FusionSection:
    mode: str = field(default="extended", metadata={"choices": ("paper", "extended")})
    # "mcra": the filter runs on MCRA-reduced accelerometers (DESIGN 4.1); "none": raw.
    noise_reduction: str = field(default="mcra", metadata={"choices": ("mcra", "none")})
    # The paper's symbols and defaults, with delta calibrated (fusion/mcra.py documents each).
    mcra: McraParams = field(default_factory=McraParams)
    # Stationary alignment before navigating starts.
    alignment_s: float = field(default=60.0, metadata={"gt": 0.0, "max": 3600.0})


@dataclass(slots=True)
class InitialPose:
    """Where the truck starts (a surveyed point and heading); every key is required here."""

    latitude_deg: float = field(metadata={"min": -90.0, "max": 90.0})
    longitude_deg: float = field(metadata={"min": -180.0, "max": 180.0})
    height_m: float = field(metadata={"min": -1000.0, "max": 10000.0})
    heading_deg: float = field(metadata={"min": -360.0, "max": 360.0})


def _bench_pose() -> InitialPose:
    return InitialPose(latitude_deg=1.3483, longitude_deg=103.6831, height_m=-20.0,
                       heading_deg=0.0)


@dataclass(slots=True)
class ZenohSection:
    mode: str = field(default="peer", metadata={"choices": ("peer", "client")})
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = field(default_factory=list)
    multicast_scouting: bool = False
    prefix: str = field(default="truck/nav", metadata={"nonempty": True})
    # Pose publications per second; at most the IMU rate (0 = every IMU sample).
    pose_rate_hz: float = field(default=50.0, metadata={"min": 0.0, "max": 1000.0})
    # Key for nav_msgs/Odometry in CDR for zenoh-bridge-ros2dds; empty = off.
    ros2_odometry_key: str = ""


@dataclass(slots=True)
class RecordingSection:
    enabled: bool = True
    directory: str = field(default=f"{BENCH_DIR}/recordings", metadata={"nonempty": True})
    max_file_mb: float = field(default=256.0, metadata={"gt": 0.0})
    flush_interval_s: float = field(default=1.0, metadata={"gt": 0.0, "max": 1.0})


@dataclass(slots=True)
class LoggingSection:
    level: str = field(default="info",
                       metadata={"choices": ("debug", "info", "warning", "error")})


@dataclass(slots=True)
class Config:
    version: int = field(metadata={"min": CONFIG_VERSION, "max": CONFIG_VERSION})
    devices: Devices = field(default_factory=Devices)
    vehicle: VehicleGeometry = field(default_factory=VehicleGeometry)
    sensors: SensorSpecs = field(default_factory=SensorSpecs)
    fusion: FusionSection = field(default_factory=FusionSection)
    initial_pose: InitialPose = field(default_factory=_bench_pose)
    zenoh: ZenohSection = field(default_factory=ZenohSection)
    recording: RecordingSection = field(default_factory=RecordingSection)
    logging: LoggingSection = field(default_factory=LoggingSection)


# Geometry and datasheet sections reuse the fusion dataclasses; their rules live here.
_SIGNED_GEOMETRY = ("imu_forward_m", "imu_right_m", "imu_down_m")


def _check_cross_rules(cfg: Config) -> None:
    for f in fields(cfg.vehicle):
        value = getattr(cfg.vehicle, f.name)
        if f.name not in _SIGNED_GEOMETRY and value <= 0:
            raise SchemaError(f"vehicle.{f.name}", f"must be > 0, got {value}")
    for f in fields(cfg.sensors):
        value = getattr(cfg.sensors, f.name)
        rule_gt = f.name.endswith("_hz")
        if (rule_gt and value <= 0) or value < 0:
            raise SchemaError(f"sensors.{f.name}", f"must be {'>' if rule_gt else '>='} 0, "
                              f"got {value}")
    if cfg.devices.yaw_gyro.axis_sign == 0:
        raise SchemaError("devices.yaw_gyro.axis_sign", "must be 1 or -1")
    if cfg.zenoh.mode == "client" and not cfg.zenoh.connect:
        raise SchemaError("zenoh.connect", "client mode needs at least one router endpoint")
    if cfg.zenoh.pose_rate_hz > cfg.sensors.imu_rate_hz:
        raise SchemaError("zenoh.pose_rate_hz",
                          f"must be <= sensors.imu_rate_hz ({cfg.sensors.imu_rate_hz})")


def config_from_dict(data: dict[str, object], source: str = "<config>") -> Config:
    try:
        cfg = build(Config, data)
        _check_cross_rules(cfg)
    except SchemaError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return cfg


def load_config(path: Path) -> Config:
    """Read and validate ``path``; raises :class:`ConfigError` with one clear message."""
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as exc:
        raise ConfigError(f"{path}: no such file") from exc
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return config_from_dict(data, str(path))


def default_config() -> Config:
    """The built-in default: the bench."""
    return Config(version=CONFIG_VERSION)
