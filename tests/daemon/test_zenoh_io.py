"""Zenoh face of the daemon over loopback (scouting off), pose JSON and ROS 2 CDR encoding."""

from __future__ import annotations

import json
import math
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from daemon.messages import SetPose, parse_set_pose  # noqa: E402
from daemon.pose_json import decode_pose, encode_pose, estimate_from_pose, pose_dict  # noqa: E402
from daemon.ros2_cdr import odometry_cdr  # noqa: E402
from daemon.zenoh_io import NavZenoh, open_session, status_from_reply  # noqa: E402
from fusion.measurements import Estimate, NavState  # noqa: E402
from tests.fusion.oracles import euler_to_quat  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def make_estimate(t: float = 12.5, yaw_deg: float = 30.0, state: NavState = NavState.NAVIGATING
                  ) -> Estimate:
    q = euler_to_quat(0.01, -0.02, math.radians(yaw_deg))
    return Estimate(t=t, north_m=10.25, east_m=-3.5, down_m=0.75,
                    latitude_rad=math.radians(1.3484), longitude_rad=math.radians(103.683),
                    height_m=-20.75, vn=1.5, ve=-0.25, vd=0.01,
                    qw=float(q[0]), qx=float(q[1]), qy=float(q[2]), qz=float(q[3]),
                    roll_rad=0.01, pitch_rad=-0.02, yaw_rad=math.radians(yaw_deg),
                    std_north_m=0.3, std_east_m=0.4, std_down_m=0.5, std_vn=0.01, std_ve=0.02,
                    std_vd=0.03, std_roll_rad=1e-3, std_pitch_rad=2e-3, std_yaw_rad=3e-3,
                    state=state)


def test_pose_json_roundtrip() -> None:
    est = make_estimate(yaw_deg=-30.0, state=NavState.DEGRADED)
    payload = encode_pose(est, seq=7, utc_offset_s=1.8e9)
    obj = decode_pose(payload)
    assert obj["seq"] == 7
    assert obj["state"] == "degraded"
    assert obj["utc"].startswith("2027-01-15T")  # 1.8e9 s after the epoch
    assert obj["rpy_deg"][2] == pytest.approx(330.0)
    back = estimate_from_pose(obj)
    assert back.north_m == est.north_m and back.vd == est.vd and back.t == est.t
    assert math.isclose(back.latitude_rad, est.latitude_rad, rel_tol=1e-15)
    assert pose_dict(back, 7, 1.8e9)["ned_m"] == obj["ned_m"]


@pytest.mark.parametrize("bad", [b"[]", b'{"ned_m": [1, 2]}', b"not json"])
def test_decode_pose_rejects(bad: bytes) -> None:
    with pytest.raises(ValueError):
        decode_pose(bad)


def _read_cdr_string(buf: bytes, pos: int) -> tuple[str, int]:
    pos += -pos % 4
    (n,) = struct.unpack_from("<I", buf, pos)
    return buf[pos + 4:pos + 4 + n - 1].decode(), pos + 4 + n


def test_odometry_cdr_layout_and_frames() -> None:
    # Level truck heading north: in ENU/FLU that is a yaw of +90 deg about up.
    est = make_estimate(yaw_deg=0.0)
    est = Estimate(**{**{f: getattr(est, f) for f in est.__slots__},  # type: ignore[attr-defined]
                      "qw": 1.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "vn": 2.0, "ve": 0.0,
                      "vd": 0.0})
    buf = odometry_cdr(est, 1_700_000_000.25)  # default frames: odom -> base_link
    assert buf[:4] == b"\x00\x01\x00\x00"
    body = buf[4:]
    sec, nsec = struct.unpack_from("<iI", body, 0)
    assert (sec, nsec) == (1_700_000_000, 250_000_000)
    frame, pos = _read_cdr_string(body, 8)
    child, pos = _read_cdr_string(body, pos)
    assert (frame, child) == ("odom", "base_link")
    assert pos == 34  # 8 stamp + 4+5 "odom\0" + pad 3 + 4+10 "base_link\0"
    pos += -pos % 8
    assert pos == 40
    px, py, pz, qx, qy, qz, qw = struct.unpack_from("<7d", body, pos)
    assert (px, py, pz) == (est.east_m, est.north_m, -est.down_m)
    assert qw == pytest.approx(math.sqrt(0.5)) and qz == pytest.approx(math.sqrt(0.5))
    assert qx == pytest.approx(0.0, abs=1e-15) and qy == pytest.approx(0.0, abs=1e-15)
    cov = struct.unpack_from("<36d", body, pos + 56)
    assert cov[0] == pytest.approx(0.4**2) and cov[7] == pytest.approx(0.3**2)
    # Yaw about up; roll and pitch add a little to it (their axes are not level).
    assert cov[35] == pytest.approx(3e-3**2, rel=1e-3) and cov[1] == 0.0
    tw = struct.unpack_from("<6d", body, pos + 56 + 288)
    assert tw[0] == pytest.approx(2.0) and tw[1] == pytest.approx(0.0, abs=1e-12)
    assert len(body) == pos + 56 + 288 + 48 + 288


