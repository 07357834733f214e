"""CPU cost of one reader ``read()`` at a device's own pace: one frame (line) per call.

Run: ``.venv/bin/python tests/benchmarks/bench_readers.py`` (median of 5 runs each). A reader
thread at the device's pace reads one frame per call, so its cost per call (system calls,
framing, counter unwrap, time stamp, mounting) is what DESIGN 5 keeps small; the codec
throughput in ``bench_codecs.py`` does not show it. Each frame is written to a pseudo-terminal
(or sent on python-can's ``virtual`` bus) just before the read, in this process: the figure
includes that write, the same for every version of the readers.
"""

from __future__ import annotations

import contextlib
import math
import os
import statistics
import time
import tty
from collections.abc import Callable

import numpy as np

from drivers.can_transport import WheelReader
from drivers.dmars import FrameCodec
from drivers.kvh import DspAsciiCodec
from drivers.serial_transport import DmarsReader, KvhReader
from drivers.wheels_can import WheelCodec

RUNS = 5
N = 3000


def _median_us(run: Callable[[], int]) -> float:
    per_call = []
    for _ in range(RUNS):
        c0 = time.process_time()
        got = run()
        per_call.append((time.process_time() - c0) / N * 1e6)
        if got != N:
            raise RuntimeError(f"read {got} samples of {N}")
    return statistics.median(per_call)


def _pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


def _serial_run(make: Callable[[str], DmarsReader | KvhReader], frames: list[bytes]
                ) -> Callable[[], int]:
    def run() -> int:
        master, slave, path = _pty()
        reader = make(path)
        try:
            reader.read(0.05)  # opens the port (the KVH reader sends its mode)
            got = 0
            for i, f in enumerate(frames):
                os.write(master, f)
                got += len(reader.read(0.5))
                if i % 256 == 0:
                    os.set_blocking(master, False)
                    with contextlib.suppress(BlockingIOError):  # the reader's commands
                        os.read(master, 4096)
                    os.set_blocking(master, True)
            return got
        finally:
            reader.close()
            os.close(master)
            os.close(slave)
    return run


def _slcan_run(lines: list[bytes]) -> Callable[[], int]:
    def run() -> int:
        master, slave, path = _pty()
        reader = WheelReader("slcan", path)
        try:
            reader.read(0.05)
            got = 0
            for f in lines:
                os.write(master, f)
                got += len(reader.read(0.5))
            return got
        finally:
            reader.close()
            os.close(master)
            os.close(slave)
    return run


def _virtual_run(frames: list[tuple[int, bytes]]) -> Callable[[], int]:
    import can

    def run() -> int:
        channel = f"bench-readers-{os.getpid()}"
        reader = WheelReader("virtual", channel)
        sender = can.Bus(interface="virtual", channel=channel)
        try:
            reader.read(0.01)
            got = 0
            for fid, data in frames:
                sender.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
                got += len(reader.read(0.5))
            return got
        finally:
            sender.shutdown()
            reader.close()
    return run


def main() -> None:
    rng = np.random.default_rng(0)
    dm = FrameCodec("dmars-19")
    data = dm.encode_block(np.arange(N), np.full(N, 0xC0), rng.normal(0, 0.5, (N, 3)),
                           rng.normal(0, 5, (N, 3)))
    dmars = [data[i * 19:(i + 1) * 19] for i in range(N)]
    enc = DspAsciiCodec()
    kvh = [enc.encode(math.radians(v)) for v in rng.normal(0, 10, N).tolist()]
    wc = WheelCodec()
    can_frames = [(wc.frame_id, wc.encode(i, (i * 13) % 65536, (i * 11) % 65536))
                  for i in range(N)]
    slcan = [b"t%03X%d%s\r" % (fid, len(d), d.hex().upper().encode()) for fid, d in can_frames]
    print(f"median of {RUNS} runs of {N} reads; CPU µs per read() returning one sample")
    rows: list[tuple[str, Callable[[], int]]] = [
        ("DmarsReader dmars-19, pty", _serial_run(DmarsReader, dmars)),
        ("KvhReader dsp-ascii rate, pty", _serial_run(KvhReader, kvh)),
        ("WheelReader slcan, pty", _slcan_run(slcan)),
        ("WheelReader virtual bus", _virtual_run(can_frames)),
    ]
    for name, run in rows:
        print(f"{name:<34} {_median_us(run):8.1f} µs")


if __name__ == "__main__":
    main()
