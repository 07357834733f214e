"""The reader base (open, back-off, loss, stamping) and serial ports by pyserial URL."""

from __future__ import annotations

import os
import re
import socket
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.dmars import FrameCodec
from drivers.kvh import DspAsciiCodec
from drivers.reader import DeviceReader, LinkLost
from drivers.serial_transport import DmarsReader, KvhReader
from drivers.stats import CodecStats
from drivers.timing import CounterClock

pytestmark = pytest.mark.timeout(60)


def dmars_frames(n: int, start: int = 1000) -> bytes:
    return FrameCodec().encode_block(np.arange(start, start + n), np.full(n, 0xC0),
                                     np.zeros((n, 3)), np.tile([0.0, 0.0, -9.8], (n, 1)))


def read_for(reader: DeviceReader[object, object], seconds: float) -> list[object]:
    out: list[object] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out += reader.read(0.05)
    return out


@pytest.fixture
def pty() -> Iterator[tuple[int, str]]:
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


class Scripted(DeviceReader[bytes, float]):
    """A device whose opens fail ``fail_opens`` times, and whose reads return ``chunks`` (an
    exception instance is raised instead)."""

    def __init__(self, fail_opens: int = 0, chunks: list[bytes | Exception] | None = None
                 ) -> None:
        super().__init__("scripted", CodecStats(), CounterClock(100.0))
        self.fail_opens = fail_opens
        self.chunks = list(chunks or [])
        self.open_times: list[float] = []
        self.closes = 0

    def _open(self) -> None:
        self.open_times.append(time.monotonic())
        if len(self.open_times) <= self.fail_opens:
            raise OSError("no such device")

    def _close(self) -> None:
        self.closes += 1

    def _recv_raw(self, timeout: float) -> bytes | None:
        if not self.chunks:
            return None
        item = self.chunks.pop(0)
        if isinstance(item, Exception):
            raise item
        return item

    def _decode(self, chunk: bytes, host_t: float) -> list[float]:
        self.stats.frames += len(chunk)
        return [float(b) for b in chunk]


def test_open_backs_off_doubling_to_a_quarter_second() -> None:
    r = Scripted(fail_opens=100)
    assert r.read(1.3) == []
    gaps = np.diff(r.open_times)
    want = [0.05, 0.1, 0.2, 0.25, 0.25]
    assert len(gaps) >= len(want)
    # never sooner than the back-off; late only by what a busy machine adds
    assert np.all(gaps[:5] >= np.array(want) - 0.005)
    assert np.all(gaps[:5] < np.array(want) + 0.1)
    assert not r.health().connected and r.health().reconnects == 0


def test_lost_device_is_closed_reopened_and_counted() -> None:
    r = Scripted(chunks=[b"\x01\x02", LinkLost("unplugged"), b"\x03"])
    assert r.read(0.1) == [1.0, 2.0]
    assert r.health().connected
    assert r.read(0.1) == []  # the loss: closed, nothing returned, no exception
    assert r.closes == 1 and not r.health().connected
    got: list[float] = []
    end = time.monotonic() + 1.0
    while not got and time.monotonic() < end:
        got = r.read(0.05)
    assert got == [3.0]
    h = r.health()
    assert h.connected and h.reconnects == 1 and h.frames == 3
    r.close()
    assert r.closes == 2 and not r.health().connected


def test_stamps_use_whichever_clock_the_reader_holds() -> None:
    # daemon.service replaces ``clock`` to scale the bench's time; stamping must follow it
    r = Scripted()
    t1 = r._stamp([10, 11], 5.0)
    assert t1[1] - t1[0] == pytest.approx(0.01)
    r.clock = CounterClock(1000.0)
    t2 = r._stamp([12, 13], 6.0)
    assert t2[1] - t2[0] == pytest.approx(0.001)


def test_loop_url_bytes_written_come_back_decoded() -> None:
    reader = DmarsReader("loop://")
    try:
        assert reader.read(0.01) == []  # opens
        assert reader._write(dmars_frames(10))
        out = read_for(reader, 0.2)
    finally:
        reader.close()
    assert [s.counter for s in out] == list(range(1000, 1010))  # type: ignore[attr-defined]
    assert all(s.az == pytest.approx(-9.8, abs=1e-3) for s in out)  # type: ignore[attr-defined]


def test_spy_url_traces_a_pty_and_still_decodes(pty: tuple[int, str], tmp_path: Path) -> None:
    master, path = pty
    trace = tmp_path / "trace.txt"
    reader = DmarsReader(f"spy://{path}?file={trace}")
    try:
        assert reader.read(0.05) == []
        os.write(master, dmars_frames(10))
        out = read_for(reader, 0.3)
    finally:
        reader.close()
    assert [s.counter for s in out] == list(range(1000, 1010))  # type: ignore[attr-defined]
    # pyserial's hex dump of what was received: every byte of the ten frames, in order
    rx = re.findall(r"^\S+ RX +[0-9A-F]{4}  ((?:[0-9A-F]{2} {1,2})+)", trace.read_text(), re.M)
    assert bytes.fromhex("".join(rx)) == dmars_frames(10)


def test_socket_url_reads_a_serial_server() -> None:
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            time.sleep(0.1)  # the reader flushes what came before it finished opening
            for i in range(5):
                conn.sendall(dmars_frames(4, 1000 + 4 * i))
                time.sleep(0.02)
            time.sleep(0.5)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    reader = DmarsReader(f"socket://127.0.0.1:{port}")
    try:
        out = read_for(reader, 0.4)
    finally:
        reader.close()
        server.close()
    assert [s.counter for s in out] == list(range(1000, 1020))  # type: ignore[attr-defined]


def test_kvh_reader_writes_only_what_its_codec_makes(pty: tuple[int, str]) -> None:
    master, path = pty
    reader = KvhReader(path, mode="A")
    try:
        reader.read(0.05)
        os.set_blocking(master, False)
        time.sleep(0.05)
        assert os.read(master, 100) == b"AAA"  # the mode, three times, when the port opens
        reader.set_mode("P")
        reader.zero()
        time.sleep(0.05)
        assert os.read(master, 100) == b"PPPZZZ"
        # and the codec reads what follows in the mode it commanded
        line = DspAsciiCodec().encode(0.5, mode="P")
        os.set_blocking(master, True)
        os.write(master, line + DspAsciiCodec().encode(0.5 + 0.001, mode="P"))
        out = read_for(reader, 0.2)
    finally:
        reader.close()
    assert reader.codec.mode.value == "P"
    assert len(out) == 1 and out[0].rate_rad_s == pytest.approx(0.001 * 100, rel=0.05)
