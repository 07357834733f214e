"""Read and write dataset directories (DESIGN.md section 6) with strict validation.

Nothing is silently dropped: a missing column, a non-numeric, NaN or infinite value, or a time
that does not increase rejects the file with its path, line number and the reason.
"""

from __future__ import annotations

import io
import tomllib
from pathlib import Path

import numpy as np

from daemon.schema import SchemaError, build, dumps_toml, to_dict
from fusion.dataset import (
    IMU_COLUMNS,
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
    """A dataset file is malformed; the message names the file, the line and the reason."""


def _bad_line(path: Path, lines: list[str], columns: int) -> DatasetError:
    """Find the first unparseable data line (the slow path, only taken on error)."""
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            return DatasetError(f"{path}:{number}: empty line")
        cells = line.split(",")
        if len(cells) != columns:
            return DatasetError(f"{path}:{number}: expected {columns} values, found {len(cells)}")
        for cell in cells:
            try:
                float(cell)
            except ValueError:
                return DatasetError(f"{path}:{number}: not a number: {cell.strip()!r}")
    return DatasetError(f"{path}: could not be parsed")


def read_csv(path: Path, columns: tuple[str, ...]) -> FloatArray:
    """Read ``path`` into an (n, len(columns)) array, columns reordered to ``columns``."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read: {exc.strerror}") from exc
    lines = text.splitlines()
    if not lines:
        raise DatasetError(f"{path}:1: empty file, expected a header row")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        raise DatasetError(f"{path}:1: missing column(s) {', '.join(missing)}")
    unknown = [h for h in header if h not in columns]
    if unknown:
        raise DatasetError(f"{path}:1: unknown column(s) {', '.join(unknown)}")
    if len(set(header)) != len(header):
        raise DatasetError(f"{path}:1: a column name appears twice")
    if len(lines) == 1:
        data = np.empty((0, len(header)))
    else:
        try:
            data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2,
                              dtype=np.float64)
        except ValueError:
            raise _bad_line(path, lines, len(header)) from None
        if data.shape[0] != len(lines) - 1 or data.shape[1] != len(header):
            raise _bad_line(path, lines, len(header))
    bad = ~np.isfinite(data)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DatasetError(
            f"{path}:{row + 2}: column {header[col]} is {float(data[row, col])!r}, must be finite")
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


def write_csv(path: Path, columns: tuple[str, ...], data: FloatArray) -> None:
    """Write with 17 significant digits so that reading back gives the same floats."""
    if data.ndim != 2 or data.shape[1] != len(columns):
        raise ValueError(f"{path.name}: data shape {data.shape} does not match {columns}")
    # One format string per row and one write: a third faster than np.savetxt, whose
    # per-row work is this same formatting plus a write call.
    row = ",".join(["%.17g"] * len(columns))
    lines = [",".join(columns), *[row % tuple(r) for r in data.tolist()], ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def read_meta(path: Path) -> DatasetMeta:
    try:
        with path.open("rb") as f:
            raw = tomllib.load(f)
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise DatasetError(f"{path}: not valid TOML: {exc}") from exc
    try:
        return build(DatasetMeta, raw)
    except SchemaError as exc:
        raise DatasetError(f"{path}: {exc}") from exc


def write_meta(path: Path, meta: DatasetMeta) -> None:
    path.write_text(dumps_toml(to_dict(meta)), encoding="utf-8")


def read_dataset(directory: Path, truth: bool = True) -> Dataset:
    """Read a dataset directory; ``truth.csv`` is optional (and skipped with ``truth=False``),
    the rest are required."""
    if not directory.is_dir():
        raise DatasetError(f"{directory}: not a directory")
    streams: dict[str, FloatArray] = {}
    for name, columns in STREAMS.items():
        path = directory / name
        if name == "truth.csv" and not (truth and path.exists()):
            continue
        if not path.exists():
            raise DatasetError(f"{path}: missing (a dataset needs {name})")
        streams[name] = read_csv(path, columns)
    meta = read_meta(directory / "meta.toml")
    return Dataset(imu=streams["imu.csv"], yaw_gyro=streams["yaw_gyro.csv"],
                   wheels=streams["wheels.csv"], meta=meta, truth=streams.get("truth.csv"))


def write_dataset(directory: Path, dataset: Dataset) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    write_csv(directory / "imu.csv", IMU_COLUMNS, dataset.imu)
    write_csv(directory / "yaw_gyro.csv", YAW_GYRO_COLUMNS, dataset.yaw_gyro)
    write_csv(directory / "wheels.csv", WHEELS_COLUMNS, dataset.wheels)
    if dataset.truth is not None:
        write_csv(directory / "truth.csv", TRUTH_COLUMNS, dataset.truth)
    write_meta(directory / "meta.toml", dataset.meta)