def test_odometry_cdr_rotation_is_consistent() -> None:
    # Whatever the attitude, the ENU/FLU quaternion must rotate body forward onto the NED
    # forward direction re-expressed in ENU.
    from tests.fusion.oracles import quat_to_dcm
    for yaw in (-170.0, -45.0, 0.0, 60.0, 135.0):
        est = make_estimate(yaw_deg=yaw)
        body = odometry_cdr(est, 0.0)[4:]
        qx, qy, qz, qw = struct.unpack_from("<4d", body, 40 + 24)
        fwd_enu = quat_to_dcm(np.array([qw, qx, qy, qz])) @ np.array([1.0, 0.0, 0.0])
        q_ned = np.array([est.qw, est.qx, est.qy, est.qz])
        fwd_ned = quat_to_dcm(q_ned) @ np.array([1.0, 0.0, 0.0])
        np.testing.assert_allclose(fwd_enu, [fwd_ned[1], fwd_ned[0], -fwd_ned[2]], atol=1e-12)


def test_parse_set_pose() -> None:
    assert parse_set_pose(b'{"heading_deg": 90}') == SetPose(heading_deg=90.0)
    full = parse_set_pose(b'{"lat_deg": 1, "lon_deg": 2, "height_m": 3, "heading_deg": 4}')
    assert full == SetPose(1.0, 2.0, 3.0, 4.0)
    for bad in (b"{}", b'{"lat_deg": 91}', b'{"yaw": 1}', b'{"heading_deg": "n"}', b"\xff",
                b'{"heading_deg": true}'):
        with pytest.raises(ValueError):
            parse_set_pose(bad)


class _Daemon:
    def __init__(self, session: object) -> None:
        self.set_poses: list[SetPose] = []
        self.nav = NavZenoh(session, "test/nav", lambda: b'{"state":"navigating"}',  # type: ignore[arg-type]
                            self.set_poses.append, ros2_keys=["test/odom", "test/tf"])


