"""``aided-ins demo`` on its short-scenario options: the accuracy table and the figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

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
