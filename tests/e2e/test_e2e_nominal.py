"""Nominal bench run: poses at the configured rate following the truth, status, SIGTERM leaves a
readable recording, and the recording replays to identical poses (CLI included)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from daemon.bench import Bench
from daemon.mcap_read import read_recording
from daemon.mcap_replay import replay_recording

from .conftest import SPEED, daemon_log, wait_navigating

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

ROOT = Path(__file__).resolve().parents[2]


def test_nominal_run_rate_truth_recording_replay(make_bench: Callable[..., Bench],
                                                 tmp_path: Path) -> None:
    bench = make_bench(duration_s=50.0, pose_rate_hz=25.0)
    wait_navigating(bench)
    # Drive for about 12 s of simulated time.
    nav_start = time.monotonic()
    time.sleep(12.0 / SPEED)
    status = bench.query_status()
    # Degraded moments are allowed (slcan over a pty on a loaded 2-core machine can hold a
    # wheel batch back for half a second); lost or aligning are not.
    assert status is not None and status["state"] in ("navigating", "degraded"), status
    assert set(status["sensors"]) == {"imu", "yaw_gyro", "wheels"}
    assert status["sensors"]["imu"]["rate_hz"] == pytest.approx(200 * SPEED, rel=0.15)
    assert status["recording"]["active"] and status["recording"]["error"] is None
    rc = bench.stop()
    assert rc == 0, daemon_log(bench)

    all_poses = bench.pose_objects()
    poses = [p for p in all_poses if p["state"] in ("navigating", "degraded")]
    assert len(poses) > 100
    navigating = sum(p["state"] == "navigating" for p in poses)
    assert navigating >= 0.7 * len(poses), daemon_log(bench)
    assert poses == all_poses[-len(poses):]  # once navigating, never lost or aligning again
    t = np.array([p["t_mono"] for p in poses])
    # The configured rate in device time, on a grid; and the wall rate at the bench speed.
    steps = np.diff(t)
    assert np.median(steps) == pytest.approx(1 / 25.0, rel=1e-3)
    assert np.mean(steps) == pytest.approx(1 / 25.0, rel=0.05)
    arrivals = [r.t_recv for r in bench.poses if r.t_recv > nav_start]
    wall_rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    assert wall_rate == pytest.approx(25.0 * SPEED, rel=0.2)
    seqs = [p["seq"] for p in bench.pose_objects()]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    # Following the truth: the car moves tens of metres, the pose stays within a metre.
    m = bench.metrics()
    assert m.distance_m > 30.0
    assert m.rms_horizontal_m < 1.0 and m.mean_abs_heading_deg < 0.5
    # Status at 1 Hz of wall time.
    st_times = [r.t_recv for r in bench.statuses]
    assert 0.8 < np.median(np.diff(st_times)) < 1.2

    # SIGTERM left complete, readable files with every kind of record.
    files = sorted(bench.recordings.glob("*.mcap"))
    assert files
    rec = read_recording(files[0])
    assert rec.complete
    topics = {m.topic for m in rec.messages}
    assert {"/raw/imu", "/raw/yaw_gyro", "/raw/can", "/samples/imu", "/samples/yaw_gyro",
            "/samples/wheels", "truck/nav/pose", "truck/nav/status"} <= topics
    recorded_poses = [m.data for m in rec.messages if m.topic == "truck/nav/pose"]
    received = {r.payload for r in bench.poses}
    assert received <= set(recorded_poses)  # everything subscribers got is on disk
    # The forms only the recording wants, made in its writer thread (no live view here): an
    # Odometry, a PoseInFrame and a LocationFix per pose at the pose's log time, and its frames.
    log_ns: dict[str, list[int]] = {}
    for m in rec.messages:
        log_ns.setdefault(m.topic, []).append(m.t_utc_ns)
    assert log_ns["/odom"] == log_ns["/pose"] == log_ns["/location"] == log_ns["truck/nav/pose"]
    assert len(log_ns["/tf"]) >= 2 * len(recorded_poses)

    # Replay reproduces the published poses byte for byte.
    result = replay_recording(files)
    assert result.same_code, "fusion sources changed during the test"
    assert len(result.poses) == len(recorded_poses) > 100
    assert result.identical
    # ... and through the command line.
    out = tmp_path / "replayed"
    proc = subprocess.run([sys.executable, "-m", "daemon", "replay", str(files[0]), "--out",
                           str(out)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "identical" in proc.stdout
    rows = np.loadtxt(out / "poses.csv", delimiter=",", skiprows=1)
    first = json.loads(recorded_poses[0])
    assert rows.shape[0] == len(recorded_poses)
    assert rows[0, 0] == first["t_mono"] and rows[0, 1] == first["ned_m"][0]
