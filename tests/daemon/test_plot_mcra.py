"""``aided-ins plot mcra DIR --out OUT`` writes the three MCRA figures from a dataset directory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from daemon.cli import main
from daemon.dataset_files import write_dataset
from fusion.dataset import Dataset, DatasetMeta

PNG = b"\x89PNG\r\n\x1a\n"


def _dataset(directory: Path, seconds: float = 40.0) -> None:
    fs = 200.0
    t = np.arange(int(seconds * fs)) / fs
    rng = np.random.default_rng(0)
    accel = np.zeros((t.size, 3))
    accel[:, 2] = -9.80665
    accel += 0.01 * rng.standard_normal(accel.shape) + 0.05 * np.sin(2 * np.pi * 25 * t)[:, None]
    imu = np.column_stack([t, accel, np.zeros((t.size, 3))])
    slow = t[::2]
    write_dataset(directory, Dataset(
        imu=imu, yaw_gyro=np.column_stack([slow, np.zeros(slow.size)]),
        wheels=np.column_stack([slow, np.zeros(slow.size), np.zeros(slow.size)]),
        meta=DatasetMeta(alignment_start_s=0.0, alignment_end_s=seconds)))


def test_plot_mcra_writes_pngs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _dataset(tmp_path / "run")
    out = tmp_path / "figs"
    assert main(["plot", "mcra", str(tmp_path / "run"), "--out", str(out), "--axis", "z"]) == 0
    names = {"mcra_spectrum.png", "mcra_acceleration.png", "mcra_presence.png"}
    assert {p.name for p in out.iterdir()} == names
    for name in names:
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000
    printed = capsys.readouterr().out.split()
    assert sorted(Path(p).name for p in printed) == sorted(names)


def test_plot_mcra_bad_inputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plot", "mcra", str(tmp_path / "missing"), "--out", str(tmp_path)]) == 65
    assert "not a directory" in capsys.readouterr().err
    _dataset(tmp_path / "short", seconds=3.0)
    assert main(["plot", "mcra", str(tmp_path / "short"), "--out", str(tmp_path / "o")]) == 65
    assert "at least two frames" in capsys.readouterr().err
    assert main(["plot", "mcra", str(tmp_path / "short"), "--out", str(tmp_path / "o"),
                 "--frame-s", "-1"]) == 64
    assert "frame_s" in capsys.readouterr().err
