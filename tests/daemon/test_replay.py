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


def _cut_at_speed(src: Path, dst: Path, t_cut: float) -> None:
    """The dataset from ``t_cut`` on, cut as text from the files (not by the simulator or any
    pipeline code): rows before ``t_cut`` dropped, the origin moved to where the truck is then
    (a flat-earth shift, metres off at most at this distance), the heading set to its heading
    then (a compass would give it), the alignment span removed from meta.toml."""
    import math
    import re

    dst.mkdir()
    truth_rows = [line.split(",") for line in (src / "truth.csv").read_text().splitlines()[1:]]
    at = next(r for r in truth_rows if float(r[0]) >= t_cut)
    north, east, down, heading = float(at[1]), float(at[2]), float(at[3]), float(at[9])
    for name in ("imu.csv", "wheels.csv", "yaw_gyro.csv", "truth.csv"):
        lines = (src / name).read_text().splitlines()
        kept = [lines[0]]
        for line in lines[1:]:
            cols = line.split(",")
            if float(cols[0]) < t_cut:
                continue
            if name == "truth.csv":  # about the new origin
                cols[1:4] = [repr(float(cols[1]) - north), repr(float(cols[2]) - east),
                             repr(float(cols[3]) - down)]
            kept.append(",".join(cols))
        (dst / name).write_text("\n".join(kept) + "\n")
    meta = (src / "meta.toml").read_text()
    lat = float(re.search(r"latitude_deg = (\S+)", meta).group(1))  # type: ignore[union-attr]
    lon = float(re.search(r"longitude_deg = (\S+)", meta).group(1))  # type: ignore[union-attr]
    h = float(re.search(r"height_m = (\S+)", meta).group(1))  # type: ignore[union-attr]
    r_earth = 6_378_137.0
    meta = re.sub(r"latitude_deg = \S+", f"latitude_deg = {lat + math.degrees(north / r_earth)!r}",
                  meta)
    meta = re.sub(r"longitude_deg = \S+", "longitude_deg = "
                  f"{lon + math.degrees(east / (r_earth * math.cos(math.radians(lat))))!r}", meta)
    meta = re.sub(r"height_m = \S+", f"height_m = {h - down!r}", meta, count=1)
    meta = re.sub(r"initial_heading_deg = \S+", f"initial_heading_deg = {heading!r}", meta)
    meta = re.sub(r"alignment_(start|end)_s = \S+\n", "", meta)
    (dst / "meta.toml").write_text(meta)


def test_a_dataset_starting_at_speed_navigates_and_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = simulate("ntu-loop", seed=3).dataset
    write_dataset(tmp_path / "whole", run)
    _cut_at_speed(tmp_path / "whole", tmp_path / "moving", 100.0)  # 7.5 m/s, heading 125 deg
    assert "alignment" not in (tmp_path / "moving" / "meta.toml").read_text()
    assert main(["replay", str(tmp_path / "moving"), "--out", str(tmp_path / "out"),
                 "--mode", "extended", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "in motion at 7." in printed, printed
    status = json.loads((tmp_path / "out" / "status.json").read_text())
    assert status["start"]["way"] == "in-motion"
    poses = read_csv(tmp_path / "out" / "poses.csv", POSES_COLUMNS)
    truth = read_csv(tmp_path / "moving" / "truth.csv", POSES_COLUMNS[:10])
    assert poses[0, 0] < 101.0  # navigating within a second of the data
    from fusion.metrics import consistency

    m = compute_metrics(poses, truth)
    assert m.mean_abs_north_m < 1.0 and m.mean_abs_east_m < 1.0, m
    assert min(consistency(poses, truth).values()) >= 0.99


def test_a_state_that_stops_being_a_number_fails_the_replay_naming_the_time(
        dataset_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # What the pipeline counts (tests/fusion/test_pipeline.py spoils its state to get there)
    # must not end in exit 0 with poses that quietly skip the restart.
    import fusion.replay

    real = fusion.replay.replay

    def spoiled(*args: object, **kwargs: object) -> object:
        poses, pipe = real(*args, **kwargs)  # type: ignore[arg-type]
        pipe.counters.nonfinite_estimates = 1
        pipe.nonfinite_t = 81.25
        return poses, pipe

    monkeypatch.setattr(fusion.replay, "replay", spoiled)
    assert main(["replay", str(dataset_dir), "--out", str(tmp_path / "o"), "--quiet"]) == 65
    err = capsys.readouterr().err
    assert "imu.csv" in err and "t=81.250 s" in err, err
    assert (tmp_path / "o" / "poses.csv").exists()  # written all the same: nothing is lost


def test_the_replay_writes_each_change_of_state_with_its_reason(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A tuner sees when the poses were degraded, and why, without cutting the dataset."""
    import dataclasses

    run = simulate("ntu-loop", seed=3).dataset
    gap = (run.imu[:, 0] > 88.0) & (run.imu[:, 0] < 91.0)  # the IMU silent for 3 s
    write_dataset(tmp_path / "gap", dataclasses.replace(run, imu=run.imu[~gap]))
    assert main(["replay", str(tmp_path / "gap"), "--out", str(tmp_path / "out"),
                 "--mode", "extended", "--quiet"]) == 0
    assert "states: navigating 98." in capsys.readouterr().out
    lines = (tmp_path / "out" / "states.csv").read_text().splitlines()
    assert lines[0] == "t,state,reason" and lines[1].endswith(",navigating,")
    changes = [line.split(",") for line in lines[1:]]
    outage = [c for c in changes if c[1:] == ["degraded", "imu outage"]]
    assert len(outage) == 1 and 90.9 < float(outage[0][0]) < 91.1, changes
    assert changes[-1][1:] == ["navigating", ""]
    assert np.all(np.diff([float(c[0]) for c in changes]) > 0)
