"""``aided-ins replay`` end to end on a short simulated dataset directory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from daemon.cli import main
from daemon.dataset_files import read_csv, write_dataset
from fusion.dataset import POSES_COLUMNS, Dataset
from fusion.metrics import compute_metrics
from fusion.sim import simulate


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ds = simulate("ntu-loop", seed=1).dataset
    assert ds.truth is not None

    def keep(a: np.ndarray) -> np.ndarray:
        return a[a[:, 0] <= 100.0]
    short = Dataset(imu=keep(ds.imu), yaw_gyro=keep(ds.yaw_gyro), wheels=keep(ds.wheels),
                    meta=ds.meta, truth=keep(ds.truth))
    path = tmp_path_factory.mktemp("data") / "run"
    write_dataset(path, short)
    return path


def test_replay_writes_poses_and_two_replays_are_identical(dataset_dir: Path,
                                                          tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert main(["replay", str(dataset_dir), "--out", str(tmp_path / name),
                     "--mode", "extended", "--quiet"]) == 0
    a = (tmp_path / "a" / "poses.csv").read_bytes()
    assert a == (tmp_path / "b" / "poses.csv").read_bytes()
    poses = read_csv(tmp_path / "a" / "poses.csv", POSES_COLUMNS)
    truth = read_csv(dataset_dir / "truth.csv", POSES_COLUMNS[:10])
    m = compute_metrics(poses, truth)
    assert m.mean_abs_north_m < 1.0 and m.mean_abs_east_m < 1.0
    counters = json.loads((tmp_path / "a" / "counters.json").read_text())
    assert counters["updates"] > 0 and counters["nonfinite_estimates"] == 0


def test_free_and_no_mcra_flags_change_the_result(dataset_dir: Path, tmp_path: Path) -> None:
    outs = {}
    for name, flags in (("free", ["--free"]), ("raw", ["--no-mcra"]), ("mcra", [])):
        assert main(["replay", str(dataset_dir), "--out", str(tmp_path / name), "--quiet",
                     *flags]) == 0
        outs[name] = read_csv(tmp_path / name / "poses.csv", POSES_COLUMNS)
    truth = read_csv(dataset_dir / "truth.csv", POSES_COLUMNS[:10])
    free = compute_metrics(outs["free"], truth)
    aided = compute_metrics(outs["mcra"], truth)
    assert free.final_horizontal_m > 5.0 * aided.final_horizontal_m
    assert not np.array_equal(outs["raw"], outs["mcra"])


def test_bad_dataset_exits_65(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["replay", str(tmp_path / "empty"), "--out", str(tmp_path / "o"),
                 "--quiet"]) == 65


def test_plot_run_writes_the_paper_figures(dataset_dir: Path, tmp_path: Path) -> None:
    assert main(["replay", str(dataset_dir), "--out", str(tmp_path / "run"), "--quiet"]) == 0
    assert main(["plot", "run", str(tmp_path / "run"), str(dataset_dir),
                 "--out", str(tmp_path / "figs")]) == 0
    names = sorted(p.name for p in (tmp_path / "figs").glob("*.png"))
    assert names == ["run_down.png", "run_errors.png", "run_heading.png", "run_path.png",
                     "run_velocity.png"]
    for name in names:
        assert (tmp_path / "figs" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", "run", str(tmp_path / "missing"), str(dataset_dir),
                 "--out", str(tmp_path / "f2")]) == 65
