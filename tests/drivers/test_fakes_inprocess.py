"""Fake devices without a pty: their bytes decode to their input, faults do what they say."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.dmars import FrameCodec
from drivers.fake_base import FaultInjector, Faults, sample_schedule
from drivers.fake_dmars import FakeDmars
from drivers.fake_kvh import FakeKvh
from drivers.fake_wheels import FakeWheels
from drivers.kvh import DspAsciiCodec, KvhMode
from drivers.streams import Streams, resample, synthetic
from drivers.wheels_can import WheelCodec


@pytest.fixture(scope="module")
def streams() -> Streams:
    return synthetic(duration_s=10.0, seed=1)


def test_fake_dmars_loops_with_continuous_counter(streams: Streams) -> None:
    n = streams.imu.shape[0]
    fake = FakeDmars(streams.imu)
    data = fake.chunk(0, n) + fake.chunk(n, n + 10)
    out = FrameCodec().feed(data)
    assert [r.counter for r in out] == list(range(n + 10))
    assert out[n + 3].az == pytest.approx(out[3].az)


def test_fake_dmars_sample_faults(streams: Streams) -> None:
    faults = Faults(invalid_rate=0.1, counter_jump_rate=0.01, counter_jump=500)
    fake = FakeDmars(streams.imu, faults=faults, seed=3)
    codec = FrameCodec()
    out = codec.feed(fake.chunk(0, 2000))
    assert 100 < codec.stats.invalid_flags < 300
    assert codec.stats.counter_gaps > 5
    assert len(out) > 1800


def test_fault_injector_is_seeded_and_does_its_job() -> None:
    data = bytes(range(256)) * 400
    f = Faults(corrupt_rate=0.01, drop_rate=0.01, garbage_per_s=100, garbage_max_bytes=10)
    a = FaultInjector(f, np.random.default_rng(1)).apply(data, 0.1)
    b = FaultInjector(f, np.random.default_rng(1)).apply(data, 0.1)
    assert a == b and a != data
    assert abs(len(a) - len(data) * 0.99) < 400
    assert FaultInjector(Faults(), np.random.default_rng(1)).apply(data, 1.0) == data


def test_fake_kvh_modes_and_zero(streams: Streams) -> None:
    yaw = np.column_stack([np.arange(200) / 100.0, np.full(200, math.radians(9.0))])
    fake = FakeKvh(yaw)
    rate = DspAsciiCodec("R").feed(fake.chunk(0, 10))
    assert [math.degrees(r.value) for r in rate] == pytest.approx([9.0] * 10)
    fake.command(b"AAA\n\0")
    assert fake.mode is KvhMode.INCREMENT
    inc = DspAsciiCodec("A").feed(fake.chunk(10, 20))
    assert [math.degrees(r.value) for r in inc] == pytest.approx([0.09] * 10, abs=1e-6)
    fake.command(b"PPP")
    p = DspAsciiCodec("P").feed(fake.chunk(20, 30))
    assert math.degrees(p[-1].value) == pytest.approx(0.09 * 30, abs=1e-5)
    fake.command(b"ZZZ")
    p = DspAsciiCodec("P").feed(fake.chunk(30, 31))
    assert math.degrees(p[0].value) == pytest.approx(0.09, abs=1e-5)


def test_fake_wheels_slcan_protocol(streams: Streams) -> None:
    fake = FakeWheels(streams.ticks)
    assert fake.chunk(0, 5) == b""  # channel closed: nothing on the wire
    assert fake.command(b"C\rS6\r") == b"\r\r"
    assert fake.command(b"V\rO") == b"V1013\r"
    assert fake.command(b"\r") == b"\r" and fake.opened
    text = fake.chunk(5, 8).decode()
    lines = text.split("\r")[:-1]
    assert len(lines) == 3 and all(x.startswith("t1A08") and len(x) == 21 for x in lines)
    codec = WheelCodec()
    out = codec.feed((int(x[1:4], 16), False, bytes.fromhex(x[5:])) for x in lines)
    assert [r.counter for r in out] == [5, 6, 7]
    assert out[1].left_ticks == int(np.floor(streams.ticks[6, 1])) % 65536


def test_fake_wheels_faults(streams: Streams) -> None:
    fake = FakeWheels(streams.ticks, faults=Faults(invalid_rate=0.1, counter_jump_rate=0.05),
                      seed=2)
    codec = WheelCodec()
    out = codec.feed(fake.frames(0, 500))
    assert 20 < codec.stats.invalid_flags < 90 and codec.stats.counter_gaps > 10
    assert sum(r.valid for r in out) > 300


def test_sample_schedule_and_resample() -> None:
    rel, pass_s = sample_schedule(np.array([5.0, 5.01, 5.02]))
    assert rel.tolist() == pytest.approx([0, 0.01, 0.02]) and pass_s == pytest.approx(0.03)
    r = resample(np.column_stack([[0.0, 1.0], [0.0, 10.0]]), 10.0)
    assert r.shape == (11, 2) and r[5, 1] == pytest.approx(5.0)


def test_fake_command_usage_errors(tmp_path: object) -> None:
    from daemon.cli import main

    link = str(tmp_path) + "/x"
    assert main(["fake", "dmars", "--link", link, "--mounting", "1,2"]) == 64
    assert main(["fake", "dmars", "--link", link, "--speed", "0"]) == 64
    assert main(["fake", "kvh", "--synthetic", "--link", link, "--preset", "nope"]) == 64
