"""A million invalid ``set_pose`` messages against the real daemon: counted, not logged each,
and navigation goes on (no ``lost``).

The daemon runs as ``aided-ins run`` in its own process with the fake devices in theirs (the
bench); the flood comes from another process, with congestion control BLOCK so that every
message is delivered rather than dropped on the way.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from daemon.bench import Bench, BenchOptions

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(200)]

FLOOD = 1_000_000
_FLOODER = r"""
import json, sys, time, zenoh
from daemon.zenoh_io import open_session
s = open_session("client", connect=[sys.argv[1]])
pub = s.declare_publisher(sys.argv[2], congestion_control=zenoh.CongestionControl.BLOCK)
payloads = [b"not json", b'{"heading_deg": "east"}', b'{"lat_deg": 91}', b"\xff" * 20]
t = time.monotonic()
for i in range(int(sys.argv[3])):
    pub.put(payloads[i & 3])
print(json.dumps({"seconds": time.monotonic() - t}), flush=True)
sys.stdin.readline()  # the test says when the daemon has them all: closing drops what is queued
s.close()
"""


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[Bench]:
    b = Bench(BenchOptions(scenario="straight", speed=1.0, mcra=False, record=False,
                           alignment_s=3.0, pose_rate_hz=20.0, workdir=tmp_path / "bench"))
    b.start()
    yield b
    b.stop()


def test_flood_of_invalid_set_pose(bench: Bench) -> None:
    first = bench.wait_state({"navigating", "degraded"}, 60.0)
    assert first is not None, bench.daemon_log.read_text()[-3000:]
    poses_before = len(bench.pose_objects())
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-c", _FLOODER, bench.endpoint,
                             f"{bench.opts.prefix}/set_pose", str(FLOOD)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2])
    assert proc.stdout is not None and proc.stdin is not None
    sent = proc.stdout.readline().strip()
    flood_s = time.monotonic() - t0
    # The daemon has counted them all once its status says so (on a loaded machine the last
    # ones are still queued in the sender when it has put them).
    hit = bench.poll_status(
        lambda s: s["zenoh"]["set_pose"]["received"] >= FLOOD, 60.0, period_s=0.5)
    proc.stdin.write("\n")
    proc.stdin.flush()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and sent, err
    assert hit is not None, (bench.latest_status() or {}).get("zenoh")
    counters = hit[1]["zenoh"]["set_pose"]
    # A summary line comes at most every 10 s: wait for the one after the flood.
    time.sleep(11.0)
    status = bench.query_status()
    assert status is not None
    log_text = bench.daemon_log.read_text()
    lines = [line for line in log_text.splitlines() if "set_pose" in line]
    states = [p["state"] for p in bench.pose_objects()[poses_before:]]
    print(f"flood of {FLOOD} in {flood_s:.1f} s (sender {sent}); counters "
          f"{counters}; {len(lines)} log lines; poses during and after: {len(states)}")
    assert sent.startswith('{"seconds"'), sent
    assert counters["received"] == FLOOD and counters["accepted"] == 0
    assert counters["rejected"] + counters["rate_limited"] == FLOOD
    assert counters["rejected"] <= 10 + 10 * (flood_s + 2)  # only the budget is parsed
    assert 1 <= len(lines) <= 5, lines
    assert "-> lost" not in log_text and "lost" not in states
    assert status["state"] in ("navigating", "degraded"), status["words"]
    assert status["set_pose_rejected"] == FLOOD
    # Poses kept coming at their rate through the flood (20 Hz, less a margin).
    assert len(states) >= 0.8 * 20 * (time.monotonic() - t0 - 1.0)
    assert bench.stop() == 0
