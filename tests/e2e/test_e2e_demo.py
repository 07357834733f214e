"""``aided-ins demo`` on its short-scenario options: the accuracy table, the figures and its
bound (a run outside it exits non-zero), also on a machine made busy by two CPU-bound
processes and with the daemon starting 20 s after the devices."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

ROOT = Path(__file__).resolve().parents[2]


def test_demo_short_run(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "daemon", "demo", "--scenario", "straight", "--duration", "45",
         "--speed", "6", "--no-mcra", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=110)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "accuracy against truth" in proc.stdout
    assert "RMS horizontal error (m)" in proc.stdout
    for name in ("poses.csv", "truth.csv", "metrics.json", "trajectory.png", "errors.png"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert metrics["distance_m"] > 20.0
    assert metrics["rms_horizontal_m"] < 1.0
    assert list((out / "bench" / "recordings").glob("*.mcap"))


@contextmanager
def cpu_hogs(n: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``n`` processes that each keep a core busy for as long as the block runs."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield hogs
    finally:
        for p in hogs:
            p.kill()
            p.wait(5)


def _demo(out: Path, *args: str, timeout: float = 200) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "daemon", "demo", "--scenario", "straight",
                           "--out", str(out), "--quiet", *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_demo_meets_its_bound_on_a_busy_machine(tmp_path: Path) -> None:
    with cpu_hogs(2) as hogs:
        proc = _demo(tmp_path / "busy", "--duration", "80", "--speed", "2")
        assert all(p.poll() is None for p in hogs)  # they were busy all along
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "within the bound" in proc.stdout


def test_demo_meets_its_bound_when_the_daemon_starts_20_s_late(tmp_path: Path) -> None:
    # The truck is parked for 30 s: the daemon comes up with about ten of them left, or later
    # (its start-up time is added), possibly when the truck has already moved off.
    proc = _demo(tmp_path / "late", "--duration", "90", "--speed", "3", "--daemon-delay-s", "20")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "within the bound" in proc.stdout
    from daemon.dataset_files import read_poses

    poses = read_poses(tmp_path / "late" / "poses.csv")
    assert poses[0, 0] > 20.0  # the first pose came after the late start
