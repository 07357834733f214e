"""Dataset directories: round trip and every kind of malformed file."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from daemon.dataset_files import (
    DatasetError,
    _fast_parse,
    _parse_cells,
    read_csv,
    read_dataset,
    write_csv,
    write_dataset,
)
from fusion.dataset import IMU_COLUMNS, Dataset, DatasetMeta, VehicleGeometry


def make_dataset(with_truth: bool = True) -> Dataset:
    rng = np.random.default_rng(7)
    t = np.arange(20) / 200.0
    # Within the sensors' ranges (meta.toml's figures; read_dataset checks them).
    imu = np.column_stack([t, rng.normal(size=(20, 3)), 0.1 * rng.normal(size=(20, 3))])
    yaw = np.column_stack([t[::2], rng.normal(size=10) * 1e-3])
    wheels = np.column_stack([t[::2], rng.normal(size=(10, 2))])
    truth = np.column_stack([t, rng.normal(size=(20, 9))]) if with_truth else None
    # The stationary span inside the data (read_dataset checks that too).
    meta = DatasetMeta(initial_heading_deg=12.5, alignment_end_s=0.05, scenario="unit", seed=3,
                       vehicle=VehicleGeometry(wheel_radius_m=0.351, ticks_per_rev=1000))
    return Dataset(imu=imu, yaw_gyro=yaw, wheels=wheels, meta=meta, truth=truth)


@pytest.mark.parametrize("with_truth", [True, False])
def test_round_trip_is_exact(tmp_path, with_truth):
    ds = make_dataset(with_truth)
    write_dataset(tmp_path / "run", ds)
    back = read_dataset(tmp_path / "run")
    assert np.array_equal(back.imu, ds.imu)
    assert np.array_equal(back.yaw_gyro, ds.yaw_gyro)
    assert np.array_equal(back.wheels, ds.wheels)
    if with_truth:
        assert np.array_equal(back.truth, ds.truth)
    else:
        assert back.truth is None
    assert back.meta == ds.meta


def write(tmp_path, text):
    p = tmp_path / "imu.csv"
    p.write_text(text)
    return p


HEADER = "t,ax,ay,az,gx,gy,gz\n"


def test_columns_may_come_in_any_order(tmp_path):
    p = write(tmp_path, "gz,t,ax,ay,az,gx,gy\n6,0,1,2,3,4,5\n")
    assert read_csv(p, IMU_COLUMNS).tolist() == [[0, 1, 2, 3, 4, 5, 6]]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,ax,ay,az,gx,gy\n0,1,2,3,4,5\n", r"imu.csv:1: missing column\(s\) gz"),
        (HEADER + "0,1,2,3,4,5,6\n0.01,1,x,3,4,5,6\n", r"imu.csv:3: not a number: 'x'"),
        (HEADER + "0,1,2,3,4,5,6\n0.01,1,nan,3,4,5,6\n", r"imu.csv:3: column ay is nan"),
        (HEADER + "0,1,2,3,4,5,inf\n", r"imu.csv:2: column gz is inf"),
        (HEADER + "0,1,2,3,4,5,6\n0.02,1,2,3,4,5,6\n0.01,1,2,3,4,5,6\n",
         r"imu.csv:4: time 0.01 does not increase"),
        (HEADER + "0,1,2,3,4,5,6\n0,1,2,3,4,5,6\n", r"imu.csv:3: time 0.0 does not increase"),
        (HEADER + "0,1,2,3,4,5,6\n0.01,1,2,3,4,5\n", r"imu.csv:3: expected 7 values, found 6"),
        ("", r"imu.csv:1: empty file"),
        ("t,ax,ay,az,gx,gy,gz,extra\n", r"imu.csv:1: unknown column\(s\) extra"),
    ],
)
def test_malformed_files_are_rejected_with_line_and_reason(tmp_path, text, message):
    p = write(tmp_path, text)
    with pytest.raises(DatasetError, match=message):
        read_csv(p, IMU_COLUMNS)


def test_missing_stream_file_is_named(tmp_path):
    write_dataset(tmp_path, make_dataset())
    (tmp_path / "wheels.csv").unlink()
    with pytest.raises(DatasetError, match=r"wheels.csv: missing"):
        read_dataset(tmp_path)


@pytest.mark.parametrize(
    ("meta", "message"),
    [
        ("[vehicle]\nwheel_radius = 0.3\n", r"vehicle.wheel_radius: unknown key"),
        ("[vehicle]\nwheel_radius_m = 'big'\n", r"vehicle.wheel_radius_m: must be a number"),
        ("seed = [\n", r"not valid TOML"),
    ],
)
def test_bad_meta_is_rejected(tmp_path, meta, message):
    write_dataset(tmp_path, make_dataset())
    (tmp_path / "meta.toml").write_text(meta)
    with pytest.raises(DatasetError, match=message):
        read_dataset(tmp_path)


_ANY_FLOAT = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(_ANY_FLOAT, _ANY_FLOAT), min_size=1, max_size=30))
def test_any_finite_float_is_written_and_read_back_exactly(tmp_path_factory, rows):
    """write_csv's shortest digits and read_csv's fast path, over subnormals, -0.0, extremes."""
    t = np.arange(len(rows), dtype=np.float64)  # read_csv holds the first column to increase
    data = np.column_stack([t, np.array(rows, dtype=np.float64)])
    path = tmp_path_factory.mktemp("csv") / "three.csv"
    write_csv(path, ("t", "a", "b"), data)
    back = read_csv(path, ("t", "a", "b"))
    assert np.array_equal(back.view(np.uint64), data.view(np.uint64))  # -0.0 too


# Cells built from the bytes the fast path accepts, most of them numbers in every spelling.
_CELL = st.one_of(
    _ANY_FLOAT.map(repr), _ANY_FLOAT.map(lambda x: f"{x:.17g}"),
    _ANY_FLOAT.map(lambda x: f"{x:.25e}"), st.integers(-10**30, 10**30).map(str),
    st.text(alphabet="0123456789eE+-. \t", max_size=8))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_CELL, _CELL), min_size=1, max_size=5), st.sampled_from(["\n", "\r\n"]))
def test_fast_and_slow_csv_paths_agree(rows, newline):
    """Arrow's reader (the fast path) gives the floats Python's float gives (the slow path),
    or declines; it never accepts a cell the slow path rejects."""
    body = "".join(",".join(r) + newline for r in rows)
    text = "a,b\n" + body
    fast = _fast_parse(body.encode(), len(rows), ["a", "b"])
    lines = text.split("\n")[:-1]
    try:
        slow = _parse_cells(Path("x.csv"), lines, 2)
    except DatasetError:
        assert fast is None
        return
    if fast is not None:
        assert np.array_equal(fast.view(np.uint64), slow.view(np.uint64))
