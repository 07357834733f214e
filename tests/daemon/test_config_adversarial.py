"""Inputs the configuration was not written for: each gets exit 78 and one message naming the
key (or file:line), from ``check-config`` and from ``run`` alike, before anything is opened."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from daemon.cli import main
from drivers.wheels_can import default_dbc_path

ROOT = Path(__file__).resolve().parents[2]
BASE = "version = 1\n[recording]\nenabled = false\n"

Case = Callable[[Path], tuple[Path, str]]


def _toml(body: str) -> Case:
    def make(tmp: Path) -> tuple[Path, str]:
        p = tmp / "aided-ins.toml"
        p.write_text(BASE + body.replace("TMP", str(tmp)), encoding="utf-8")
        return p, ""
    return make


def _raw(data: bytes) -> Case:
    def make(tmp: Path) -> tuple[Path, str]:
        p = tmp / "aided-ins.toml"
        p.write_bytes(data)
        return p, ""
    return make


def _dev_zero(tmp: Path) -> tuple[Path, str]:
    return Path("/dev/zero"), ""


def _huge(tmp: Path) -> tuple[Path, str]:
    p = tmp / "aided-ins.toml"
    with p.open("w") as f:
        f.write("version = 1\n")
        f.write(("# " + "x" * 98 + "\n") * 25_000)  # 2.5 MB of comments
    return p, ""


def _with_dbc(text: str, body: str) -> Case:
    def make(tmp: Path) -> tuple[Path, str]:
        (tmp / "truck.dbc").write_text(text, encoding="cp1252")
        return _toml(body)(tmp)
    return make


DEFAULT_DBC = default_dbc_path().read_text(encoding="cp1252")

# (id, case, what the one message must contain)
CASES: list[tuple[str, Case, str]] = [
    ("non-utf8", _raw(b"version = 1\n# caf\xe9\n"), "aided-ins.toml:2: byte 0xe9"),
    ("utf16", _raw("version = 1\n".encode("utf-16")), "aided-ins.toml:1: byte 0xff"),
    ("dev-zero", _dev_zero, "/dev/zero: larger than the 1 MiB allowed"),
    ("huge-file", _huge, "larger than the 1 MiB allowed"),
    ("nul-in-toml", _raw(b"version = 1\x00\n"), "not valid TOML"),
    ("endpoint-shape", _toml("[zenoh]\nlisten = ['foo']\n"), "zenoh.listen[0]: 'foo'"),
    ("endpoint-no-port", _toml("[zenoh]\nlisten = ['tcp/127.0.0.1']\n"), "zenoh.listen[0]"),
    ("endpoint-port-range", _toml("[zenoh]\nlisten = ['tcp/127.0.0.1:99999']\n"),
     "zenoh.listen[0]"),
    ("endpoint-bad-ipv4", _toml("[zenoh]\nlisten = ['tcp/256.1.1.1:7447']\n"),
     "zenoh.listen[0]"),
    ("endpoint-protocol", _toml("[zenoh]\nlisten = ['xyz/127.0.0.1:7447']\n"),
     "zenoh.listen[0]"),
    ("endpoint-unbracketed-ipv6", _toml("[zenoh]\nlisten = ['tcp/::1:7447']\n"),
     "zenoh.listen[0]"),
    ("endpoint-twice", _toml("[zenoh]\nlisten = ['tcp/127.0.0.1:7447', 'tcp/127.0.0.1:7447']\n"),
     "zenoh.listen[1]"),
    ("endpoint-any-and-one",
     _toml("[zenoh]\nlisten = ['tcp/0.0.0.0:7447', 'tcp/127.0.0.1:7447']\n"),
     "zenoh.listen[1]"),
    ("endpoint-space", _toml("[zenoh]\nlisten = ['tcp/127.0.0.1:7447 ']\n"),
     "zenoh.listen[0]"),
    ("connect-port-0", _toml("[zenoh]\nmode = 'client'\nconnect = ['tcp/127.0.0.1:0']\n"),
     "zenoh.connect[0]"),
    ("tls-without-certificates", _toml("[zenoh]\nlisten = ['tls/127.0.0.1:7447']\n"),
     "zenoh.tls.certificate"),
    ("quic-client-without-ca",
     _toml("[zenoh]\nmode = 'client'\nconnect = ['quic/127.0.0.1:7447']\n"),
     "zenoh.tls.root_ca_certificate"),
    ("prefix-empty-chunk", _toml("[zenoh]\nprefix = 'truck//nav'\n"), "zenoh.prefix"),
    ("prefix-leading-slash", _toml("[zenoh]\nprefix = '/truck/nav'\n"), "zenoh.prefix"),
    ("prefix-dollar", _toml("[zenoh]\nprefix = 'truck/$nav'\n"), "zenoh.prefix"),
    ("prefix-wildcard", _toml("[zenoh]\nprefix = 'truck/*'\n"), "zenoh.prefix"),
    ("prefix-double-wildcard", _toml("[zenoh]\nprefix = 'truck/**'\n"), "zenoh.prefix"),
    ("prefix-dsl-wildcard", _toml("[zenoh]\nprefix = 'truck/n$*'\n"), "zenoh.prefix"),
    ("prefix-nul", _toml("[zenoh]\nprefix = \"truck/nav\\u0000x\"\n"), "zenoh.prefix"),
    ("prefix-admin-space", _toml("[zenoh]\nprefix = '@/nav'\n"), "zenoh.prefix"),
    ("ros2-key-removed", _toml("[zenoh]\nros2_odometry_key = 'rt/odom'\n"),
     "zenoh.ros2_odometry_key"),
    ("ros2-topic-wildcard", _toml("[zenoh.ros2]\nenabled = true\nodom_topic = '/o*'\n"),
     "zenoh.ros2.odom_topic"),
    ("ros2-topic-relative", _toml("[zenoh.ros2]\nodom_topic = 'odom'\n"),
     "zenoh.ros2.odom_topic"),
    ("ros2-key-is-pose", _toml("[zenoh]\nprefix = 'a'\n[zenoh.ros2]\nenabled = true\n"
                                "odom_topic = '/a/pose'\n"), "zenoh.ros2.odom_topic"),
    ("ros2-same-topics", _toml("[zenoh.ros2]\nenabled = true\ntf_topic = '/odom'\n"),
     "zenoh.ros2.tf_topic"),
    ("ros2-same-frames", _toml("[zenoh.ros2]\nodom_frame = 'map'\n"), "zenoh.ros2"),
    ("foxglove-any-address", _toml("[foxglove]\nenabled = true\nhost = '0.0.0.0'\n"),
     "foxglove.host"),
    ("foxglove-host-name", _toml("[foxglove]\nhost = 'example.com'\n"), "foxglove.host"),
    ("scouting-any-address", _toml("[zenoh]\nlisten = ['tcp/0.0.0.0:7447']\n"
                                   "multicast_scouting = true\n"), "zenoh.multicast_interface"),
    ("access-in-client-mode", _toml("[zenoh]\nmode = 'client'\n"
                                    "connect = ['tcp/127.0.0.1:7447']\n"
                                    "[zenoh.access]\nenabled = true\n"), "zenoh.access.enabled"),
    ("access-cn-over-tcp", _toml("[zenoh.access]\nenabled = true\n"
                                 "set_pose_cert_common_names = ['ops']\n"),
     "zenoh.access.set_pose_cert_common_names"),
    ("access-subjects-but-off", _toml("[zenoh.access]\nset_pose_usernames = ['ops']\n"),
     "zenoh.access.enabled"),
    ("access-users-without-dictionary", _toml("[zenoh.access]\nenabled = true\n"
                                              "set_pose_usernames = ['ops']\n"),
     "zenoh.access.set_pose_usernames"),
    ("auth-dictionary-missing", _toml("[zenoh.auth]\ndictionary_file = 'TMP/nope.txt'\n"),
     "zenoh.auth.dictionary_file: TMP/nope.txt: no such file"),
    ("dbc-missing", _toml("[devices.wheels]\ndbc = 'TMP/nope.dbc'\n"),
     "devices.wheels.dbc: TMP/nope.dbc: no such file"),
    ("dbc-unparseable", _with_dbc("this is not a DBC\n", "[devices.wheels]\n"
                                  "dbc = 'TMP/truck.dbc'\n"), "devices.wheels.dbc: "),
    ("dbc-no-message", _toml("[devices.wheels]\nmessage = 'NO_SUCH_MSG'\n"),
     "devices.wheels.message: "),
    ("dbc-no-signal", _toml("[devices.wheels]\nleft_signal = 'NO_SUCH_SIGNAL'\n"),
     "devices.wheels.left_signal: "),
    ("dbc-own-file-no-signal",
     _with_dbc(DEFAULT_DBC.replace("RR_TICKS", "RR_COUNT"),
               "[devices.wheels]\ndbc = 'TMP/truck.dbc'\n"), "devices.wheels.right_signal: "),
    ("can-interface", _toml("[devices.wheels]\ninterface = 'nosuchcan'\n"),
     "devices.wheels.interface: python-can has no interface 'nosuchcan'"),
    ("wheelbase-removed", _toml("[vehicle]\nwheelbase_m = 3.2\n"),
     "vehicle.wheelbase_m: removed"),
    ("counter-bits-removed", _toml("[devices.wheels]\ncounter_bits = 16\n"),
     "devices.wheels.counter_bits: removed"),
    ("imu-rate-absurd", _toml("[sensors]\nimu_rate_hz = 1e300\n"), "sensors.imu_rate_hz"),
    ("yaw-rate-zero", _toml("[sensors]\nyaw_gyro_rate_hz = 0.0\n"), "sensors.yaw_gyro_rate_hz"),
    ("bias-absurd", _toml("[sensors]\ngyro_bias_deg_h = 1e308\n"), "sensors.gyro_bias_deg_h"),
    ("tau-zero", _toml("[sensors]\ngyro_bias_drift_tau_s = 0.0\n"),
     "sensors.gyro_bias_drift_tau_s"),
    ("frame-huge", _toml("[fusion.mcra]\nframe_s = 1e9\n"), "fusion.mcra.frame_s"),
    ("frame-too-long-in-time", _toml("[fusion.mcra]\nframe_s = 100.0\n"),
     "fusion.mcra.frame_s"),
    ("frame-too-many-samples", _toml("[sensors]\nimu_rate_hz = 5000.0\n"
                                     "[fusion.mcra]\nframe_s = 20.0\n"), "fusion.mcra.frame_s"),
    ("frame-in-samples", _toml("[fusion.mcra]\nframe_len = 700\nhop = 350\n"),
     "fusion.mcra.frame_len"),
    ("low-cut-above-nyquist", _toml("[fusion.mcra]\nlow_cut_hz = 150.0\n"),
     "fusion.mcra.low_cut_hz"),
    ("wheel-radius-zero", _toml("[vehicle]\nwheel_radius_m = 0.0\n"), "vehicle.wheel_radius_m"),
    ("track-negative", _toml("[vehicle]\nrear_track_m = -1.6\n"), "vehicle.rear_track_m"),
    ("top-speed-absurd", _toml("[vehicle]\nmax_speed_mps = 1e9\n"), "vehicle.max_speed_mps"),
    ("port-nul", _toml("[devices.imu]\nport = \"/dev/dm\\u0000ars\"\n"), "devices.imu.port"),
]


@pytest.fixture(params=CASES, ids=[c[0] for c in CASES])
def bad_config(request: pytest.FixtureRequest, tmp_path: Path) -> tuple[Path, str]:
    _, make, expected = request.param
    path, _ = make(tmp_path)
    return path, expected.replace("TMP", str(tmp_path))


def test_check_config_names_the_key(bad_config: tuple[Path, str],
                                    capsys: pytest.CaptureFixture[str]) -> None:
    path, expected = bad_config
    assert main(["check-config", str(path)]) == 78
    err = capsys.readouterr().err
    assert err.startswith("aided-ins: configuration error: "), err
    assert err.count("\n") == 1, err  # one message, no traceback
    assert expected in err, err


class _MustNotStart:
    def __init__(self, *args: object, **kwargs: object) -> None:
        raise AssertionError("run accepted the configuration and built the service")


def test_run_refuses_the_same_before_starting(bad_config: tuple[Path, str],
                                              monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    # In-process (a subprocess per case costs ~2 s); a configuration that got through would
    # reach the service, which fails the test instead of starting a daemon.
    import daemon.service

    monkeypatch.setattr(daemon.service, "Service", _MustNotStart)
    path, expected = bad_config
    assert main(["run", "--config", str(path)]) == 78
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err


@pytest.mark.parametrize("case", ["non-utf8", "dev-zero", "endpoint-port-range",
                                  "tls-without-certificates", "dbc-no-signal",
                                  "imu-rate-absurd"])
def test_run_process_exits_78(case: str, tmp_path: Path) -> None:
    # The real command in its own process, for a few of the cases above.
    _, make, expected = next(c for c in CASES if c[0] == case)
    path, _ = make(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "daemon", "run", "--config", str(path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 78, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and expected.replace("TMP", str(tmp_path)) in lines[0], proc.stderr


def test_the_cases_cover_every_class() -> None:
    # The brief's classes of adversarial input, each with at least one case above.
    ids = {c[0] for c in CASES}
    for wanted in ("non-utf8", "utf16", "dev-zero", "huge-file", "endpoint-shape",
                   "prefix-empty-chunk", "prefix-leading-slash", "prefix-dollar",
                   "prefix-wildcard", "prefix-nul", "ros2-topic-wildcard",
                   "tls-without-certificates", "dbc-missing", "dbc-unparseable",
                   "dbc-no-message", "dbc-no-signal", "can-interface", "imu-rate-absurd",
                   "frame-huge", "counter-bits-removed"):
        assert wanted in ids


def test_the_guard_catches_an_accepted_configuration(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    # Without this, test_run_refuses_the_same_before_starting could pass for the wrong reason.
    import daemon.service

    monkeypatch.setattr(daemon.service, "Service", _MustNotStart)
    path, _ = _toml("")(tmp_path)
    with pytest.raises(AssertionError, match="built the service"):
        main(["run", "--config", str(path)])
