"""MCAP recorder: contents, flush interval, rotation, full disk; sample records exact."""

from __future__ import annotations

import json
import math
import os
import threading
import time
from pathlib import Path
from typing import BinaryIO

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from daemon.mcap_read import read_recording
from daemon.recorder import Recorder, parse_can_record
from daemon.sample_codec import decode_sample, decode_sample_json, encode_sample, sample_json
from fusion.measurements import ImuSample, WheelSample, YawGyroSample


def test_records_read_back_in_order_with_times(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, 50_000_000, 0.2, {"config": "version = 1\n"}, prefix="truck/nav")
    rec.raw("dmars", 1_000, b"\x7e\x00\x01")
    rec.can(2_000, 0x1A0, b"\x01\x02\x03", False)
    rec.sample(3_000, YawGyroSample(0.5, 0.01, True))
    rec.pose(4_000, b'{"seq":0}')
    rec.status(5_000, b'{"state":"navigating"}')
    rec.close()
    assert rec.error is None and len(rec.paths) == 1
    back = read_recording(rec.paths[0])
    assert back.complete
    assert back.metadata["config"] == "version = 1\n"
    assert [m.topic for m in back.messages] == [
        "/raw/dmars", "/raw/can", "/samples/yaw_gyro", "truck/nav/pose", "truck/nav/status"]
    assert [m.t_mono_ns for m in back.messages] == [1_000, 2_000, 3_000, 4_000, 5_000]
    offset = int(back.metadata["utc_offset_ns"])
    assert back.messages[0].t_utc_ns == 1_000 + offset
    # A sample is logged at its own measurement time (device clock), not at its receipt.
    assert back.messages[2].t_utc_ns == 500_000_000 + offset
    assert abs(offset - (time.time_ns() - time.monotonic_ns())) < 5e9
    assert parse_can_record(back.messages[1].data) == (0x1A0, b"\x01\x02\x03", False)
    assert decode_sample_json(back.messages[2].topic, back.messages[2].data) == YawGyroSample(
        0.5, 0.01, True)
    # A standard MCAP reader (what Foxglove-like tools use) opens it too, with the JSON schema.
    with rec.paths[0].open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c.message_encoding for c in summary.channels.values()}
        assert topics["truck/nav/pose"] == "json"
        assert sum(1 for _ in reader.iter_messages()) == 5


def test_later_messages_are_encoded_by_the_writer_in_their_place(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, 50_000_000, 0.2)
    encoded_in: list[str] = []

    def encode() -> list[tuple[str, bytes]]:
        encoded_in.append(threading.current_thread().name)
        return [("/odom", b"cdr"), ("/tf", b"tf1"), ("/tf", b"tf2")]

    rec.pose(1_000, b'{"seq":0}', log_ns=7_000)
    rec.later(1_000, 7_000, encode)
    rec.status(2_000, b"{}")
    rec.close()
    assert encoded_in == ["recorder"]
    back = read_recording(rec.paths[0])
    assert [(m.topic, m.data) for m in back.messages] == [
        ("truck/nav/pose", b'{"seq":0}'), ("/odom", b"cdr"), ("/tf", b"tf1"), ("/tf", b"tf2"),
        ("truck/nav/status", b"{}")]
    assert [m.t_utc_ns for m in back.messages[:4]] == [7_000] * 4
    assert rec.stats.messages == 5


def test_a_failing_later_encoder_loses_its_messages_only_and_says_so(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    rec = Recorder(tmp_path, 50_000_000, 0.2)

    def encode() -> list[tuple[str, bytes]]:
        raise ValueError("no such frame")

    rec.raw("kvh", 1_000, b"x")
    rec.later(2_000, 2_000, encode)  # returns at once: the writer calls it
    rec.raw("kvh", 3_000, b"y")
    rec.close()
    assert rec.error is None
    assert rec.stats.dropped == 1 and rec.stats.messages == 2
    assert [m.data for m in read_recording(rec.paths[0]).messages] == [b"x", b"y"]
    failures = [r for r in caplog.records if "could not be encoded" in r.getMessage()]
    assert len(failures) == 1
    exc_info = failures[0].exc_info
    assert isinstance(exc_info, tuple) and "no such frame" in str(exc_info[1])


def test_flushes_within_the_interval_while_open(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, 50_000_000, 0.3)
    for i in range(50):
        rec.raw("kvh", i, b"      0.000123   1\r\n")
    # The file is still open (no footer), yet everything written is readable within about a
    # flush interval: a crash then would lose nothing older than that.
    t0 = time.monotonic()
    partial = None
    while time.monotonic() - t0 < 5.0:
        time.sleep(0.05)
        back = read_recording(rec.paths[0]) if rec.paths else None
        if back is not None and len(back.messages) == 50:
            partial = back
            break
    assert partial is not None and not partial.complete
    assert time.monotonic() - t0 < 0.3 + 1.0  # the interval, plus scheduling slack
    rec.close()
    assert read_recording(rec.paths[0]).complete


def test_torn_file_keeps_the_complete_chunks(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, 50_000_000, 0.2)
    for i in range(20):
        rec.raw("kvh", i, b"x" * 20)
    time.sleep(0.6)
    first_flush = rec.paths[0].stat().st_size
    for i in range(20, 40):
        rec.raw("kvh", i, b"y" * 20)
    rec.close()
    data = rec.paths[0].read_bytes()
    assert len(data) > first_flush + 30
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: first_flush + 30])  # torn inside the second chunk
    back = read_recording(cut)
    assert not back.complete
    assert [m.t_mono_ns for m in back.messages] == list(range(20))


