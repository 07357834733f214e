"""One bench run seen as the ecosystem's own tools see it: a WebSocket client of the live
Foxglove server gets poses at the configured rate, and the recording, opened with the
independent mcap reader, has the Foxglove and ROS 2 channels whose messages decode and validate
against the schemas the file holds, on a timeline that is the simulated drive."""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from daemon.bench import Bench, free_port

from .conftest import ALIGN_S, SPEED, daemon_log, wait_navigating

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

jsonschema = pytest.importorskip("jsonschema", reason="validates the JSON channels")
websockets_sync = pytest.importorskip("websockets.sync.client",
                                      reason="a plain WebSocket client of the live view")
mcap_ros2 = pytest.importorskip("mcap_ros2.decoder", reason="decodes the CDR channel")
mcap_protobuf = pytest.importorskip("mcap_protobuf.decoder",
                                    reason="decodes the foxglove channels")

POSE_RATE_HZ = 25.0
PREFIX = "truck/nav"
WANTED = {"/pose": "foxglove.PoseInFrame", "/location": "foxglove.LocationFix",
          "/tf": "foxglove.FrameTransform", "/odom": "nav_msgs/msg/Odometry",
          f"{PREFIX}/pose": "aided_ins.Pose", "/samples/imu": "aided_ins.ImuSample",
          "/samples/yaw_gyro": "aided_ins.YawGyroSample",
          "/samples/wheels": "aided_ins.WheelSample"}


def _watch(port: int, topics: set[str], seconds: float) -> dict[str, list[tuple[float, int]]]:
    """(wall arrival, log time ns) of every message on ``topics`` for ``seconds``, as a
    Foxglove client gets them (Foxglove WebSocket protocol: JSON control, binary data)."""
    got: dict[str, list[tuple[float, int]]] = {t: [] for t in topics}
    with websockets_sync.connect(f"ws://127.0.0.1:{port}",
                                 subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                                 open_timeout=10) as ws:
        subscribed: dict[int, str] = {}
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        if ch["topic"] in topics and ch["id"] not in subscribed.values():
                            sub_id = len(subscribed) + 1
                            subscribed[sub_id] = ch["topic"]
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": sub_id, "channelId": ch["id"]}]}))
                continue
            if frame[0] == 0x01:  # message data: u32 subscription, u64 log time, payload
                sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
                got[subscribed[sub_id]].append((time.monotonic(), log_ns))
    return got


