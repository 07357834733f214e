"""``aided-ins run`` stops on SIGINT and SIGTERM however many arrive and whenever they do.

The signal handler runs in the main thread between two bytecodes; a handler that set the stop
event there deadlocked when a second signal came while the first handler (or the main loop's
wait) held the event's lock, and the daemon hung until systemd's SIGKILL lost its final state.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _config(tmp_path: Path) -> Path:
    # Devices that are not there (the readers keep reopening them), zenoh on loopback only.
    cfg = tmp_path / "run.toml"
    cfg.write_text(f"""version = 1
[devices.imu]
port = "{tmp_path}/dmars"
[devices.yaw_gyro]
port = "{tmp_path}/kvh"
[devices.wheels]
interface = "slcan"
channel = "{tmp_path}/wheels"
[zenoh]
mode = "peer"
listen = ["tcp/127.0.0.1:{_free_port()}"]
multicast_scouting = false
[state]
directory = "{tmp_path}/state"
[recording]
enabled = false
""")
    return cfg


def test_a_burst_of_signals_stops_the_daemon(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "daemon", "run", "--config",
                             str(_config(tmp_path))], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr or ()), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60.0
        while not any("aided-ins running" in line for line in lines):
            assert proc.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.05)
        time.sleep(0.5)  # its threads running, the main loop waiting
        # Ctrl-C held down and systemd's stop at once: 60 signals in about 10 ms, well inside
        # the time the daemon takes to stop (after it, the interpreter's own default handlers
        # would take a late one as a kill).
        for i in range(60):
            os.kill(proc.pid, signal.SIGINT if i % 2 else signal.SIGTERM)
            time.sleep(0.0002 * (i % 3))
        code = proc.wait(timeout=20.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(5.0)
    assert code == 0, "".join(lines)[-2000:]
    assert sum("stopping" in line for line in lines) == 1, "".join(lines)[-2000:]
