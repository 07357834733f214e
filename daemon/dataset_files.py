"""Read and write dataset directories (DESIGN.md section 6) with strict validation.

Nothing is silently dropped: a byte that is not UTF-8, a missing column, a non-numeric, NaN or
infinite value, a sensor value beyond the device's range (the datasheet figures in meta.toml),
or a time that does not increase rejects the file with its path, line number and the reason;
``meta.toml`` is held to the configuration's rules for the same tables (``daemon.limits``).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from daemon import limits
from daemon.schema import SchemaError, build, check_bounds, dumps_toml, to_dict
from daemon.textfile import MIB, TextFileError, decode, read_bytes, read_text, require_regular
from fusion.dataset import (
    IMU_COLUMNS,
    POSES_COLUMNS,
    TRUTH_COLUMNS,
    WHEELS_COLUMNS,
    YAW_GYRO_COLUMNS,
    Dataset,
    DatasetMeta,
    FloatArray,
)

STREAMS: dict[str, tuple[str, ...]] = {
    "imu.csv": IMU_COLUMNS,
    "yaw_gyro.csv": YAW_GYRO_COLUMNS,
    "wheels.csv": WHEELS_COLUMNS,
    "truth.csv": TRUTH_COLUMNS,
}


class DatasetError(ValueError):
    """A dataset file is malformed; the message names the file, the line or key, the reason."""


# A day at 200 Hz is ~2.5 GB of imu.csv; a run of hours is a few hundred MB. The bound keeps a
# wrong path or a device from being read whole into memory.
MAX_CSV_BYTES = 1024 * MIB
MAX_META_BYTES = 1 * MIB
# What the fast path hands to Arrow: decimal numbers, separators, line ends. Anything else (nan,
# inf, names, underscores, which Arrow and Python read differently) takes the slow path, which
# reports the line. Tested by deleting these bytes (bytes.translate: a third of a regex's time).
_PLAIN_BYTES = b"0123456789eE+-., \t\r\n"
_NUMBER = re.compile(r"\s*[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\s*")

# Column -> (largest magnitude, what that limit is) for the streams a sensor measured.
Ranges = Mapping[str, tuple[float, str]]


def sensor_ranges(meta: DatasetMeta) -> dict[str, Ranges]:
    """Per file, the magnitude beyond which a value cannot be a measurement (meta.toml)."""
    s, v = meta.sensors, meta.vehicle
    accel = (s.accel_range_mps2, f"+-{s.accel_range_mps2:g} m/s^2, the accelerometer range "
             "(sensors.accel_range_mps2 in meta.toml)")
    g = math.radians(s.gyro_range_deg_s)
    gyro = (g, f"+-{g:.6g} rad/s, the gyro range of {s.gyro_range_deg_s:g} deg/s "
            "(sensors.gyro_range_deg_s in meta.toml)")
    y = math.radians(s.yaw_gyro_range_deg_s)
    yaw = (y, f"+-{y:.6g} rad/s, the yaw gyro range of {s.yaw_gyro_range_deg_s:g} deg/s "
           "(sensors.yaw_gyro_range_deg_s in meta.toml)")
    top = v.max_speed_mps / v.wheel_radius_m
    wheel = (top, f"+-{top:.6g} rad/s, the top speed vehicle.max_speed_mps "
             f"{v.max_speed_mps:g} m/s at vehicle.wheel_radius_m {v.wheel_radius_m:g} m "
             "(meta.toml)")
    return {
        "imu.csv": {"ax": accel, "ay": accel, "az": accel, "gx": gyro, "gy": gyro, "gz": gyro},
        "yaw_gyro.csv": {"rate": yaw},
        "wheels.csv": {"left_rad_s": wheel, "right_rad_s": wheel},
    }


def _lines(text: str) -> list[str]:
    """The lines split on \n only (as numpy does, so that line numbers agree with an editor's),
    without the empty one after a final line end."""
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    return lines


def _bad_line(path: Path, lines: list[str], columns: int) -> DatasetError:
    """Find the first unparseable data line (the slow path, only taken on error)."""
    for number, line in enumerate(lines[1:], start=2):
        line = line.rstrip("\r")
        if not line.strip():
            return DatasetError(f"{path}:{number}: empty line")
        cells = line.split(",")
        if len(cells) != columns:
            return DatasetError(f"{path}:{number}: expected {columns} values, found {len(cells)}")
        for cell in cells:
            if not _NUMBER.fullmatch(cell):
                try:
                    value = float(cell)
                except ValueError:
                    return DatasetError(f"{path}:{number}: not a number: {cell.strip()!r}")
                if not math.isfinite(value):
                    continue  # reported with its column by the finiteness check
                return DatasetError(f"{path}:{number}: not a plain decimal number: "
                                    f"{cell.strip()!r}")
    return DatasetError(f"{path}:{len(lines)}: could not be parsed")


def _parse_cells(path: Path, lines: list[str], columns: int) -> FloatArray:
    """The slow path: every cell with Python's float, after the checks of :func:`_bad_line`."""
    err = _bad_line(path, lines, columns)
    if not str(err).endswith("could not be parsed"):
        raise err
    return np.array([[float(c) for c in line.rstrip("\r").split(",")] for line in lines[1:]],
                    dtype=np.float64).reshape(len(lines) - 1, columns)


def _fast_parse(body: bytes, rows: int, header: list[str]) -> FloatArray | None:
    """Arrow's CSV reader on plain decimal text of the expected shape (``body``: the bytes
    after the header line); None: take the slow path. Arrow parses a 17-digit decimal with
    fast_float, correctly rounded like Python's float but about six times faster (Python's
    dtoa falls back to big integers beyond 15 digits); the property test
    ``test_fast_and_slow_csv_paths_agree`` holds the two paths to the same floats."""
    if body.translate(None, _PLAIN_BYTES):
        return None  # a byte that is none of those
    import pyarrow as pa  # ~30 ms: only the commands that read CSVs pay it
    import pyarrow.csv as pa_csv

    columns = len(header)
    try:
        table = pa_csv.read_csv(
            pa.py_buffer(body),
            read_options=pa_csv.ReadOptions(column_names=[str(i) for i in range(columns)],
                                            use_threads=False),
            parse_options=pa_csv.ParseOptions(delimiter=",", quote_char=False),
            # An empty cell is no number: no null values, every column a float.
            convert_options=pa_csv.ConvertOptions(
                column_types={str(i): pa.float64() for i in range(columns)},
                null_values=[], strings_can_be_null=False, quoted_strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return None  # a line the slow path will name
    if table.num_rows != rows:  # an empty line Arrow skipped: the slow path names it
        return None
    data = np.empty((rows, columns))
    for i, column in enumerate(table.columns):
        data[:, i] = column.to_numpy()
    return data


def read_csv(path: Path, columns: tuple[str, ...], ranges: Ranges | None = None) -> FloatArray:
    """Read ``path`` into an (n, len(columns)) array, columns reordered to ``columns``.

    ``ranges``: per column, the largest magnitude a measurement can have; beyond it the file
    is rejected with the line (a 1e300 in one cell would otherwise poison every estimate).
    """
    try:
        raw = read_bytes(path, MAX_CSV_BYTES, regular_only=True)
        # The header line as text; the rest is decoded only for the slow path (what the fast
        # path accepts is ASCII).
        newline = raw.find(b"\n")
        first = decode(path, raw if newline < 0 else raw[:newline])
    except TextFileError as exc:
        raise DatasetError(str(exc)) from None
    if not raw:
        raise DatasetError(f"{path}:1: empty file, expected a header row")
    # The data lines as _lines would give them, counted in the bytes: the list of lines (a
    # string each) is only made for the slow path.
    rows = raw.count(b"\n") - (1 if raw.endswith(b"\n") else 0)
    # A UTF-8 byte-order mark (what some spreadsheets write first) is no part of a name.
    header = [h.strip() for h in first.removeprefix("\ufeff").rstrip("\r").split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        raise DatasetError(f"{path}:1: missing column(s) {', '.join(missing)}")
    unknown = [h for h in header if h not in columns]
    if unknown:
        raise DatasetError(f"{path}:1: unknown column(s) {', '.join(unknown)}")
    if len(set(header)) != len(header):
        raise DatasetError(f"{path}:1: a column name appears twice")
    if rows == 0:
        data = np.empty((0, len(header)))
    else:
        fast = _fast_parse(raw[newline + 1:], rows, header)
        if fast is None:
            try:
                text = decode(path, raw)
            except TextFileError as exc:
                raise DatasetError(str(exc)) from None
            fast = _parse_cells(path, _lines(text), len(header))
        data = fast
    bad = ~np.isfinite(data)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DatasetError(
            f"{path}:{row + 2}: column {header[col]} is {float(data[row, col])!r}, must be finite")
    for name, (limit, what) in (ranges or {}).items():
        col = header.index(name)
        beyond = np.abs(data[:, col]) > limit
        if beyond.any():
            row = int(np.argmax(beyond))
            raise DatasetError(f"{path}:{row + 2}: column {name} is "
                               f"{float(data[row, col])!r}, beyond {what}")
    order = [header.index(c) for c in columns]
    data = np.ascontiguousarray(data[:, order])
    if data.shape[0] > 1:
        steps = np.diff(data[:, 0])
        if (steps <= 0).any():
            row = int(np.argmax(steps <= 0)) + 1
            raise DatasetError(
                f"{path}:{row + 2}: time {float(data[row, 0])!r} does not increase "
                f"(previous {float(data[row - 1, 0])!r})")
    return data


def read_poses(path: Path) -> FloatArray:
    """``poses.csv`` as replay writes it (with standard deviations), or in the truth columns."""
    try:
        require_regular(path)
        with path.open("rb") as f:
            first = f.readline(64 * 1024)
    except TextFileError as exc:
        raise DatasetError(str(exc)) from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        header = decode(path, first)
    except TextFileError as exc:
        raise DatasetError(str(exc)) from None
    return read_csv(path, POSES_COLUMNS if "std_north_m" in header else TRUTH_COLUMNS)


STATES_COLUMNS = ("t", "state", "reason")


def write_states(path: Path, states: list[tuple[float, str, str]]) -> None:
    """``states.csv`` of a replay: each change of the poses' state (and degraded reason) with
    the time of the first pose in it."""
    import csv

    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(STATES_COLUMNS)
        w.writerows((repr(t), state, reason) for t, state, reason in states)


def write_csv(path: Path, columns: tuple[str, ...], data: FloatArray) -> None:
    """Write each float in the fewest digits that read back as the same float (Arrow's
    shortest round-trip formatting: ``0.005``, not ``0.0050000000000000001``), about three
    times faster than ``%.17g`` through Python; NaN and infinities as ``nan``, ``inf``."""
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise ValueError(f"{path.name}: data shape {data.shape} does not match {columns}")
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    # Each column's doubles handed over as a buffer (pa.array would import numpy.ma, 9 ms).
    n = data.shape[0]
    table = pa.Table.from_arrays(
        [pa.Array.from_buffers(pa.float64(), n, [None, pa.py_buffer(
            np.ascontiguousarray(data[:, i], dtype=np.float64))]) for i in range(len(columns))],
        names=[str(i) for i in range(len(columns))])
    with path.open("wb") as f:
        f.write((",".join(columns) + "\n").encode())
        pa_csv.write_csv(table, f, write_options=pa_csv.WriteOptions(include_header=False,
                                                                      quoting_style="none"))


def check_meta(meta: DatasetMeta) -> None:
    """The configuration's rules for what the two share (daemon.limits), and the span."""
    limits.check_origin(meta.origin, "origin")
    limits.check_vehicle(meta.vehicle, "vehicle")
    limits.check_sensors(meta.sensors, "sensors")
    check_bounds("initial_heading_deg", meta.initial_heading_deg, {"min": -360.0, "max": 360.0})
    check_bounds("initial_position_std_m", meta.initial_position_std_m,
                 {"gt": 0.0, "max": 1e6})
    check_bounds("initial_heading_std_deg", meta.initial_heading_std_deg,
                 {"gt": 0.0, "max": 180.0})
    check_bounds("alignment_start_s", meta.alignment_start_s, {"min": 0.0, "max": 1e9})
    check_bounds("alignment_end_s", meta.alignment_end_s, {"min": 0.0, "max": 1e9})
    if 0 < meta.alignment_end_s <= meta.alignment_start_s:
        raise SchemaError("alignment_end_s", f"must be after alignment_start_s "
                          f"({meta.alignment_start_s:g}), or 0 for none")


def read_meta(path: Path) -> DatasetMeta:
    try:
        text = read_text(path, MAX_META_BYTES, regular_only=True)
        raw = tomllib.loads(text)
    except TextFileError as exc:
        raise DatasetError(str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise DatasetError(f"{path}: not valid TOML: {exc}") from exc
    vehicle = raw.get("vehicle")
    if isinstance(vehicle, dict):
        # Written by the simulator before it went (nothing used it; daemon.config says so).
        vehicle.pop("wheelbase_m", None)
    try:
        meta = build(DatasetMeta, raw)
        check_meta(meta)
    except SchemaError as exc:
        raise DatasetError(f"{path}: {exc}") from exc
    # Where the data begin and which way the truck faces have no default a dataset could
    # mean (a missing heading read as 0° put a replay 35° off with a sigma of 0.05°); the
    # geometry and the specs default to the nominal truck's and the datasheet's.
    origin = raw.get("origin")
    missing = [key for key, there in (
        ("origin.latitude_deg", isinstance(origin, dict) and "latitude_deg" in origin),
        ("origin.longitude_deg", isinstance(origin, dict) and "longitude_deg" in origin),
        ("origin.height_m", isinstance(origin, dict) and "height_m" in origin),
        ("initial_heading_deg", "initial_heading_deg" in raw)) if not there]
    if missing:
        raise DatasetError(f"{path}: {', '.join(missing)}: required (the pose the data begin "
                           "at)")
    return meta


def write_meta(path: Path, meta: DatasetMeta) -> None:
    path.write_text(dumps_toml(to_dict(meta)), encoding="utf-8")


def read_dataset(directory: Path, truth: bool = True) -> Dataset:
    """Read a dataset directory; ``truth.csv`` is optional (and skipped with ``truth=False``),
    the rest are required."""
    if not directory.is_dir():
        raise DatasetError(f"{directory}: not a directory")
    # meta.toml first: it holds the ranges the sensor files are checked against.
    if not (directory / "meta.toml").exists():
        raise DatasetError(f"{directory / 'meta.toml'}: missing (a dataset needs meta.toml)")
    meta = read_meta(directory / "meta.toml")
    ranges = sensor_ranges(meta)
    streams: dict[str, FloatArray] = {}
    for name, columns in STREAMS.items():
        path = directory / name
        if name == "truth.csv" and not (truth and path.exists()):
            continue
        if not path.exists():
            raise DatasetError(f"{path}: missing (a dataset needs {name})")
        streams[name] = read_csv(path, columns, ranges.get(name))
    return Dataset(imu=streams["imu.csv"], yaw_gyro=streams["yaw_gyro.csv"],
                   wheels=streams["wheels.csv"], meta=meta, truth=streams.get("truth.csv"))


# How far the IMU's sample rate may be from meta.toml's before the dataset is refused: the
# filter scales every noise and the MCRA windows by the stated rate.
IMU_RATE_TOLERANCE = 0.05


def check_navigable(directory: Path, dataset: Dataset) -> list[str]:
    """What a replay needs beyond readable files: IMU samples at the rate meta.toml states,
    and a stationary span that ends inside the data (else the alignment never ends and nothing
    is published). Returns what the replay should warn about: an aiding stream without rows."""
    imu, meta = dataset.imu, dataset.meta
    if imu.shape[0] == 0:
        raise DatasetError(f"{directory / 'imu.csv'}: no data rows (a replay needs IMU samples)")
    rate = meta.sensors.imu_rate_hz
    if imu.shape[0] >= 3:
        measured = 1.0 / float(np.median(np.diff(imu[:, 0])))
        if abs(measured / rate - 1.0) > IMU_RATE_TOLERANCE:
            raise DatasetError(f"{directory / 'meta.toml'}: sensors.imu_rate_hz = {rate:g}, "
                               f"but imu.csv's samples come at {measured:.4g} Hz (the median "
                               f"interval)")
    last = float(imu[-1, 0])
    if meta.alignment_end_s > last + 1.5 / rate:
        raise DatasetError(f"{directory / 'meta.toml'}: alignment_end_s: the stationary span "
                           f"ends at {meta.alignment_end_s:g} s, after the last IMU sample "
                           f"({last:g} s in imu.csv)")
    return [f"{directory / name}: no data rows: the replay has no {what}"
            for name, what, rows in (("yaw_gyro.csv", "yaw gyro aiding", dataset.yaw_gyro),
                                     ("wheels.csv", "wheel aiding", dataset.wheels))
            if rows.shape[0] == 0]


def write_dataset(directory: Path, dataset: Dataset) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    write_csv(directory / "imu.csv", IMU_COLUMNS, dataset.imu)
    write_csv(directory / "yaw_gyro.csv", YAW_GYRO_COLUMNS, dataset.yaw_gyro)
    write_csv(directory / "wheels.csv", WHEELS_COLUMNS, dataset.wheels)
    if dataset.truth is not None:
        write_csv(directory / "truth.csv", TRUTH_COLUMNS, dataset.truth)
    write_meta(directory / "meta.toml", dataset.meta)
