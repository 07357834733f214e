"""``aided-ins simulate``: writes a dataset directory, byte-identical for the same seed."""

from __future__ import annotations

from pathlib import Path

import pytest

from daemon.cli import main
from daemon.dataset_files import read_dataset

FILES = ("imu.csv", "yaw_gyro.csv", "wheels.csv", "truth.csv", "meta.toml")


def test_simulate_writes_the_same_bytes_twice(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("a", "b"):
        code = main(["simulate", "--scenario", "ntu-loop", "--seed", "7",
                     "--out", str(tmp_path / name)])
        assert code == 0
    captured = capsys.readouterr()
    assert "100.0%" in captured.err  # the progress display ran
    assert "ntu-loop" in captured.out and "seed 7" in captured.out
    for file in FILES:
        assert (tmp_path / "a" / file).read_bytes() == (tmp_path / "b" / file).read_bytes()
    ds = read_dataset(tmp_path / "a")
    assert ds.meta.scenario == "ntu-loop" and ds.meta.seed == 7
    assert ds.truth is not None and ds.truth.shape[0] == ds.imu.shape[0]


def test_simulate_other_seed_and_clean_differ(tmp_path: Path) -> None:
    assert main(["simulate", "--scenario", "stationary", "--duration", "5", "--seed", "1",
                 "--quiet", "--out", str(tmp_path / "s1")]) == 0
    assert main(["simulate", "--scenario", "stationary", "--duration", "5", "--seed", "2",
                 "--quiet", "--out", str(tmp_path / "s2")]) == 0
    assert main(["simulate", "--scenario", "stationary", "--duration", "5", "--clean",
                 "--quiet", "--out", str(tmp_path / "c")]) == 0
    imu1, imu2 = (tmp_path / "s1" / "imu.csv").read_bytes(), (tmp_path / "s2" / "imu.csv")
    assert imu1 != imu2.read_bytes()
    clean = read_dataset(tmp_path / "c")
    assert clean.truth is not None and clean.imu.shape[0] == 1001
    assert clean.meta.sensors.gyro_bias_deg_h == 0.0  # meta follows the (absent) errors


def test_simulate_rejects_bad_arguments(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--scenario", "ntu-loop", "--duration", "-5",
                 "--out", str(tmp_path / "x")]) == 64  # argparse's own check of the value
    assert "--duration" in capsys.readouterr().err
    assert main(["simulate", "--scenario", "mars", "--out", str(tmp_path / "y")]) == 64
    assert "figure-eight" in capsys.readouterr().err  # names the choices
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_cli_and_fusion_agree_on_the_scenario_names() -> None:
    from daemon.commands import simulate as command
    from fusion.sim import SCENARIOS

    assert command._SCENARIOS == SCENARIOS