def test_rotates_by_size(tmp_path: Path) -> None:
    rec = Recorder(tmp_path, 40_000, 0.1)
    for i in range(300):  # 300 kB of incompressible payload in total
        rec.raw("dmars", i, os.urandom(1000))
    rec.close()
    assert len(rec.paths) >= 3
    total = []
    for p in rec.paths:
        back = read_recording(p)
        assert back.complete
        total += [m.t_mono_ns for m in back.messages]
    assert total == list(range(300))


def test_full_disk_stops_recording_and_says_so(tmp_path: Path) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("/dev/full is not available")

    def full(_path: Path) -> BinaryIO:
        return Path("/dev/full").open("wb")

    rec = Recorder(tmp_path, 50_000_000, 0.1, opener=full)
    t0 = time.monotonic()
    for i in range(200):
        rec.raw("dmars", i, b"z" * 100)
        time.sleep(0.002)
    while rec.error is None and time.monotonic() - t0 < 4.0:
        time.sleep(0.02)
    assert rec.error is not None and "disk full" in rec.error
    for i in range(1000):  # producers never block or raise afterwards
        rec.raw("dmars", i, b"z" * 100)
    rec.close()
    assert time.monotonic() - t0 < 5
    assert not rec.active


finite = st.floats(allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(st.one_of(
    st.builds(ImuSample, finite, finite, finite, finite, finite, finite, finite,
              st.integers(0, 255), st.integers(-1, 2**40)),
    st.builds(YawGyroSample, finite, finite, st.booleans()),
    st.builds(WheelSample, finite, finite, finite, st.booleans()),
))
def test_sample_records_are_exact(sample: ImuSample | YawGyroSample | WheelSample) -> None:
    assert decode_sample(encode_sample(sample)) == sample
    assert decode_sample_json(*sample_json(sample)) == sample


def _dumps_oracle(sample: ImuSample | YawGyroSample | WheelSample) -> bytes:
    """The JSON the codec wrote before it wrote the text itself: json.dumps of the fields,
    non-finite floats as their names."""
    def out(x: object) -> object:
        if isinstance(x, float) and not math.isfinite(x):
            return "NaN" if math.isnan(x) else ("Infinity" if x > 0 else "-Infinity")
        return x
    obj = {f: out(getattr(sample, f)) for f in sample.__dataclass_fields__}
    return json.dumps(obj, separators=(",", ":")).encode()


@settings(max_examples=300, deadline=None)
@given(st.one_of(
    st.builds(ImuSample, st.floats(), st.floats(), st.floats(), st.floats(), st.floats(),
              st.floats(), st.floats(), st.integers(0, 255), st.integers(-1, 2**40)),
    st.builds(YawGyroSample, st.floats(), st.floats(), st.booleans()),
    st.builds(WheelSample, st.floats(), st.floats(), st.floats(), st.booleans(),
              st.integers(-1, 2**16), st.integers(-1, 2**16), st.integers(0, 2**16)),
))
def test_sample_json_is_the_bytes_json_dumps_writes(
        sample: ImuSample | YawGyroSample | WheelSample) -> None:
    assert sample_json(sample)[1] == _dumps_oracle(sample)


def test_sample_nan_survives() -> None:
    back = decode_sample(encode_sample(YawGyroSample(1.0, math.nan, False)))
    assert isinstance(back, YawGyroSample) and math.isnan(back.rate_rad_s) and not back.valid
    topic, data = sample_json(ImuSample(1.0, math.nan, math.inf, -math.inf, 0.0, 0.0, 0.0))
    json.loads(data, parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))  # strict JSON
    imu = decode_sample_json(topic, data)
    assert isinstance(imu, ImuSample) and math.isnan(imu.ax)
    assert (imu.ay, imu.az) == (math.inf, -math.inf)
