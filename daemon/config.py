"""The daemon's configuration: one TOML file, validated on load in one place.

Every key has a default that runs the hardware-in-loop bench (fake devices on pseudo-terminals
under /tmp/aided-ins), except ``version``, which a file must state. A bad file gets one message
naming the key and the rule; the command line turns it into exit status 78 (EX_CONFIG), which
the systemd unit does not restart on. ``systemd/aided-ins.toml`` is the commented example.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from daemon import limits
from daemon.schema import SchemaError, build
from daemon.textfile import MIB, TextFileError, read_bytes, read_text
from drivers.presets import IMU_PRESETS, YAW_GYRO_PRESETS
from fusion.dataset import SensorSpecs, VehicleGeometry
from fusion.mcra_params import McraParams

CONFIG_VERSION = 1
BENCH_DIR = "/tmp/aided-ins"
# A configuration is a few kB; the bound keeps /dev/zero or a wrong path from being read whole.
MAX_CONFIG_BYTES = 1 * MIB
# DBCs of whole vehicles run to a few MB; certificates, keys and password files are small.
MAX_DBC_BYTES = 32 * MIB
MAX_SMALL_FILE_BYTES = 1 * MIB
# The longest MCRA frame: its latency (N - 1 samples) is how far the filter runs behind.
MAX_MCRA_FRAME_S = 30.0
MAX_MCRA_FRAME_LEN = 1 << 16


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
    """Where the truck starts (a surveyed point and heading) and how well that is known; the
    four position and heading keys are required here."""

    latitude_deg: float = field(metadata={"min": -90.0, "max": 90.0})
    longitude_deg: float = field(metadata={"min": -180.0, "max": 180.0})
    height_m: float = field(metadata={"min": -1000.0, "max": 10000.0})
    heading_deg: float = field(metadata={"min": -360.0, "max": 360.0})
    # One sigma; also what a set_pose correction is known to.
    position_std_m: float = field(default=0.01, metadata={"gt": 0.0, "max": 1e6})
    heading_std_deg: float = field(default=0.05, metadata={"gt": 0.0, "max": 180.0})


def _bench_pose() -> InitialPose:
    return InitialPose(latitude_deg=1.3483, longitude_deg=103.6831, height_m=-20.0,
                       heading_deg=0.0)


@dataclass(slots=True)
class ZenohTls:
    """Certificates (PEM files) for ``tls/`` and ``quic/`` endpoints."""

    # The CA whose signature a remote's certificate must carry (needed to connect, and to
    # check the connecting side's certificate with ``mutual``).
    root_ca_certificate: str = ""
    # This daemon's certificate and its private key (listening, and connecting with mTLS).
    certificate: str = ""
    private_key: str = ""
    # Mutual TLS: a connecting session must show a certificate signed by the root CA; its
    # common name is what ``zenoh.access.set_pose_cert_common_names`` matches.
    mutual: bool = False
    verify_name_on_connect: bool = True


@dataclass(slots=True)
class ZenohAuth:
    """Zenoh user/password authentication."""

    user: str = ""  # this daemon's own name when it connects (client mode, to a router)
    password_file: str = ""  # a file whose first line is that user's password
    # ``user:password`` lines: who may open a session with this daemon (peer mode).
    dictionary_file: str = ""


@dataclass(slots=True)
class ZenohAccess:
    """Access control built by the daemon from its own keys (see ``daemon.zenoh_io``).

    Enabled: anyone may subscribe to the daemon's keys, query the status and see ``alive``;
    nobody but the daemon may put on ``pose``, ``status`` or the odometry key, hold ``alive``
    or answer for ``status``; only the subjects below may put on ``set_pose``; anything else
    is denied (the daemon routes nothing for others).
    """

    enabled: bool = False
    # Sessions whose TLS certificate (mutual TLS) has one of these common names...
    set_pose_cert_common_names: list[str] = field(default_factory=list)
    # ...or that authenticated with one of these user names.
    set_pose_usernames: list[str] = field(default_factory=list)


@dataclass(slots=True)
class ZenohRos2:
    """ROS 2 over zenoh-bridge-ros2dds: the bridge maps a ROS topic ``/odom`` to the zenoh key
    ``odom`` (the name without its leading slash), under its namespace if it has one."""

    enabled: bool = False
    # The bridge's namespace (its ``namespace`` setting), e.g. "truck1": keys truck1/odom ...
    namespace: str = ""
    odom_topic: str = field(default="/odom", metadata={"nonempty": True})
    tf_topic: str = field(default="/tf", metadata={"nonempty": True})
    map_frame: str = field(default="map", metadata={"nonempty": True})
    odom_frame: str = field(default="odom", metadata={"nonempty": True})
    base_frame: str = field(default="base_link", metadata={"nonempty": True})
    imu_frame: str = field(default="imu_link", metadata={"nonempty": True})


@dataclass(slots=True)
class ZenohSection:
    mode: str = field(default="peer", metadata={"choices": ("peer", "client")})
    listen: list[str] = field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = field(default_factory=list)
    multicast_scouting: bool = False
    # Interface (name or address) multicast scouting uses; "" = the address of the first
    # listen endpoint. Only read when multicast_scouting is on.
    multicast_interface: str = ""
    prefix: str = field(default="truck/nav", metadata={"nonempty": True})
    # Pose publications per second; at most the IMU rate (0 = every IMU sample).
    pose_rate_hz: float = field(default=50.0, metadata={"min": 0.0, "max": 1000.0})
    # nav_msgs/Odometry and tf2_msgs/TFMessage in CDR for zenoh-bridge-ros2dds.
    ros2: ZenohRos2 = field(default_factory=ZenohRos2)
    tls: ZenohTls = field(default_factory=ZenohTls)
    auth: ZenohAuth = field(default_factory=ZenohAuth)
    access: ZenohAccess = field(default_factory=ZenohAccess)


@dataclass(slots=True)
class FoxgloveSection:
    """A Foxglove WebSocket server in the daemon: the recording's channels, live (off by
    default). It has no authentication: bind it to this host or the truck's LAN address."""

    enabled: bool = False
    host: str = field(default="127.0.0.1", metadata={"nonempty": True})  # an IP address here
    port: int = field(default=8765, metadata={"min": 0, "max": 65535})  # 0: any free port


