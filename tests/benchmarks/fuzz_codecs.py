"""Feed every codec what it was not written for, and count what comes out.

Run: ``.venv/bin/python tests/benchmarks/fuzz_codecs.py [--mb 10] [--frames 100000] [--seed 0]``

Per codec and input, in chunks of random size (1 to 4096 bytes, what reads return):

- ``noise``: ``--mb`` MB of uniform random bytes (10⁷ by default); for ``dmars-19`` also noise
  in which half the bytes are the sync byte 0x7E (its counters then continue each other);
- ``mutated``: ``--frames`` valid frames (lines, words) of which 2 % are damaged — a bit
  flipped, a byte deleted, a byte inserted, or the frame truncated (a quarter each);
- ``interleaved``: the same valid frames with whole messages of the other devices (DMARS
  and format-A frames, KVH lines and words, SLCAN lines: every protocol but the codec's own)
  between 10 % of them, as on a mis-wired port.

Columns: ``exc`` exceptions out of ``feed`` (the aim: 0); ``out`` readings (frames) out;
``false`` readings that are none of the frames sent (from noise: every reading; the aim: 0);
``lost`` undamaged frames sent that did not come out; ``MB/s`` input bytes per CPU second.
The ``wheels`` rows decode SLCAN text into CAN frames and those with the wheel codec; the row
``wheels (raw CAN)`` feeds the wheel codec 8-byte random payloads under its own identifier
(a misbehaving node: CAN's own CRC keeps line noise out), where its 8-bit checksum passes one
in 256 — those readings are shown as ``false``, and the ones that also form a valid tick
delta in brackets. A script that prints figures, not a test.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.dmars import FrameCodec
from drivers.kvh import make_kvh_codec
from drivers.slcan import SlcanFramer, encode_line
from drivers.wheels_can import WheelCodec

CHUNK_MAX = 4096
DAMAGE_RATE = 0.02
FOREIGN_RATE = 0.10


@dataclass
class Subject:
    """A codec under test: a fresh decoder, what its readings are known by, valid frames."""

    name: str
    make: Callable[[], Any]
    key: Callable[[Any], Hashable]
    units: Callable[[np.random.Generator, int], list[bytes]]


def imu_units(preset: str) -> Callable[[np.random.Generator, int], list[bytes]]:
    def units(rng: np.random.Generator, n: int) -> list[bytes]:
        enc = FrameCodec(preset)
        lay = enc.layout
        data = enc.encode_block(np.arange(n) + int(rng.integers(0, 2**20)),
                                np.full(n, lay.valid_value), rng.normal(0, 0.5, (n, 3)),
                                rng.normal(0, 5, (n, 3)))
        return [data[i * lay.length:(i + 1) * lay.length] for i in range(n)]
    return units


def kvh_units(preset: str) -> Callable[[np.random.Generator, int], list[bytes]]:
    def units(rng: np.random.Generator, n: int) -> list[bytes]:
        enc = make_kvh_codec(preset)
        rates = np.radians(rng.normal(0, 60, n)).tolist()
        valid = (rng.random(n) > 0.01).tolist()
        return [enc.encode(r, ok, "R", i) for i, (r, ok) in enumerate(zip(rates, valid,
                                                                           strict=True))]
    return units


def slcan_units(rng: np.random.Generator, n: int) -> list[bytes]:
    enc = WheelCodec()
    ticks = np.cumsum(rng.integers(0, 300, (n, 2)), axis=0) % 65536
    return [encode_line(enc.frame_id, enc.is_extended, enc.encode(i, int(a), int(b)))
            for i, (a, b) in enumerate(ticks.tolist())]


class SlcanWheels:
    """SLCAN text -> CAN frames -> wheel readings: the bench's wheel path."""

    def __init__(self) -> None:
        self.codec = WheelCodec()
        self.framer = SlcanFramer(self.codec.stats)

    def feed(self, data: bytes) -> list[Any]:
        return self.codec.feed(self.framer.feed(data))


SUBJECTS = [
    Subject("dmars-19", lambda: FrameCodec("dmars-19"),
            lambda r: (r.counter, r.status, r.gx, r.gy, r.gz, r.ax, r.ay, r.az),
            imu_units("dmars-19")),
    Subject("kvh-format-a", lambda: FrameCodec("kvh-format-a"),
            lambda r: (r.counter, r.status, r.gx, r.gy, r.gz, r.ax, r.ay, r.az),
            imu_units("kvh-format-a")),
    Subject("dsp-ascii", lambda: make_kvh_codec("dsp-ascii"), lambda r: (r.value, r.valid),
            kvh_units("dsp-ascii")),
    Subject("dsp-binary", lambda: make_kvh_codec("dsp-binary"),
            lambda r: (r.value, r.valid, r.counter), kvh_units("dsp-binary")),
    Subject("slcan framing", SlcanFramer, lambda f: f, slcan_units),
    Subject("wheels (slcan)", SlcanWheels, lambda r: (r.counter, r.left_ticks, r.right_ticks),
            slcan_units),
]


