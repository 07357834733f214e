"""Fakes and transports over real pseudo-terminals (and python-can's own slcan interface)."""

from __future__ import annotations

import itertools
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest

from drivers.can_transport import WheelReader
from drivers.fake_base import Faults, PacedRunner
from drivers.fake_dmars import FakeDmars
from drivers.fake_kvh import FakeKvh
from drivers.fake_wheels import FakeWheels
from drivers.kvh import KvhMode
from drivers.mounting import Mounting
from drivers.pty_link import PtyLink
from drivers.serial_transport import DmarsReader, KvhReader
from drivers.slcan import encode_line
from drivers.streams import Streams, synthetic
from drivers.wheels_can import WheelCodec

pytestmark = pytest.mark.timeout(60)
T = TypeVar("T")
Factory = Callable[..., PacedRunner]


def collect(read: Callable[[float], list[T]], seconds: float) -> list[T]:
    out: list[T] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out += read(0.05)
    return out


def wait_for(cond: Callable[[], bool], seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture(scope="module")
def streams() -> Streams:
    return synthetic(duration_s=30.0, seed=3)


@pytest.fixture
def runner_factory(tmp_path: Path) -> Iterator[Callable[..., PacedRunner]]:
    made: list[PacedRunner] = []

    def make(source: object, name: str, **kw: object) -> PacedRunner:
        r = PacedRunner(source, PtyLink(tmp_path / name), **kw)  # type: ignore[arg-type]
        made.append(r.start())
        return r

    yield make
    for r in made:
        r.stop()


def test_dmars_fake_and_reader_talk(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    mount = Mounting(180, 0, 90)  # upside down and turned: the reader must undo it
    fake = FakeDmars(streams.imu, mounting=mount, start_counter=2**32 - 50)
    runner_factory(fake, "dmars")
    reader = DmarsReader(str(tmp_path / "dmars"), mounting=mount)
    try:
        out = collect(reader.read, 0.8)
    finally:
        reader.close()
    assert len(out) >= 120
    counters = [s.counter for s in out]
    assert all((b - a) % 2**32 == 1 for a, b in itertools.pairwise(counters))
    first = (counters[0] - (2**32 - 50)) % 2**32
    want = streams.imu[first: first + len(out)]
    got = np.array([[s.ax, s.ay, s.az, s.gx, s.gy, s.gz] for s in out])
    np.testing.assert_allclose(got[:, :3], want[:, 1:4], atol=19.6 / 2**15)
    np.testing.assert_allclose(got[:, 3:], want[:, 4:7], atol=math.radians(90 / 2**15))
    t = np.array([s.t for s in out])
    # de-jittered: spacing is the 5 ms tick, not the arrival pattern; stamps are recent
    # (the offset only steps when a less-delayed frame than any before arrives)
    dev = np.abs(np.diff(t[10:]) - 0.005)
    assert np.percentile(dev, 90) < 1e-5 and dev.max() < 1.5e-3
    assert 0 < time.monotonic() - t[-1] < 0.3
    h = reader.health()
    assert h.frames == len(out) and h.checksum_failures == 0 and 150 < h.rate_hz < 250


def test_reader_reconnects_within_a_second(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    runner = runner_factory(FakeDmars(streams.imu), "dmars")
    reader = DmarsReader(str(tmp_path / "dmars"))
    try:
        assert collect(reader.read, 0.3)
        runner.vanish(0.4)
        assert wait_for(lambda: not runner.present, 1.0)
        assert not (tmp_path / "dmars").exists()
        collect(reader.read, 0.2)  # the reader notices the loss meanwhile
        assert not reader.health().connected
        assert wait_for(lambda: runner.present, 2.0)
        back = time.monotonic()
        got: list[object] = []
        while not got and time.monotonic() - back < 3.0:
            got = list(reader.read(0.05))
        assert got, "no samples after the fake came back"
        assert time.monotonic() - back < 1.0
        h = reader.health()
        assert h.reconnects == 1 and h.connected
        assert h.counter_gaps >= 1  # the frames lost while it was away
    finally:
        reader.close()


def test_byte_faults_are_survived_and_counted(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    faults = Faults(corrupt_rate=1e-3, drop_rate=5e-4, garbage_per_s=10.0)
    runner_factory(FakeDmars(streams.imu, faults=faults, seed=1), "dmars", faults=faults, seed=1)
    reader = DmarsReader(str(tmp_path / "dmars"))
    try:
        out = collect(reader.read, 1.2)
    finally:
        reader.close()
    h = reader.health()
    assert len(out) > 180  # of about 240
    assert h.resyncs > 0 and h.dropped_bytes > 0
    counters = [s.counter for s in out]
    assert counters == sorted(counters)


def test_kvh_modes_commands_and_silence(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    yaw = streams.yaw.copy()
    yaw[:, 1] = 0.2  # a steady right turn
    fake = FakeKvh(yaw, mounting=Mounting(roll_deg=180))  # mounted upside down
    runner = runner_factory(fake, "kvh")
    reader = KvhReader(str(tmp_path / "kvh"), mode="A", mounting=Mounting(roll_deg=180))
    try:
        out = collect(reader.read, 0.6)
        assert fake.mode is KvhMode.INCREMENT
        rates = [s.rate_rad_s for s in out[5:]]
        assert len(rates) > 30 and np.allclose(rates, 0.2, rtol=0.05)
        reader.set_mode("P")
        collect(reader.read, 0.3)
        assert fake.mode is KvhMode.ANGLE
        out = collect(reader.read, 0.4)
        assert np.allclose([s.rate_rad_s for s in out[3:]], 0.2, rtol=0.05)
        reader.zero()
        collect(reader.read, 0.1)
        assert abs(fake.angle_rad) < 0.2 * 0.2
        # the device power-cycles into rate mode and goes quiet: after 0.5 s of silence the
        # reader sends its mode again
        fake.command(b"R")
        runner.stall(0.7)
        collect(reader.read, 1.0)
        assert fake.mode is KvhMode.ANGLE
        assert reader.health().frames > 80
    finally:
        reader.close()


def test_kvh_invalid_bit_reaches_samples(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    faults = Faults(invalid_rate=0.3)
    runner_factory(FakeKvh(streams.yaw, faults=faults, seed=2), "kvh")
    reader = KvhReader(str(tmp_path / "kvh"))
    try:
        out = collect(reader.read, 0.6)
    finally:
        reader.close()
    bad = sum(not s.valid for s in out)
    assert 0 < bad < len(out)
    assert reader.health().invalid_flags == bad


def test_python_can_slcan_reads_the_fake_node(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    import can

    runner_factory(FakeWheels(streams.ticks), "slcan")
    bus = can.Bus(interface="slcan", channel=str(tmp_path / "slcan"), bitrate=500000,
                  sleep_after_open=0)
    try:
        msgs = []
        end = time.monotonic() + 0.6
        while time.monotonic() < end:
            m = bus.recv(0.1)
            if m is not None:
                msgs.append(m)
    finally:
        bus.shutdown()
    assert len(msgs) > 40
    assert all(m.arbitration_id == 0x1A0 and m.dlc == 8 for m in msgs)
    codec = WheelCodec()
    readings = codec.feed((m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in msgs)
    assert len(readings) == len(msgs) and codec.stats.checksum_failures == 0
    assert sum(r.valid for r in readings) == len(readings) - 1


def test_wheel_reader_over_slcan(streams: Streams, runner_factory: Factory,
        tmp_path: Path) -> None:
    ticks = streams.ticks.copy()
    ticks[:, 1] = np.arange(ticks.shape[0]) * 12.0 + 65000  # rolls over 2^16 at once
    ticks[:, 2] = np.arange(ticks.shape[0]) * -7.0 + 100  # reversing through zero
    runner = runner_factory(FakeWheels(ticks), "slcan")
    reader = WheelReader("slcan", str(tmp_path / "slcan"), ticks_per_rev=2048)
    try:
        out = collect(reader.read, 0.7)
        valid = [s for s in out if s.valid]
        assert len(valid) > 40
        k = 2 * math.pi * 100.0 / 2048
        assert np.allclose([s.left_rad_s for s in valid], 12 * k, rtol=0.03)
        assert np.allclose([s.right_rad_s for s in valid], -7 * k, rtol=0.03)
        t = np.array([s.t for s in out])
        assert np.all(np.diff(t) > 0)
        runner.vanish(0.3)
        collect(reader.read, 0.5)
        back = time.monotonic()
        assert wait_for(lambda: runner.present, 1.0)
        got: list[object] = []
        while not got and time.monotonic() - back < 3.0:
            got = [s for s in reader.read(0.05) if s.valid]
        assert got and time.monotonic() - back < 1.0
        assert reader.health().reconnects >= 1
    finally:
        reader.close()


def test_wheel_reader_on_a_virtual_bus(streams: Streams) -> None:
    import can

    channel = f"aided-ins-test-{os.getpid()}"
    reader = WheelReader("virtual", channel)
    sender = can.Bus(interface="virtual", channel=channel)
    try:
        assert reader.read(0.01) == []  # opens the bus
        fake = FakeWheels(streams.ticks)
        for fid, ext, data in fake.frames(0, 50):
            sender.send(can.Message(arbitration_id=fid, data=data, is_extended_id=ext))
        sender.send(can.Message(arbitration_id=0x20000080, is_error_frame=True,
                                is_extended_id=True))
        sender.send(can.Message(arbitration_id=0x123, data=b"\x01"))  # someone else's frame
        # the wheel id in 29-bit form is someone else's frame too
        sender.send(can.Message(arbitration_id=0x1A0, data=fake.frames(50, 51)[0][2],
                                is_extended_id=True))
        out = collect(reader.read, 0.2)
    finally:
        sender.shutdown()
        reader.close()
    assert len(out) == 50 and sum(s.valid for s in out) == 49
    h = reader.health()
    assert h.error_frames == 1 and h.bus_off == 0
    want = np.diff(np.floor(streams.ticks[:50, 1])) * 2 * math.pi * 100 / 2048
    np.testing.assert_allclose([s.left_rad_s for s in out[1:]], want, rtol=0.05, atol=0.05)


def test_wheel_reader_dates_a_stall_backlog_by_the_counter(streams: Streams) -> None:
    """The wheel node sends at 100 Hz on its own schedule while the reader stops reading for
    2.3 s (longer than the clock's window), then drains the bus 30 frames a read, as a
    serial adapter's chunks come: every stamp stays on the schedule. The reader of before
    stamped the backlog as it arrived, seconds late."""
    import threading

    import can

    channel = f"aided-ins-stall-{os.getpid()}"
    reader = WheelReader("virtual", channel, max_batch=30)  # a burst drained in small reads
    sender = can.Bus(interface="virtual", channel=channel)
    fake = FakeWheels(streams.ticks)
    frames = fake.frames(0, 700)
    stop = threading.Event()
    t0 = time.monotonic() + 0.2

    def send() -> None:
        for k, (fid, ext, data) in enumerate(frames):
            if stop.wait(max(0.0, t0 + k / 100.0 - time.monotonic())):
                return
            sender.send(can.Message(arbitration_id=fid, data=data, is_extended_id=ext))

    thread = threading.Thread(target=send, daemon=True)
    try:
        assert reader.read(0.01) == []  # opens the bus
        thread.start()
        out = collect(reader.read, 2.7)
        time.sleep(2.3)  # the host stalls; the bus queues the frames
        out += collect(reader.read, 2.4)
    finally:
        stop.set()
        thread.join(2.0)
        sender.shutdown()
        reader.close()
    assert len(out) == len(frames)
    late = np.array([s.t for s in out]) - (t0 + np.arange(len(out)) / 100.0)
    # The schedule's own lateness on a busy machine is the floor; after the first second
    # (the clock has seen its least-delayed frames) stamps stay within 20 ms of it.
    late = late[100:] - late[100:].min()
    assert late.max() < 0.02, f"stamps up to {late.max():.3f} s after the node's schedule"


def test_socketcan_vcan() -> None:
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (AttributeError, OSError) as exc:
        pytest.skip(f"no SocketCAN here (kernel lacks AF_CAN: {exc})")
    s.close()
    if not Path("/sys/class/net/vcan0").exists():
        pytest.skip("SocketCAN exists but there is no vcan0 interface")
    import can

    reader = WheelReader("socketcan", "vcan0", bitrate=None)
    sender = can.Bus(interface="socketcan", channel="vcan0")
    try:
        reader.read(0.01)
        for fid, ext, data in FakeWheels(synthetic(5.0).ticks).frames(0, 20):
            sender.send(can.Message(arbitration_id=fid, data=data, is_extended_id=ext))
        assert len(collect(reader.read, 0.3)) == 20
    finally:
        sender.shutdown()
        reader.close()


def test_fake_command_line_process(tmp_path: Path) -> None:
    link = tmp_path / "kvh"
    proc = subprocess.Popen(
        [sys.executable, "-m", "daemon", "fake", "kvh", "--synthetic", "--link", str(link),
         "--duration", "20", "--seed", "4"], stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(link.exists, 15.0), "the fake did not create its link"
        reader = KvhReader(str(link))
        try:
            out = collect(reader.read, 0.6)
        finally:
            reader.close()
        assert len(out) > 30
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "synthetic" in err
    assert not link.exists()


def test_format_a_preset_over_a_pty(streams: Streams, runner_factory: Factory,
                                    tmp_path: Path) -> None:
    runner_factory(FakeDmars(streams.imu, preset="kvh-format-a", start_counter=100), "imu")
    reader = DmarsReader(str(tmp_path / "imu"), preset="kvh-format-a")
    try:
        out = collect(reader.read, 0.5)
    finally:
        reader.close()
    assert len(out) > 60
    assert [s.counter for s in out] == [(out[0].counter + i) % 128 for i in range(len(out))]
    first = out[0].counter
    # float32 on the wire: values to float32 precision
    i0 = next(i for i in range(128) if (100 + i) % 128 == first)
    np.testing.assert_allclose([s.az for s in out[:20]], streams.imu[i0:i0 + 20, 3], rtol=1e-6)


def test_kvh_binary_preset_over_a_pty(runner_factory: Factory, tmp_path: Path) -> None:
    t = np.arange(5000) / 1000.0
    yaw = np.column_stack([t, np.full(t.shape, -0.1)])
    runner_factory(FakeKvh(yaw, preset="dsp-binary"), "kvh")
    reader = KvhReader(str(tmp_path / "kvh"), preset="dsp-binary", mode="A")
    try:
        out = collect(reader.read, 0.6)
    finally:
        reader.close()
    assert len(out) > 300
    assert np.allclose([s.rate_rad_s for s in out[-100:]], -0.1, rtol=0.05)


def test_kvh_stamps_stay_on_the_line_grid_when_lines_are_damaged(
        streams: Streams, runner_factory: Factory, tmp_path: Path) -> None:
    faults = Faults(corrupt_rate=0.005)  # about one line in ten damaged
    runner_factory(FakeKvh(streams.yaw), "kvh", faults=faults, seed=5)
    reader = KvhReader(str(tmp_path / "kvh"))
    try:
        out = collect(reader.read, 1.0)
    finally:
        reader.close()
    h = reader.health()
    assert h.checksum_failures + h.resyncs > 3
    dt = np.diff([s.t for s in out[10:]])
    steps = np.rint(dt / 0.01)
    assert steps.max() >= 2  # lines were lost ...
    assert np.percentile(np.abs(dt - steps * 0.01), 90) < 1e-3  # ... and the grid held


def test_chunked_slcan_reads_lines_cut_anywhere(streams: Streams) -> None:
    """The wheel reader's SLCAN bus: frames cut across reads, OK/error replies between them,
    damaged lines (python-can's own parser raises IndexError for ``t1A``) and an unterminated
    run of garbage give exactly the frames that were sent, the damage counted, nothing raised."""
    import tty

    from drivers.can_transport import _chunked_slcan_bus

    master, slave = os.openpty()
    tty.setraw(slave)
    frames = list(FakeWheels(streams.ticks).frames(0, 40))
    lines = [encode_line(*f) for f in frames]
    text = (b"\r\a".join(lines[:20]) + b"t1A\r" + b"x" * 300 + b"\r" + b"T1A08\r\xff\r"
            + b"".join(lines[20:]))
    bus = _chunked_slcan_bus()(channel=os.ttyname(slave), sleep_after_open=0)
    try:
        os.read(master, 4096)  # the host's open commands
        rng = np.random.default_rng(4)
        cuts = np.sort(rng.choice(np.arange(1, len(text)), 60, replace=False)).tolist()
        msgs = []
        for a, b in itertools.pairwise([0, *cuts, len(text)]):
            os.write(master, text[a:b])
            while (m := bus.recv(0.02)) is not None:
                msgs.append((m.arbitration_id, m.is_extended_id, bytes(m.data)))
    finally:
        bus.shutdown()
        os.close(master)
        os.close(slave)
    assert msgs == frames
    st = bus.framer.stats
    assert st.checksum_failures == 3 and st.resyncs == 1  # t1A, T1A08, \xff; the x run


def test_wheel_reader_keeps_frames_read_with_a_damaged_line(streams: Streams,
                                                            tmp_path: Path) -> None:
    """A short SLCAN line used to raise IndexError out of read() (python-can's parser), losing
    the frames read before it in that call and logging a traceback in the daemon."""
    import tty

    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    reader = WheelReader("slcan", os.ttyname(slave))
    try:
        assert reader.read(0.05) == []  # opens
        frames = FakeWheels(streams.ticks).frames(0, 4)
        lines = [encode_line(*f) for f in frames]
        os.write(master, lines[0] + lines[1] + b"t1A\r" + lines[2] + b"t1A0\r" + lines[3])
        out = collect(reader.read, 0.2)
    finally:
        reader.close()
        os.close(master)
        os.close(slave)
    assert len(out) == 4 and [s.valid for s in out] == [False, True, True, True]
    assert reader.health().checksum_failures == 2


def test_runner_writes_a_sample_when_its_frame_would_be_off_the_line(
        streams: Streams, tmp_path: Path) -> None:
    """Sample i goes out at start + t_i + the frame's line time (a pty has no baud rate; the
    reader subtracts that time), never before."""
    import select
    import tty

    fake = FakeDmars(streams.imu)
    assert fake.wire_s == pytest.approx(19 * 10 / 115200)
    runner = PacedRunner(fake, PtyLink(tmp_path / "dmars"))
    at = time.monotonic() + 0.2
    runner.start(at=at)
    fd = os.open(str(tmp_path / "dmars"), os.O_RDONLY | os.O_NOCTTY)
    try:
        tty.setraw(fd)
        arrivals = []
        while len(arrivals) < 5:
            assert select.select([fd], [], [], 2.0)[0]
            got = os.read(fd, 4096)
            arrivals += [time.monotonic()] * (len(got) // 19)
    finally:
        os.close(fd)
        runner.stop()
    due = at + (streams.imu[:5, 0] - streams.imu[0, 0]) + fake.wire_s
    early = np.array(arrivals[:5]) - due
    assert early.min() > -1e-4  # not before the frame is complete
    assert early.max() < 0.05  # and soon after (a loaded machine wakes late)
