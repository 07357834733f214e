"""Devices that vanish, go silent, babble or flag their data invalid, with the daemon, the fakes
and the subscriber in separate processes."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest

from daemon.bench import Bench

from .conftest import ALIGN_S, daemon_log, wait_navigating

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]


def _problem(name: str, what: str) -> Callable[[dict[str, Any]], bool]:
    return lambda s: s["problems"].get(name) == what and s["state"] == "degraded"


def _wait_log_line(bench: Bench, name: str, text: str, timeout_s: float = 10.0) -> float:
    path = bench.dir / f"fake-{name}.log"
    end = time.monotonic() + timeout_s
    seen = path.read_text().count(text) if path.exists() else 0
    while time.monotonic() < end:
        if path.exists() and path.read_text().count(text) > seen:
            return time.monotonic()
        time.sleep(0.01)
    raise AssertionError(f"fake {name} did not start")


def test_vanish_silence_and_recovery(make_bench: Callable[[], Bench]) -> None:
    bench = make_bench(alignment_s=ALIGN_S)
    wait_navigating(bench)

    # The KVH process is killed: its pty vanishes, the yaw gyro goes silent -> degraded.
    bench.kill_fake("kvh")
    hit = bench.poll_status(_problem("yaw_gyro", "silent"), 5.0)
    assert hit is not None, daemon_log(bench)
    assert hit[1]["words"].startswith("degraded") and "yaw_gyro" in hit[1]["words"]
    reconnects = hit[1]["sensors"]["yaw_gyro"]["reconnects"]
    # Restarted, it is read again within a second of sending, and the state recovers.
    bench.start_fake("kvh")
    t_sending = _wait_log_line(bench, "kvh", "fake kvh sending")
    back = bench.poll_status(lambda s: "yaw_gyro" not in s["problems"]
                             and s["sensors"]["yaw_gyro"]["rate_hz"] > 0, 5.0)
    assert back is not None, daemon_log(bench)
    assert back[0] - t_sending < 1.0
    assert back[1]["sensors"]["yaw_gyro"]["reconnects"] > reconnects

    # The wheel node stops talking (process stopped, bus still there) -> degraded, and back.
    bench.pause_fake("wheels", True)
    assert bench.poll_status(_problem("wheels", "silent"), 5.0) is not None
    bench.pause_fake("wheels", False)
    assert bench.poll_status(lambda s: "wheels" not in s["problems"], 5.0) is not None

    # The IMU stops: degraded (imu late) within a fraction of a second, lost within about
    # one; the last pose is published again, degraded then lost.
    bench.pause_fake("dmars", True)
    t_pause = time.monotonic()
    late = bench.poll_status(lambda s: s["problems"].get("imu") == "late", 5.0)
    assert late is not None and late[0] - t_pause < 1.0, daemon_log(bench)
    assert late[1]["state"] in ("degraded", "lost")
    lost = bench.poll_status(lambda s: s["state"] == "lost", 5.0)
    assert lost is not None and lost[0] - t_pause < 2.0
    assert lost[1]["words"] == "lost: no IMU data" or lost[1]["words"].startswith("lost")
    states = [p["state"] for p in bench.pose_objects()]
    assert "lost" in states and states.index("lost") > 0
    bench.pause_fake("dmars", False)
    again = bench.poll_status(lambda s: s["state"] in ("navigating", "degraded"), 5.0)
    assert again is not None, daemon_log(bench)
    assert bench.stop() == 0


def test_garbage_bursts_are_survived(make_bench: Callable[..., Bench]) -> None:
    bench = make_bench(alignment_s=ALIGN_S, fake_faults={"dmars": {"garbage_per_s": 8.0},
                                    "kvh": {"garbage_per_s": 8.0}})
    status = wait_navigating(bench)
    time.sleep(2.0)
    status = bench.query_status()
    assert status is not None
    assert status["state"] in ("navigating", "degraded"), status
    assert "yaw_gyro" not in status["problems"]
    imu = status["sensors"]["imu"]
    assert imu["resyncs"] + imu["checksum_failures"] + imu["dropped_bytes"] > 0
    assert imu["rate_hz"] > 0.75 * 200 * bench.opts.speed  # a burst inside a frame costs it
    assert bench.stop() == 0
    assert bench.metrics().rms_horizontal_m < 1.0


def test_invalid_kvh_flag_degrades_and_set_pose_heading(make_bench: Callable[..., Bench]
                                                        ) -> None:
    bench = make_bench(alignment_s=ALIGN_S, fake_faults={"kvh": {"invalid_rate": 1.0}})
    # While aligning, a set_pose gives the initial heading (the simulated truck faces 60 deg).
    assert bench.poll_status(lambda s: s["state"] == "aligning", 20.0) is not None, \
        daemon_log(bench)
    bench.put("truck/nav/set_pose", b'{"heading_deg": 75.0}')
    bench.put("truck/nav/set_pose", b'{"heading_deg": "east"}')  # rejected, counted
    hit = bench.poll_status(_problem("yaw_gyro", "invalid"), 25.0)
    assert hit is not None, daemon_log(bench)
    assert "yaw_gyro invalid" in hit[1]["words"]
    assert hit[1]["sensors"]["yaw_gyro"]["rate_hz"] > 0  # it talks, but says it is not good
    assert hit[1]["fusion"]["set_pose"] == 1 and hit[1]["set_pose_rejected"] == 1
    first = next(p for p in bench.pose_objects() if p["state"] in ("navigating", "degraded"))
    assert abs(first["rpy_deg"][2] - 75.0) < 1.0
    assert bench.stop() == 0
