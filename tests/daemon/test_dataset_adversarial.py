"""Dataset inputs the readers were not written for: each is exit 65 with file:line or key.

A small valid dataset is written, one file is spoiled per case, and ``aided-ins replay`` (and
``evaluate`` for the pose files) must refuse it with one message naming the file and the line
or the meta.toml key; nothing is dropped silently and nothing ends in a traceback.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from daemon.cli import main
from daemon.dataset_files import read_dataset, write_csv, write_dataset
from fusion.dataset import POSES_COLUMNS, Dataset, DatasetMeta


def _dataset() -> Dataset:
    t = np.arange(400) / 200.0
    n = len(t)
    imu = np.column_stack([t, np.zeros(n), np.zeros(n), np.full(n, -9.78), np.zeros((n, 3))])
    tw = t[::2]
    yaw = np.column_stack([tw, np.zeros(len(tw))])
    wheels = np.column_stack([tw, np.full(len(tw), 5.0), np.full(len(tw), 5.0)])
    truth = np.column_stack([t, np.zeros((n, 9))])
    return Dataset(imu=imu, yaw_gyro=yaw, wheels=wheels, meta=DatasetMeta(), truth=truth)


def _edit_line(name: str, line: int, column: int, value: str) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:
        p = d / name
        lines = p.read_text().split("\n")
        cells = lines[line - 1].split(",")
        cells[column] = value
        lines[line - 1] = ",".join(cells)
        p.write_text("\n".join(lines))
    return spoil


def _meta(old: str, new: str) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:
        p = d / "meta.toml"
        text = p.read_text()
        assert old in text, text
        p.write_text(text.replace(old, new, 1))
    return spoil


def _bytes(name: str, at_line: int, data: bytes) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:
        p = d / name
        lines = p.read_bytes().split(b"\n")
        lines[at_line - 1] += data
        p.write_bytes(b"\n".join(lines))
    return spoil


def _utf16(name: str) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:
        p = d / name
        p.write_bytes(p.read_text().encode("utf-16"))
    return spoil


def _dev_zero(d: Path) -> None:
    (d / "imu.csv").unlink()
    os.symlink("/dev/zero", d / "imu.csv")


def _remove(name: str) -> Callable[[Path], None]:
    return lambda d: (d / name).unlink()


def _fifo(name: str) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:  # no one writes to it: opening it would block for ever
        (d / name).unlink()
        os.mkfifo(d / name)
    return spoil


def _header_only(name: str) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:
        p = d / name
        p.write_text(p.read_text().split("\n")[0] + "\n")
    return spoil


def _every_other_row(name: str) -> Callable[[Path], None]:
    def spoil(d: Path) -> None:
        lines = (d / name).read_text().splitlines()
        (d / name).write_text("\n".join(lines[:1] + lines[2::2]) + "\n")
    return spoil


# (id, spoil, what the message names)
CASES: list[tuple[str, Callable[[Path], None], str]] = [
    ("meta-zero-radius", _meta("wheel_radius_m = 0.36", "wheel_radius_m = 0.0"),
     "meta.toml: vehicle.wheel_radius_m: must be >= 0.05"),
    ("meta-negative-track", _meta("rear_track_m = 1.6", "rear_track_m = -1.6"),
     "meta.toml: vehicle.rear_track_m"),
    ("meta-bias-1e308", _meta("gyro_bias_deg_h = 5.0", "gyro_bias_deg_h = 1e308"),
     "meta.toml: sensors.gyro_bias_deg_h: must be <= "),
    ("meta-rate-zero", _meta("imu_rate_hz = 200.0", "imu_rate_hz = 0.0"),
     "meta.toml: sensors.imu_rate_hz"),
    ("meta-latitude", _meta("latitude_deg = 1.3483", "latitude_deg = 91.0"),
     "meta.toml: origin.latitude_deg"),
    ("meta-span-backwards", _meta("alignment_end_s = 0.0", "alignment_end_s = -5.0"),
     "meta.toml: alignment_end_s"),
    ("meta-span-after-data", _meta("alignment_end_s = 0.0", "alignment_end_s = 5.0"),
     "meta.toml: alignment_end_s: the stationary span ends at 5 s, after the last IMU sample"),
    ("meta-non-utf8", _bytes("meta.toml", 2, b" # caf\xe9"), "meta.toml:2: byte 0xe9"),
    ("meta-unknown-key", _meta("[vehicle]", "[vehicle]\ncolour = 'red'"),
     "meta.toml: vehicle.colour: unknown key"),
    ("meta-missing", _remove("meta.toml"), "meta.toml: missing"),
    ("meta-no-heading", _meta("initial_heading_deg = 0.0\n", ""),
     "meta.toml: initial_heading_deg: required"),
    ("meta-empty", lambda d: (d / "meta.toml").write_text(""),
     "meta.toml: origin.latitude_deg, origin.longitude_deg, origin.height_m, "
     "initial_heading_deg: required"),
    ("imu-cell-1e300", _edit_line("imu.csv", 50, 1, "1e300"),
     "imu.csv:50: column ax is 1e+300, beyond +-19.6 m/s^2"),
    ("imu-gyro-beyond-range", _edit_line("imu.csv", 7, 6, "2.0"),
     "imu.csv:7: column gz is 2.0, beyond +-1.5708 rad/s"),
    ("imu-overflow-to-inf", _edit_line("imu.csv", 9, 2, "1e999"), "imu.csv:9: column ay is inf"),
    ("wheel-cell-1e20", _edit_line("wheels.csv", 30, 1, "1e20"),
     "wheels.csv:30: column left_rad_s is 1e+20, beyond"),
    ("yaw-rate-beyond-range", _edit_line("yaw_gyro.csv", 12, 1, "-100"),
     "yaw_gyro.csv:12: column rate is -100.0, beyond"),
    ("imu-non-utf8", _bytes("imu.csv", 33, b"\xe9"), "imu.csv:33: byte 0xe9"),
    ("imu-utf16", _utf16("imu.csv"), "imu.csv:1: byte 0xff"),
    ("imu-underscore-number", _edit_line("imu.csv", 21, 3, "1_0"),
     "imu.csv:21: not a plain decimal number: '1_0'"),
    ("imu-nul-byte", _bytes("imu.csv", 5, b"\x00"), "imu.csv:5: not a number"),
    ("imu-dev-zero", _dev_zero, "imu.csv: not a regular file"),
    ("imu-missing", _remove("imu.csv"), "imu.csv: missing"),
    ("wheels-fifo", _fifo("wheels.csv"), "wheels.csv: not a regular file"),
    ("imu-header-only", _header_only("imu.csv"), "imu.csv: no data rows"),
    ("imu-rate-not-meta", _every_other_row("imu.csv"),
     "meta.toml: sensors.imu_rate_hz = 200, but imu.csv's samples come at 100 Hz"),
    ("wheels-short-line", _edit_line("wheels.csv", 4, 2, ""), "wheels.csv:4: not a number"),
]


@pytest.fixture(scope="module")
def valid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("valid")
    write_dataset(d, _dataset())
    read_dataset(d)  # the base passes: each case below fails for its spoiled file only
    return d


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


@pytest.mark.parametrize(("case", "spoil", "expected"), CASES, ids=[c[0] for c in CASES])
def test_replay_exits_65_naming_file_and_line(case: str, spoil: Callable[[Path], None],
                                              expected: str, valid: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    d = _copy(valid, tmp_path / "run")
    spoil(d)
    assert main(["replay", str(d), "--out", str(tmp_path / "out"), "--quiet"]) == 65
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{d}/" in err and expected in err, err


@pytest.mark.parametrize(("spoil", "expected"), [
    (_bytes("poses.csv", 1, b"\xff"), "poses.csv:1: byte 0xff"),
    (_bytes("poses.csv", 3, b"\xe9"), "poses.csv:3: byte 0xe9"),
    (_edit_line("poses.csv", 4, 2, "nan"), "poses.csv:4: column east_m is nan"),
    (_edit_line("truth.csv", 6, 1, "x"), "truth.csv:6: not a number: 'x'"),
    (_remove("truth.csv"), "truth.csv: no such file"),
    (_fifo("poses.csv"), "poses.csv: not a regular file"),
    (_header_only("truth.csv"), "no data rows in the truth"),
    (_header_only("poses.csv"), "no data rows in the poses"),
], ids=["poses-header-byte", "poses-body-byte", "poses-nan", "truth-text", "truth-missing",
        "poses-fifo", "truth-header-only", "poses-header-only"])
def test_evaluate_exits_65_naming_file_and_line(spoil: Callable[[Path], None], expected: str,
                                                valid: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    d = _copy(valid, tmp_path / "run")
    rows = np.column_stack([np.arange(10) / 10.0, np.zeros((10, len(POSES_COLUMNS) - 1))])
    write_csv(d / "poses.csv", POSES_COLUMNS, rows)
    spoil(d)
    assert main(["evaluate", str(d / "poses.csv"), str(d / "truth.csv")]) == 65
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err


def test_simulated_datasets_pass_the_same_rules(tmp_path: Path) -> None:
    # What simulate writes is read back under the ranges and the meta.toml rules.
    assert main(["simulate", "--scenario", "figure-eight", "--seed", "0", "--out",
                 str(tmp_path / "sim"), "--quiet"]) == 0
    ds = read_dataset(tmp_path / "sim")
    assert ds.imu.shape[0] > 1000


def test_a_meta_toml_written_before_wheelbase_went_still_reads(tmp_path: Path) -> None:
    # The simulator wrote vehicle.wheelbase_m until nothing used it; a configuration is told
    # it was removed (tests/daemon/test_config_adversarial.py), a dataset keeps reading.
    write_dataset(tmp_path, _dataset())
    _meta("[vehicle]\n", "[vehicle]\nwheelbase_m = 3.2\n")(tmp_path)
    assert read_dataset(tmp_path).meta.vehicle == DatasetMeta().vehicle


def test_an_aiding_stream_without_rows_is_replayed_with_a_warning(
        valid: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = _copy(valid, tmp_path / "run")
    _header_only("wheels.csv")(d)
    main(["replay", str(d), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert f"warning: {d}/wheels.csv: no data rows: the replay has no wheel aiding" in err, err


def test_a_byte_order_mark_before_the_header_is_no_part_of_a_name(valid: Path,
                                                                   tmp_path: Path) -> None:
    d = _copy(valid, tmp_path / "run")
    (d / "imu.csv").write_bytes(b"\xef\xbb\xbf" + (d / "imu.csv").read_bytes())
    assert np.array_equal(read_dataset(d).imu, read_dataset(valid).imu)