def feed_chunked(codec: Any, data: bytes, rng: np.random.Generator) -> tuple[list[Any], int,
                                                                              float]:
    """(readings, exceptions, CPU seconds) of ``data`` fed in chunks of random size."""
    sizes = rng.integers(1, CHUNK_MAX + 1, len(data) // (CHUNK_MAX // 2) + 2).tolist()
    out: list[Any] = []
    exceptions = 0
    pos = 0
    t0 = time.process_time()
    for size in sizes:
        if pos >= len(data):
            break
        try:
            out += codec.feed(data[pos:pos + size])
        except Exception:  # what the fuzzing is for: count, and go on
            exceptions += 1
        pos += size
    if pos < len(data):
        try:
            out += codec.feed(data[pos:])
        except Exception:
            exceptions += 1
    return out, exceptions, time.process_time() - t0


def damage(unit: bytes, rng: np.random.Generator) -> bytes:
    f = bytearray(unit)
    at = int(rng.integers(0, len(f)))
    kind = int(rng.integers(0, 4))
    if kind == 0:
        f[at] ^= 1 << int(rng.integers(0, 8))
    elif kind == 1:
        del f[at]
    elif kind == 2:
        f[at:at] = bytes([int(rng.integers(0, 256))])
    else:
        del f[max(1, at):]
    return bytes(f)


def foreign_messages(rng: np.random.Generator) -> dict[str, list[bytes]]:
    """Per subject, a pool of the other devices' messages (other protocols than its own)."""
    made = {s.units: s.units(rng, 200) for s in SUBJECTS}
    return {s.name: [m for units, msgs in made.items() if units is not s.units for m in msgs]
            for s in SUBJECTS}


@dataclass
class Row:
    exceptions: int
    out: int
    false: int
    lost: int
    valid: int
    mb: float
    cpu_s: float


def run_stream(subject: Subject, units: Sequence[bytes], damaged: Sequence[bool],
               extra: Sequence[bytes | None], rng: np.random.Generator) -> Row:
    """Decode the units (some damaged, some with a foreign message before them)."""
    clean: list[Hashable] = [subject.key(r) for r in subject.make().feed(b"".join(units))]
    if len(clean) == len(units) - 1:
        clean.append(None)  # dsp-binary holds its last word until the next one shows it whole
    if len(clean) != len(units):
        raise RuntimeError(f"{subject.name}: a clean stream of {len(units)} frames gave "
                           f"{len(clean)}")
    sent = Counter(clean)
    kept = Counter(k for k, bad in zip(clean, damaged, strict=True) if not bad and k is not None)
    pieces = []
    for u, bad, x in zip(units, damaged, extra, strict=True):
        if x is not None:
            pieces.append(x)
        pieces.append(damage(u, rng) if bad else u)
    data = b"".join(pieces)
    out, exceptions, cpu = feed_chunked(subject.make(), data, rng)
    got = Counter(subject.key(r) for r in out)
    false = sum((got - sent).values())
    lost = sum((kept - got).values())
    return Row(exceptions, len(out), false, lost, sum(kept.values()), len(data) / 1e6, cpu)


def noise_row(subject: Subject, data: bytes, rng: np.random.Generator) -> Row:
    out, exceptions, cpu = feed_chunked(subject.make(), data, rng)
    return Row(exceptions, len(out), len(out), 0, 0, len(data) / 1e6, cpu)


def raw_can_row(n_bytes: int, rng: np.random.Generator) -> tuple[Row, int]:
    codec = WheelCodec()
    payloads = rng.integers(0, 256, (n_bytes // 8, 8), dtype=np.uint8)
    frames = [(codec.frame_id, codec.is_extended, p.tobytes()) for p in payloads]
    exceptions = 0
    t0 = time.process_time()
    out = []
    for i in range(0, len(frames), 256):
        try:
            out += codec.feed(frames[i:i + 256])
        except Exception:
            exceptions += 1
    cpu = time.process_time() - t0
    return Row(exceptions, len(out), len(out), 0, 0, n_bytes / 1e6, cpu), sum(
        r.valid for r in out)


def show(name: str, kind: str, row: Row, note: str = "") -> None:
    lost = f"{row.lost:>7,} of {row.valid:<8,}" if row.valid else f"{'-':>7}{'':12}"
    print(f"{name:<17} {kind:<13} {row.mb:>7.2f} {row.exceptions:>5} {row.out:>9,} "
          f"{row.false:>7,}{note:<10} {lost} {row.mb / max(row.cpu_s, 1e-9):>7.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--mb", type=float, default=10.0, help="MB of noise per codec")
    parser.add_argument("--frames", type=int, default=100_000, help="valid frames per stream")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    n_bytes = int(args.mb * 1e6)
    noise = rng.integers(0, 256, n_bytes, dtype=np.uint8)
    rich = noise.copy()
    rich[rng.random(n_bytes) < 0.5] = 0x7E
    pool = foreign_messages(rng)
    print(f"chunks of 1-{CHUNK_MAX} bytes; {args.frames:,} frames per stream, "
          f"{DAMAGE_RATE:.0%} damaged / {FOREIGN_RATE:.0%} with a foreign message before them")
    print(f"{'codec':<17} {'input':<13} {'MB':>7} {'exc':>5} {'out':>9} {'false':>7}"
          f"{'':10} {'lost':>7} {'of valid':<8} {'MB/s':>7}")
    for s in SUBJECTS:
        show(s.name, "noise", noise_row(s, noise.tobytes(), rng))
        if s.name == "dmars-19":
            show(s.name, "noise 50% 7E", noise_row(s, rich.tobytes(), rng))
        units = s.units(rng, args.frames)
        n = len(units)
        damaged = (rng.random(n) < DAMAGE_RATE).tolist()
        show(s.name, "mutated", run_stream(s, units, damaged, [None] * n, rng))
        foreign = pool[s.name]
        extra = [foreign[int(rng.integers(0, len(foreign)))] if x < FOREIGN_RATE else None
                 for x in rng.random(n).tolist()]
        show(s.name, "interleaved", run_stream(s, units, [False] * n, extra, rng))
    row, valid = raw_can_row(n_bytes, rng)
    show("wheels (raw CAN)", "noise", row, f" ({valid:,})")


if __name__ == "__main__":
    main()
