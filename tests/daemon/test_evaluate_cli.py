"""``aided-ins evaluate`` end to end through the command line."""

import json

import numpy as np

from daemon.cli import main
from daemon.dataset_files import write_csv
from fusion.dataset import POSES_COLUMNS, TRUTH_COLUMNS


def test_evaluate_prints_json_with_the_documented_keys(tmp_path, capsys):
    t = np.arange(3.0)
    truth = np.zeros((3, 10))
    truth[:, 0] = t
    truth[:, 1] = [0.0, 10.0, 20.0]
    poses = np.zeros((3, len(POSES_COLUMNS)))
    poses[:, :10] = truth
    poses[:, 2] = [0.0, 1.0, 2.0]  # east error grows to 2 m
    write_csv(tmp_path / "truth.csv", TRUTH_COLUMNS, truth)
    write_csv(tmp_path / "poses.csv", POSES_COLUMNS, poses)
    assert main(["evaluate", str(tmp_path / "poses.csv"), str(tmp_path / "truth.csv"),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {
        "mean_abs_north_m", "mean_abs_east_m", "mean_abs_down_m", "mean_abs_vn_mps",
        "mean_abs_ve_mps", "mean_abs_vd_mps", "mean_abs_heading_deg", "final_horizontal_m",
        "rms_horizontal_m", "distance_m", "final_percent_of_distance",
    }
    assert out["mean_abs_east_m"] == 1.0
    assert out["final_percent_of_distance"] == 10.0


def test_evaluate_reports_bad_file_and_exits_65(tmp_path, capsys):
    (tmp_path / "poses.csv").write_text("t,north_m\n0,1\n")
    (tmp_path / "truth.csv").write_text("t\n")
    assert main(["evaluate", str(tmp_path / "poses.csv"), str(tmp_path / "truth.csv")]) == 65
    assert "missing column" in capsys.readouterr().err
