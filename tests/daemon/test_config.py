"""Configuration: the example passes, every rule fails with the key named, exit 78."""

import ipaddress
import tomllib
from pathlib import Path

import pytest

from daemon.cli import main
from daemon.config import (
    Config,
    ConfigError,
    check_files,
    config_from_dict,
    default_config,
    load_config,
)
from daemon.zenoh_names import parse_endpoint

EXAMPLE = Path(__file__).resolve().parents[2] / "systemd" / "aided-ins.toml"


def _example() -> Config:
    with EXAMPLE.open("rb") as f:
        return config_from_dict(tomllib.load(f), str(EXAMPLE))


def test_example_file_passes_and_sets_truck_values():
    # Every rule but the files: its certificates exist only on the truck.
    cfg = _example()
    assert cfg.devices.imu.port == "/dev/dmars"
    assert cfg.devices.wheels.interface == "socketcan"
    assert cfg.fusion.mcra.frame_s == 3.5
    assert cfg.fusion.mcra.frame_len(cfg.sensors.imu_rate_hz) == 700
    with pytest.raises(ConfigError, match=r"zenoh\.tls\.root_ca_certificate: /etc/aided-ins/"
                       r"tls/ca\.pem: no such file"):
        check_files(cfg, str(EXAMPLE))


def test_example_truck_zenoh_is_locked_down():
    z = _example().zenoh
    hosts = [ipaddress.ip_address(parse_endpoint(e, listen=True).host) for e in z.listen]
    assert hosts and all(h.is_private and not h.is_unspecified and not h.is_loopback
                         for h in hosts)
    assert all(e.startswith("tls/") for e in z.listen) and z.tls.mutual
    assert z.access.enabled and z.access.set_pose_cert_common_names
    assert not z.multicast_scouting
    # The unit lets IP through only to the network the daemon listens on (and this host).
    unit = (EXAMPLE.parent / "aided-ins.service").read_text().splitlines()
    assert "IPAddressDeny=any" in unit
    allowed = next(line for line in unit if line.startswith("IPAddressAllow=")).split("=")[1]
    nets = [ipaddress.ip_network(a) for a in allowed.split() if a != "localhost"]
    assert all(any(h in n for n in nets) for h in hosts)
    assert not any(n.prefixlen == 0 for n in nets)


def test_defaults_run_the_bench():
    cfg = default_config()
    assert cfg.devices.imu.port.startswith("/tmp/aided-ins/")
    assert cfg.devices.wheels.interface == "slcan"
    assert cfg.zenoh.multicast_scouting is False


def test_minimal_file_is_valid():
    assert config_from_dict({"version": 1}).fusion.mode == "extended"