@dataclass(slots=True)
class RecordingSection:
    enabled: bool = True
    directory: str = field(default=f"{BENCH_DIR}/recordings", metadata={"nonempty": True})
    max_file_mb: float = field(default=256.0, metadata={"min": 1.0, "max": 1e6})
    flush_interval_s: float = field(default=1.0, metadata={"gt": 0.0, "max": 1.0})


@dataclass(slots=True)
class StateSection:
    """The navigation state kept across restarts (daemon/state_store.py has the rules)."""

    enabled: bool = True
    directory: str = field(default=f"{BENCH_DIR}/state", metadata={"nonempty": True})
    # How old a saved state may be to be the prior of a restart: while moving (the encoders
    # carry it over the time down), and parked.
    max_moving_age_s: float = field(default=30.0, metadata={"gt": 0.0, "max": 600.0})
    max_parked_age_s: float = field(default=86400.0, metadata={"gt": 0.0, "max": 3.2e7})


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
    state: StateSection = field(default_factory=StateSection)
    foxglove: FoxgloveSection = field(default_factory=FoxgloveSection)
    logging: LoggingSection = field(default_factory=LoggingSection)


# Keys that existed once: a file that still has one gets told why it went.
_REMOVED_KEYS = {
    ("devices", "wheels", "counter_bits"):
        "removed: the DBC defines the tick counters' width (devices.wheels.dbc)",
    ("vehicle", "wheelbase_m"):
        "removed: nothing used it; the rear-wheel kinematics take the rear track "
        "(vehicle.rear_track_m) and the IMU's offset from the rear axle (vehicle.imu_*_m)",
    ("zenoh", "ros2_odometry_key"):
        "removed: [zenoh.ros2] replaces it (enabled, namespace, odom_topic); "
        "zenoh-bridge-ros2dds maps the ROS topic /odom to the key odom, not rt/odom",
}