def test_live_view_recording_and_timeline(make_bench: Callable[..., Bench]) -> None:
    port = free_port()
    bench = make_bench(alignment_s=ALIGN_S, pose_rate_hz=POSE_RATE_HZ, duration_s=60.0,
                       config_tables={"foxglove": {"enabled": True, "port": port},
                                      "zenoh": {"ros2": {"enabled": True}}})
    wait_navigating(bench)

    # ---- live: a WebSocket client gets the poses at the configured rate
    got = _watch(port, {"/pose", f"{PREFIX}/pose"}, 4.0)
    for topic, arrivals in got.items():
        assert len(arrivals) > 100, (topic, len(arrivals), daemon_log(bench))
        log_s = np.array([a[1] for a in arrivals]) * 1e-9
        # On the device clock: one pose every 1/25 s of drive...
        assert np.median(np.diff(log_s)) == pytest.approx(1 / POSE_RATE_HZ, rel=1e-3)
        # ...which at the bench's speed is 25 x 4 a second of wall time.
        wall = [a[0] for a in arrivals]
        assert (len(wall) - 1) / (wall[-1] - wall[0]) == pytest.approx(POSE_RATE_HZ * SPEED,
                                                                        rel=0.25)
    t_stop = time.monotonic()
    assert bench.stop() == 0, daemon_log(bench)

    # ---- the recording, through the independent mcap reader and decoders
    from mcap.reader import make_reader

    files = sorted(bench.recordings.glob("*.mcap"))
    assert len(files) == 1
    decoded: dict[str, list[Any]] = {t: [] for t in WANTED}
    log_times: dict[str, list[int]] = {}
    publish_times: dict[str, list[int]] = {}
    with files[0].open("rb") as f:
        reader = make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory(),
                                                   mcap_protobuf.DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        schemas = {c.topic: summary.schemas[c.schema_id].name if c.schema_id else ""
                   for c in summary.channels.values()}
        for topic, name in WANTED.items():
            assert schemas.get(topic) == name, (topic, schemas)
        validators = {}
        for c in summary.channels.values():
            s = summary.schemas.get(c.schema_id)
            if s is not None and s.encoding == "jsonschema":
                schema = json.loads(s.data)
                jsonschema.Draft202012Validator.check_schema(schema)
                validators[c.topic] = jsonschema.Draft202012Validator(schema)
        assert set(validators) >= {f"{PREFIX}/pose", "/samples/imu", "/samples/wheels"}
        for _schema, channel, message in reader.iter_messages():
            log_times.setdefault(channel.topic, []).append(message.log_time)
            publish_times.setdefault(channel.topic, []).append(message.publish_time)
            if channel.topic in validators:
                obj = json.loads(message.data)
                errors = list(validators[channel.topic].iter_errors(obj))
                assert not errors, (channel.topic, errors[0].message)
                if channel.topic in decoded:
                    decoded[channel.topic].append(obj)
        for _schema, channel, _message, msg in reader.iter_decoded_messages(
                topics=["/odom", "/pose", "/location", "/tf"]):
            decoded[channel.topic].append(msg)
    for topic in WANTED:
        assert decoded[topic], topic
    n = len(decoded[f"{PREFIX}/pose"])
    assert len(decoded["/odom"]) == len(decoded["/pose"]) == len(decoded["/location"]) == n
    odom = decoded["/odom"][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    fix = decoded["/location"][-1]
    last = decoded[f"{PREFIX}/pose"][-1]
    assert fix.latitude == pytest.approx(last["lat_deg"], abs=1e-12)
    assert fix.position_covariance[0] == pytest.approx(last["std"]["ned_m"][1] ** 2)
    pairs = {(t.parent_frame_id, t.child_frame_id) for t in decoded["/tf"]}
    assert pairs == {("map", "odom"), ("odom", "base_link"), ("base_link", "imu_link")}
    assert decoded["/pose"][-1].frame_id == "map"

    # ---- the timeline is the drive: samples at their device time, the rest on that clock
    imu_log = np.array(log_times["/samples/imu"]) * 1e-9
    imu_t = np.array([s["t"] for s in decoded["/samples/imu"]])
    np.testing.assert_allclose(imu_log - imu_log[0], imu_t - imu_t[0], atol=1e-6)
    # Simulated time the IMU samples cover (sample t is device time: host time x speed; the
    # simulator's time is that less the bench's epoch), and the wall time they took.
    sim = imu_t - bench.epoch * SPEED
    drive_s = sim[-1] - sim[0]
    wall_s = (publish_times["/raw/imu"][-1] - publish_times["/raw/imu"][0]) * 1e-9
    assert drive_s > 20.0 and 0.0 <= sim[0] < sim[-1] <= (t_stop - bench.epoch) * SPEED + 1
    assert imu_log[-1] - imu_log[0] == pytest.approx(drive_s, abs=1e-6)  # the drive's span,
    assert drive_s == pytest.approx(wall_s * SPEED, rel=0.05)  # not the wall time's
    # The raw bytes, stamped on the host, land on the same clock within a sample or two.
    raw = np.array(log_times["/raw/imu"]) * 1e-9
    assert raw[-1] - raw[0] == pytest.approx(drive_s, abs=0.5)
    pose_log = np.array(log_times[f"{PREFIX}/pose"]) * 1e-9
    assert np.median(np.diff(pose_log)) == pytest.approx(1 / POSE_RATE_HZ, rel=1e-3)
