"""Decode throughput of each driver codec: frames per second and as a multiple of the device.

Run: ``.venv/bin/python tests/benchmarks/bench_codecs.py`` (median of 5 runs each). Streams are
fed in 4 KiB chunks (what a reader thread sees after a busy moment; smaller reads only add
per-call overhead) and, for replay, in 1 MiB chunks. Aims: DMARS >= 200,000 frames/s,
KVH ASCII >= 100,000 lines/s, CAN >= 50,000 frames/s.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from drivers.dmars import FrameCodec
from drivers.kvh import DspAsciiCodec, DspBinaryCodec
from drivers.wheels_can import WheelCodec

RUNS = 5


def median_rate(n: int, fn: Callable[[], int]) -> tuple[float, float]:
    """Median (CPU-time rate, wall-clock rate). The CPU-time figure is the one to quote on a
    shared machine: other processes' load does not enter it."""
    cpu, wall = [], []
    for _ in range(RUNS):
        c0, w0 = time.process_time(), time.perf_counter()
        got = fn()
        c1, w1 = time.process_time(), time.perf_counter()
        if got != n:
            raise RuntimeError(f"decoded {got} of {n}")
        cpu.append(n / max(c1 - c0, 1e-9))
        wall.append(n / (w1 - w0))
    return statistics.median(cpu), statistics.median(wall)


def chunked(data: bytes, size: int) -> list[bytes]:
    return [data[i:i + size] for i in range(0, len(data), size)]


def feed_all(make: Callable[[], object], chunks: list[bytes], method: str = "feed") -> int:
    codec = make()
    fn = getattr(codec, method)
    return sum(len(fn(c)) for c in chunks)


def report(name: str, rates: tuple[float, float], device_hz: float, aim: float | None) -> None:
    rate, wall = rates
    aim_s = f"  aim {aim:,.0f}: {'met' if rate >= aim else 'NOT met'}" if aim else ""
    print(f"{name:<46} {rate:>11,.0f}/s {rate / device_hz:>7,.0f}x device"
          f"  (wall {wall:>10,.0f}/s){aim_s}")


def main() -> None:
    print(f"median of {RUNS} runs; frames (lines, words) per second of CPU time")
    rng = np.random.default_rng(0)
    # DMARS-I dmars-19, 200 Hz
    n = 200_000
    dm = FrameCodec("dmars-19")
    data = dm.encode_block(np.arange(n), np.full(n, 0xC0), rng.normal(0, 0.5, (n, 3)),
                           rng.normal(0, 5, (n, 3)))
    for size in (4096, 1 << 20):
        chunks = chunked(data, size)
        report(f"dmars-19 feed() -> ImuReading, {size}-B chunks",
               median_rate(n, lambda c=chunks: feed_all(FrameCodec, c)), 200, 200_000)
    # one frame per call: what the reader sees at the device's own pace
    small = 20_000
    frames = chunked(data[: small * 19], 19)
    report("dmars-19 feed() -> ImuReading, one frame per call",
           median_rate(small, lambda: feed_all(FrameCodec, frames)), 200, None)
    chunks = chunked(data, 1 << 20)
    report("dmars-19 feed_block() -> arrays, 1 MiB chunks",
           median_rate(n, lambda: feed_all(FrameCodec, chunks, "feed_block")), 200, None)
    # format A (CRC-32/MPEG-2)
    fa = FrameCodec("kvh-format-a")
    data = fa.encode_block(np.arange(n), np.full(n, 0x77), rng.normal(0, 0.5, (n, 3)),
                           rng.normal(0, 5, (n, 3)))
    chunks = chunked(data, 4096)
    report("kvh-format-a feed(), 4096-B chunks",
           median_rate(n, lambda: feed_all(lambda: FrameCodec("kvh-format-a"), chunks)),
           200, None)
    # KVH dsp-ascii, 100 Hz
    n = 100_000
    enc = DspAsciiCodec()
    data = b"".join(enc.encode(v) for v in rng.normal(0, 0.3, n).tolist())
    chunks = chunked(data, 4096)
    report("dsp-ascii feed() (rate mode), 4096-B chunks",
           median_rate(n, lambda: feed_all(DspAsciiCodec, chunks)), 100, 100_000)
    chunks_p = chunked(b"".join(enc.encode(0.01 * i, True, "P") for i in range(n)), 4096)
    report("dsp-ascii feed() (angle mode), 4096-B chunks",
           median_rate(n, lambda: feed_all(lambda: DspAsciiCodec("P"), chunks_p)), 100, None)
    # KVH dsp-binary, 1000 Hz
    benc = DspBinaryCodec()
    # one word more: the codec gives a word out once the next one shows it whole
    data = b"".join(benc.encode(math.radians(v), True, "R", i)
                    for i, v in enumerate(rng.normal(0, 10, n + 1).tolist()))
    chunks = chunked(data, 4096)
    report("dsp-binary feed(), 4096-B chunks",
           median_rate(n, lambda: feed_all(DspBinaryCodec, chunks)), 1000, None)
    # CAN wheel frames, 100 Hz
    n = 100_000
    wc = WheelCodec()
    frames = [(wc.frame_id, wc.encode(i, (i * 13) % 65536, (i * 11) % 65536)) for i in range(n)]

    def can_run() -> int:
        codec = WheelCodec()
        feed = codec.feed_frame
        return sum(1 for fid, d in frames if feed(fid, False, d) is not None)

    report("wheels feed_frame() (DBC-compiled)", median_rate(n, can_run), 100, 50_000)
    try:
        import cantools
    except ImportError:
        return
    db = cantools.database.can.Database()
    db.add_dbc_file(str(__import__("drivers.wheels_can").wheels_can.default_dbc_path()))
    msg = db.get_message_by_name("REAR_WHEEL_TICKS")
    few = frames[:20_000]

    def cantools_run() -> int:
        return sum(1 for _, d in few if msg.decode(d, decode_choices=False))

    report("  for comparison: cantools decode per frame", median_rate(len(few), cantools_run),
           100, None)


if __name__ == "__main__":
    main()