@pytest.mark.parametrize(
    ("data", "key", "rule"),
    [
        ({}, "version", "required value is missing"),
        ({"version": 2}, "version", "must be <= 1"),
        ({"version": 1, "colour": "red"}, "colour", "unknown key"),
        ({"version": 1, "devices": {"imu": {"prot": "/dev/x"}}}, "devices.imu.prot",
         "unknown key"),
        ({"version": 1, "devices": {"imu": {"baudrate": "fast"}}}, "devices.imu.baudrate",
         "must be an integer"),
        ({"version": 1, "devices": {"imu": {"baudrate": 12.5}}}, "devices.imu.baudrate",
         "must be an integer"),
        ({"version": 1, "devices": {"imu": {"preset": "dmars-20"}}}, "devices.imu.preset",
         "must be one of"),
        ({"version": 1, "devices": {"imu": {"port": ""}}}, "devices.imu.port",
         "must not be empty"),
        ({"version": 1, "devices": {"imu": {"mounting_rpy_deg": [0, 0]}}},
         "devices.imu.mounting_rpy_deg", "exactly 3 elements"),
        ({"version": 1, "devices": {"yaw_gyro": {"mode": "X"}}}, "devices.yaw_gyro.mode",
         "must be one of"),
        ({"version": 1, "devices": {"yaw_gyro": {"axis_sign": 0}}},
         "devices.yaw_gyro.axis_sign", "must be 1 or -1"),
        ({"version": 1, "devices": {"wheels": {"enabled": "yes"}}}, "devices.wheels.enabled",
         "must be true or false"),
        ({"version": 1, "vehicle": {"wheel_radius_m": 0.0}}, "vehicle.wheel_radius_m",
         "must be >= 0.05"),
        ({"version": 1, "sensors": {"imu_rate_hz": 0.0}}, "sensors.imu_rate_hz",
         "must be >= 10"),
        ({"version": 1, "sensors": {"gyro_bias_deg_h": -1.0}}, "sensors.gyro_bias_deg_h",
         "must be >= 0"),
        ({"version": 1, "fusion": {"mode": "magic"}}, "fusion.mode", "must be one of"),
        ({"version": 1, "fusion": {"mcra": {"alpha_d": 1.5}}}, "fusion.mcra.alpha_d",
         "must be <= 0.999999"),
        ({"version": 1, "fusion": {"mcra": {"delta": 1.0}}}, "fusion.mcra.delta", "must be > 1"),
        ({"version": 1, "fusion": {"mcra": {"frame_len": 350, "hop": 175}}},
         "fusion.mcra.frame_len", "frame_s = 1.75"),
        ({"version": 1, "fusion": {"mcra": {"frame_s": 0.0}}}, "fusion.mcra.frame_s",
         "must be > 0"),
        ({"version": 1, "sensors": {"imu_rate_hz": 10.0}, "fusion": {"mcra": {"frame_s": 0.2}}},
         "fusion.mcra.frame_s", "at least 4"),
        ({"version": 1, "fusion": {"mcra": {"alpha_s": 0.0}}}, "fusion.mcra.alpha_s",
         "must be > 0"),
        ({"version": 1, "fusion": {"noise_reduction": "wiener"}}, "fusion.noise_reduction",
         "must be one of"),
        ({"version": 1, "fusion": {"alignment_s": float("nan")}}, "fusion.alignment_s",
         "must be finite"),
        ({"version": 1, "initial_pose": {"latitude_deg": 1.0}}, "initial_pose.longitude_deg",
         "required value is missing"),
        ({"version": 1, "initial_pose": {"latitude_deg": 91.0, "longitude_deg": 0.0,
                                         "height_m": 0.0, "heading_deg": 0.0}},
         "initial_pose.latitude_deg", "must be <= 90"),
        ({"version": 1, "zenoh": {"mode": "client"}}, "zenoh.connect", "client mode needs"),
        ({"version": 1, "zenoh": {"listen": "tcp/0.0.0.0:7447"}}, "zenoh.listen",
         "must be an array"),
        ({"version": 1, "zenoh": {"pose_rate_hz": 500.0}}, "zenoh.pose_rate_hz",
         "must be <= sensors.imu_rate_hz"),
        ({"version": 1, "recording": {"max_file_mb": 0}}, "recording.max_file_mb",
         "must be >= 1"),
        ({"version": 1, "logging": {"level": "loud"}}, "logging.level", "must be one of"),
        ({"version": 1, "devices": []}, "devices", "must be a table"),
    ],
)
def test_each_rule_names_key_and_rule(data, key, rule):
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, "test.toml")
    message = str(info.value)
    assert message.startswith(f"test.toml: {key}: "), message
    assert rule in message


def test_unreadable_toml_names_the_place(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("version = 1\n[devices\n")
    with pytest.raises(ConfigError, match=r"bad.toml: not valid TOML: .*line 2"):
        load_config(p)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.toml")


def test_check_config_command_exit_codes(tmp_path, capsys):
    good = tmp_path / "good.toml"
    good.write_text("version = 1\n")
    assert main(["check-config", str(good)]) == 0
    assert "ok" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text("version = 1\n[fusion]\nmode = 'magic'\n")
    assert main(["check-config", str(bad)]) == 78
    err = capsys.readouterr().err
    assert "fusion.mode" in err
    assert err.count("\n") == 1  # one clear message


def test_removed_key_is_explained_or_dropped_for_old_recordings():
    data = {"version": 1, "devices": {"wheels": {"counter_bits": 16}}}
    with pytest.raises(ConfigError, match=r"devices\.wheels\.counter_bits: removed: the DBC"):
        config_from_dict(data)
    assert config_from_dict(data, drop_removed=True).devices.wheels.message