def _frame_in_samples(data: dict[str, object], drop: bool) -> None:
    """``fusion.mcra.frame_len``/``hop`` (samples) became ``frame_s`` (a duration, so the
    latency does not grow at a slower IMU). A recording made before replays with its frame
    converted at its own IMU rate; a configuration is told the value to write instead."""
    fusion = data.get("fusion")
    mcra = fusion.get("mcra") if isinstance(fusion, dict) else None
    if not isinstance(mcra, dict) or not ({"frame_len", "hop"} & set(mcra)):
        return
    sensors = data.get("sensors")
    rate = sensors.get("imu_rate_hz", 200.0) if isinstance(sensors, dict) else 200.0
    n = mcra.get("frame_len", 700)
    seconds = (n / rate if isinstance(n, int) and not isinstance(n, bool)
               and isinstance(rate, int | float) and rate > 0 else None)
    if not drop:
        key = "frame_len" if "frame_len" in mcra else "hop"
        hint = f" (frame_s = {seconds:g} for these samples)" if seconds is not None else ""
        raise SchemaError(f"fusion.mcra.{key}", "removed: the frame is a duration now, "
                          f"fusion.mcra.frame_s in seconds, the hop half of it{hint}")
    mcra.pop("frame_len", None)
    mcra.pop("hop", None)
    if seconds is not None and "frame_s" not in mcra:
        mcra["frame_s"] = seconds


def _check_removed(data: dict[str, object], drop: bool) -> None:
    _frame_in_samples(data, drop)
    for path, why in _REMOVED_KEYS.items():
        parent: object = data
        for name in path[:-1]:
            parent = parent.get(name) if isinstance(parent, dict) else None
        if isinstance(parent, dict) and path[-1] in parent:
            if not drop:
                raise SchemaError(".".join(path), why)
            del parent[path[-1]]


def _check_mcra(cfg: Config) -> None:
    m, rate = cfg.fusion.mcra, cfg.sensors.imu_rate_hz
    if m.frame_s > MAX_MCRA_FRAME_S:
        raise SchemaError("fusion.mcra.frame_s", f"the frame (the filter's delay) must be <= "
                          f"{MAX_MCRA_FRAME_S:g} s, got {m.frame_s:g}")
    samples = m.frame_s * rate
    if samples > MAX_MCRA_FRAME_LEN:
        raise SchemaError("fusion.mcra.frame_s", f"{m.frame_s:g} s at sensors.imu_rate_hz "
                          f"{rate:g} are {samples:.0f} samples, at most {MAX_MCRA_FRAME_LEN}")
    try:
        m.frame_len(rate)
    except ValueError as exc:
        raise SchemaError("fusion.mcra.frame_s", f"{exc} (sensors.imu_rate_hz)") from None
    if m.low_cut_hz >= rate / 2:
        raise SchemaError("fusion.mcra.low_cut_hz", f"must be below the IMU's Nyquist "
                          f"frequency {rate / 2:g} Hz, got {m.low_cut_hz}")
    for name, hi in (("L", 10_000), ("delta", 1000.0), ("reference_hop_s", 60.0),
                     ("low_cut_hz", 100.0)):
        value = getattr(m, name)
        if value > hi:
            raise SchemaError(f"fusion.mcra.{name}", f"must be <= {hi}, got {value}")


def _check_wheels(cfg: Config) -> None:
    w = cfg.devices.wheels
    if not w.enabled:
        return
    from can.interfaces import VALID_INTERFACES

    if w.interface not in VALID_INTERFACES:
        raise SchemaError("devices.wheels.interface", f"python-can has no interface "
                          f"{w.interface!r}; it has {', '.join(sorted(VALID_INTERFACES))}")


def _check_cross_rules(cfg: Config) -> None:
    limits.check_vehicle(cfg.vehicle, "vehicle")
    limits.check_sensors(cfg.sensors, "sensors")
    if cfg.devices.yaw_gyro.axis_sign == 0:
        raise SchemaError("devices.yaw_gyro.axis_sign", "must be 1 or -1")
    _check_wheels(cfg)
    _check_mcra(cfg)
    if cfg.zenoh.pose_rate_hz > cfg.sensors.imu_rate_hz:
        raise SchemaError("zenoh.pose_rate_hz",
                          f"must be <= sensors.imu_rate_hz ({cfg.sensors.imu_rate_hz})")
    from daemon.zenoh_config import check_zenoh

    check_zenoh(cfg.zenoh)
    _check_foxglove(cfg.foxglove)


