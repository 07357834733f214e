"""systemd notification over a fake NOTIFY_SOCKET (READY, WATCHDOG, its stop when the fusion
loop stalls, STOPPING) and zenoh client mode through a router."""

from __future__ import annotations

import signal
import socket
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from daemon.bench import Bench

from .conftest import ALIGN_S, daemon_log, wait_navigating

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]


class NotifyListener:
    def __init__(self, path: Path) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.messages: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            for line in data.decode().split("\n"):
                self.messages.append((time.monotonic(), line))

    def times(self, line: str) -> list[float]:
        return [t for t, m in self.messages if m == line]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


def test_notify_ready_watchdog_stall_stopping(make_bench: Callable[..., Bench],
                                              tmp_path: Path) -> None:
    listener = NotifyListener(tmp_path / "notify.sock")
    try:
        bench = make_bench(alignment_s=ALIGN_S, extra_env={
            "NOTIFY_SOCKET": str(tmp_path / "notify.sock"), "WATCHDOG_USEC": "1000000"},
            daemon_args=["--test-stall-on-sigusr1", "3"])
        wait_navigating(bench)
        time.sleep(2.0)
        ready = listener.times("READY=1")
        assert len(ready) == 1, listener.messages[:20]
        statuses = [m for _, m in listener.messages if m.startswith("STATUS=")]
        assert "STATUS=initializing: waiting for the IMU" in statuses
        assert any(s.startswith(("STATUS=navigating", "STATUS=degraded")) for s in statuses)
        dog = [t for t in listener.times("WATCHDOG=1") if t > ready[0]]
        assert len(dog) >= 3
        assert 0.4 < float(np.median(np.diff(dog))) < 0.7  # half of WATCHDOG_USEC

        # Stall the fusion loop on purpose (test hook): the watchdog pings stop, then resume.
        assert bench.daemon is not None
        t_stall = time.monotonic()
        bench.daemon.send_signal(signal.SIGUSR1)
        time.sleep(4.5)
        during = [t for t in listener.times("WATCHDOG=1") if t_stall + 0.3 < t < t_stall + 2.8]
        assert during == [], "WATCHDOG=1 sent while the fusion loop was stalled"
        after = [t for t in listener.times("WATCHDOG=1") if t > t_stall + 3.0]
        assert len(after) >= 2, daemon_log(bench)
        assert bench.stop() == 0
        time.sleep(0.3)
        assert listener.times("STOPPING=1")
    finally:
        listener.close()


def test_client_mode_through_a_router(make_bench: Callable[..., Bench]) -> None:
    bench = make_bench(alignment_s=ALIGN_S, zenoh_mode="client",
                       config_tables={"zenoh": {"ros2": {"enabled": True}}})
    odom = bench.collect("odom")  # zenoh-bridge-ros2dds's key of the ROS topic /odom
    # The bench's own subscriber only knows the router; the daemon is a client of it.
    assert "connect" in bench.config_dict()["zenoh"]
    assert "listen" not in bench.config_dict()["zenoh"]
    wait_navigating(bench)
    time.sleep(1.0)
    status = bench.query_status()
    assert status is not None and status["state"] in ("navigating", "degraded")
    n = len(bench.poses)
    time.sleep(1.0)
    assert len(bench.poses) > n + 40  # 20 Hz device time at x4: about 80 a second
    # nav_msgs/Odometry in CDR rides along, one per pose, frames odom / base_link.
    assert len(odom) > 40
    msg = odom[-1]
    assert msg[:4] == b"\x00\x01\x00\x00"
    (n_frame,) = struct.unpack_from("<I", msg, 4 + 8)
    assert msg[4 + 12:4 + 12 + n_frame] == b"odom\0"
    assert b"base_link\0" in msg
    assert bench.stop() == 0