@pytest.fixture
def peer_daemon() -> Iterator[tuple[_Daemon, str]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session("peer", listen=[endpoint])
    daemon = _Daemon(session)
    yield daemon, endpoint
    daemon.nav.close()
    session.close()


def _wait(cond: object, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.02)
    return False


def _exercise(daemon: _Daemon, consumer: object) -> None:
    got: dict[str, list[bytes]] = {"pose": [], "status": [], "odom": []}
    lock = threading.Lock()

    def keep(name: str):  # type: ignore[no-untyped-def]
        def cb(sample: object) -> None:
            with lock:
                got[name].append(sample.payload.to_bytes())  # type: ignore[attr-defined]
        return cb

    subs = [consumer.declare_subscriber("test/nav/pose", keep("pose")),  # type: ignore[attr-defined]
            consumer.declare_subscriber("test/nav/status", keep("status")),  # type: ignore[attr-defined]
            consumer.declare_subscriber("test/odom", keep("odom"))]  # type: ignore[attr-defined]
    est = make_estimate()
    payloads = [encode_pose(est, i, 0.0) for i in range(20)]

    def all_arrived() -> bool:
        daemon.nav.publish_status(b'{"state":"navigating"}')
        return bool(got["status"])

    assert _wait(all_arrived), "no status arrived"
    for p in payloads:
        daemon.nav.publish_pose(p)
        daemon.nav.publish_ros2(odometry_cdr(est, 0.0), b"tf")
        time.sleep(0.005)  # at most the IMU rate, as the daemon publishes
    # Poses are published with congestion control DROP (a late pose is useless), so a loaded
    # machine may lose one or two even at this rate; what arrives is intact and in order.
    assert _wait(lambda: len(got["pose"]) == 20 and len(got["odom"]) == 20, 3.0) or (
        len(got["pose"]) >= 18 and len(got["odom"]) >= 18), (len(got["pose"]), len(got["odom"]))
    index = [payloads.index(p) for p in got["pose"]]
    assert index == sorted(set(index))
    status = status_from_reply(consumer.get("test/nav/status", timeout=3))  # type: ignore[attr-defined]
    assert status == {"state": "navigating"}
    alive = [r.ok for r in consumer.liveliness().get("test/nav/alive", timeout=3)]  # type: ignore[attr-defined]
    assert [str(s.key_expr) for s in alive if s is not None] == ["test/nav/alive"]
    consumer.put("test/nav/set_pose", b'{"heading_deg": 45.5}')  # type: ignore[attr-defined]
    consumer.put("test/nav/set_pose", b'{"heading_deg": 400}')  # type: ignore[attr-defined]
    assert _wait(lambda: daemon.nav.set_pose_rejected == 1 and len(daemon.set_poses) == 1)
    assert daemon.set_poses == [SetPose(heading_deg=45.5)]
    for s in subs:
        s.undeclare()


def test_peer_daemon_with_client_consumer(peer_daemon: tuple[_Daemon, str]) -> None:
    daemon, endpoint = peer_daemon
    consumer = open_session("client", connect=[endpoint])
    try:
        _exercise(daemon, consumer)
    finally:
        consumer.close()


def test_client_mode_through_router() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session("router", listen=[endpoint])
    d_session = open_session("client", connect=[endpoint])
    consumer = open_session("client", connect=[endpoint])
    daemon = _Daemon(d_session)
    try:
        assert d_session.info.routers_zid(), "daemon session is not attached to the router"
        _exercise(daemon, consumer)
    finally:
        daemon.nav.close()
        consumer.close()
        d_session.close()
        router.close()


def test_listen_command_prints_poses(peer_daemon: tuple[_Daemon, str]) -> None:
    daemon, endpoint = peer_daemon
    proc = subprocess.Popen(
        [sys.executable, "-m", "daemon", "listen", "--connect", endpoint, "--prefix", "test/nav",
         "--all", "--count", "5", "--duration", "20"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        est = make_estimate()
        seq = 0
        while proc.poll() is None and seq < 2000:
            daemon.nav.publish_pose(encode_pose(est, seq, 0.0))
            seq += 1
            time.sleep(0.02)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    poses = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert len(poses) >= 5
    seqs = [p["seq"] for p in poses]
    assert seqs == sorted(seqs) and poses[0]["ned_m"] == [10.25, -3.5, 0.75]


def test_listen_summary_prints_rate(peer_daemon: tuple[_Daemon, str]) -> None:
    daemon, endpoint = peer_daemon
    proc = subprocess.Popen(
        [sys.executable, "-m", "daemon", "listen", "--connect", endpoint, "--prefix", "test/nav",
         "--duration", "2.5"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        est = make_estimate()
        seq = 0
        while proc.poll() is None and seq < 1000:
            daemon.nav.publish_pose(encode_pose(est, seq, 0.0))
            seq += 1
            time.sleep(0.01)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    lines = [line for line in out.splitlines() if line.startswith("pose #")]
    assert lines, out
    assert "navigating" in lines[-1] and "N     10.25 E     -3.50" in lines[-1]
    rate = float(lines[-1].split("Hz")[0].split()[-1])
    assert 40 < rate < 110  # published every 10 ms plus the loop's own time


def test_listen_waits_for_a_daemon_that_starts_later() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "daemon", "listen", "--connect", endpoint, "--prefix", "test/nav",
         "--all", "--count", "3", "--wait", "30", "--duration", "40"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    session = None
    try:
        time.sleep(2.0)  # the listener is up and finds nobody
        assert proc.poll() is None, proc.communicate()
        session = open_session("peer", listen=[endpoint])
        nav = NavZenoh(session, "test/nav", lambda: b"{}", lambda _r: None)
        est = make_estimate()
        seq = 0
        while proc.poll() is None and seq < 2000:
            nav.publish_pose(encode_pose(est, seq, 0.0))
            seq += 1
            time.sleep(0.02)
        out, err = proc.communicate(timeout=20)
        nav.close()
    finally:
        if proc.poll() is None:
            proc.kill()
        if session is not None:
            session.close()
    assert proc.returncode == 0, err
    assert "waiting up to 30 s" in err
    assert len([line for line in out.splitlines() if line.startswith("{")]) >= 3


def test_listen_gives_up_after_its_wait() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "daemon", "listen", "--connect", endpoint,
                           "--wait", "1.5"], cwd=ROOT, capture_output=True, text=True,
                          timeout=30)
    assert proc.returncode == 69, proc.stderr
    assert time.monotonic() - t0 >= 1.5
    assert f"cannot reach {endpoint} within 1.5 s" in proc.stderr