def _check_foxglove(f: FoxgloveSection) -> None:
    import ipaddress

    try:
        address = ipaddress.ip_address(f.host)
    except ValueError:
        raise SchemaError("foxglove.host", f"must be an IP address of this host, got "
                          f"{f.host!r}") from None
    if address.is_unspecified:
        raise SchemaError("foxglove.host", f"{f.host!r} would listen on every network; give "
                          "this host's address on the one it serves (127.0.0.1 or the LAN's)")


def config_from_dict(data: dict[str, object], source: str = "<config>", *,
                     drop_removed: bool = False) -> Config:
    """Validate parsed TOML: every rule that needs no file but the configuration itself.

    ``drop_removed``: ignore keys that were removed (a recording made before keeps replaying).
    """
    try:
        _check_removed(data, drop_removed)
        cfg = build(Config, data)
        _check_cross_rules(cfg)
    except SchemaError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    return cfg


def check_files(cfg: Config, source: str = "<config>") -> None:
    """The files the configuration names: the DBC, certificates, password files."""
    from daemon.zenoh_config import check_zenoh_files

    try:
        if cfg.devices.wheels.enabled:
            check_dbc(cfg.devices.wheels)
        check_zenoh_files(cfg.zenoh)
    except SchemaError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def check_dbc(w: WheelDevice) -> None:
    """Load the DBC as the wheel reader will, naming the key of whatever is wrong."""
    from cantools.database.can import Database

    from drivers.wheels_can import WheelCodec, WheelSignals, default_dbc_path

    key = "devices.wheels.dbc"
    path = Path(w.dbc) if w.dbc else default_dbc_path()
    try:
        # cantools reads DBCs as cp1252 (the format's customary encoding); so does this.
        text = read_text(path, MAX_DBC_BYTES, encoding="cp1252")
    except TextFileError as exc:
        raise SchemaError(key, str(exc)) from exc
    db = Database()
    try:
        db.add_dbc_string(text)
    except Exception as exc:  # cantools raises parser-specific types for a bad file
        raise SchemaError(key, f"{path}: not a DBC cantools can read: "
                          f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                          ) from exc
    names = [m.name for m in db.messages]
    if w.message not in names:
        raise SchemaError("devices.wheels.message", f"{path} has no message {w.message!r} "
                          f"(it has {', '.join(names) or 'none'})")
    signals = {s.name for s in db.get_message_by_name(w.message).signals}
    for name in ("left_signal", "right_signal"):
        signal = getattr(w, name)
        if signal not in signals:
            raise SchemaError(f"devices.wheels.{name}", f"message {w.message} in {path} has "
                              f"no signal {signal!r} (it has {', '.join(sorted(signals))})")
    try:
        WheelCodec(path, WheelSignals(message=w.message, left_ticks=w.left_signal,
                                      right_ticks=w.right_signal))
    except Exception as exc:  # the codec's own rules (unsigned counters, checksum byte, ...)
        raise SchemaError(key, f"{path}: {exc}") from exc


def load_config_text(path: Path) -> tuple[Config, str]:
    """Read and validate ``path`` and the files it names; the text is kept for recordings."""
    try:
        text = read_text(path, MAX_CONFIG_BYTES)
    except TextFileError as exc:
        raise ConfigError(str(exc)) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    cfg = config_from_dict(data, str(path))
    check_files(cfg, str(path))
    return cfg, text


def load_config(path: Path) -> Config:
    """Read and validate ``path``; raises :class:`ConfigError` with one clear message."""
    return load_config_text(path)[0]


def read_small_file(key: str, path: str) -> bytes:
    """A certificate, key or password file named by ``key``, bounded in size."""
    try:
        return read_bytes(Path(path), MAX_SMALL_FILE_BYTES)
    except TextFileError as exc:
        raise SchemaError(key, str(exc)) from exc


def default_config() -> Config:
    """The built-in default: the bench."""
    return Config(version=CONFIG_VERSION)
