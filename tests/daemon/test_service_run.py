"""``aided-ins run``: an invalid configuration gets one clear message and exit 78."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(config: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "daemon", "run", "--config", str(config)],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_invalid_value_exits_78_naming_the_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("version = 1\n[zenoh]\npose_rate_hz = -5\n")
    proc = _run(bad)
    assert proc.returncode == 78
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "zenoh.pose_rate_hz" in lines[0] and "configuration error" in lines[0]


def test_missing_file_and_unknown_key(tmp_path: Path) -> None:
    proc = _run(tmp_path / "nope.toml")
    assert proc.returncode == 78 and "no such file" in proc.stderr
    bad = tmp_path / "unknown.toml"
    bad.write_text("version = 1\n[devices.imu]\nprot = '/dev/dmars'\n")
    proc = _run(bad)
    assert proc.returncode == 78 and "devices.imu.prot" in proc.stderr


def test_unreadable_dbc_exits_78(tmp_path: Path) -> None:
    dbc = tmp_path / "truck.dbc"
    dbc.write_text("this is not a DBC file\n")
    bad = tmp_path / "dbc.toml"
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    bad.write_text(f"version = 1\n[devices.wheels]\ndbc = '{dbc}'\n"
                   f"[recording]\nenabled = false\n"
                   f"[zenoh]\nlisten = ['tcp/127.0.0.1:{port}']\n")
    proc = _run(bad)
    assert proc.returncode == 78, proc.stderr
    assert "devices.wheels.dbc: " in proc.stderr and "not a DBC" in proc.stderr
