"""Every codec: the output (and the counters) do not depend on how the stream is cut.

A reader hands a codec whatever one read returned, so the same bytes arrive cut anywhere. The
streams here are valid frames with damage of every kind (bit flips, deleted, inserted and
truncated bytes, garbage between frames), cut at random points, one byte at a time, or not at
all; the readings and the statistics must be the same every way.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.dmars import FrameCodec
from drivers.kvh import KvhReading, make_kvh_codec
from drivers.slcan import SlcanFramer, encode_line
from drivers.wheels_can import WheelCodec

# AIDED_INS_CHUNKING_EXAMPLES=5000 for a deeper search than the suite's
PROPS = settings(max_examples=int(os.environ.get("AIDED_INS_CHUNKING_EXAMPLES", "60")),
                 deadline=None)
DAMAGE = ("none", "none", "none", "flip", "delete", "insert", "truncate", "garbage")


@st.composite
def damaged(draw: st.DrawFn, frames: Sequence[bytes], junk_byte: int | None = None) -> bytes:
    """``frames`` joined, each left alone or damaged in one way; ``junk_byte`` makes inserted
    bytes and garbage rich in it (a sync byte)."""
    def junk(k: int) -> bytes:
        raw = draw(st.binary(min_size=k, max_size=k))
        if junk_byte is None:
            return raw
        return bytes(junk_byte if b < 96 else b for b in raw)

    out = bytearray()
    for frame in frames:
        f = bytearray(frame)
        kind = draw(st.sampled_from(DAMAGE))
        at = draw(st.integers(0, len(f) - 1))
        if kind == "flip":
            f[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "delete":
            del f[at]
        elif kind == "insert":
            f[at:at] = junk(1)
        elif kind == "truncate":
            del f[at:]
        elif kind == "garbage":
            f[:0] = junk(draw(st.integers(1, 100)))
        out += f
    return bytes(out)


@st.composite
def cuts_of(draw: st.DrawFn, data: bytes) -> list[int]:
    """Cut points: random ones, every byte (short streams), or none."""
    how = draw(st.sampled_from(("random", "random", "bytes", "none")))
    if how == "bytes" and len(data) <= 400:
        return list(range(1, len(data)))
    if how == "none":
        return []
    return sorted(draw(st.lists(st.integers(1, max(1, len(data) - 1)), max_size=12)))


def feed_cut(codec: Any, data: bytes, cuts: list[int]) -> list[Any]:
    out: list[Any] = []
    prev = 0
    for cut in [*cuts, len(data)]:
        out += codec.feed(data[prev:cut])
        prev = cut
    return out


def check(make: Callable[[], Any], data: bytes, cuts: list[int],
          key: Callable[[Any], Any] = lambda r: r) -> None:
    whole, split = make(), make()
    a = [key(r) for r in whole.feed(data)]
    b = [key(r) for r in feed_cut(split, data, cuts)]
    assert a == b
    assert whole.stats == split.stats


def kvh_key(r: KvhReading) -> tuple[object, ...]:
    return (r.mode, r.value, None if math.isnan(r.delta) else r.delta, r.valid, r.counter)


def imu_frames(preset: str, n: int, start: int, seed: int) -> list[bytes]:
    enc = FrameCodec(preset)
    rng = np.random.default_rng(seed)
    data = enc.encode_block(np.arange(start, start + n), np.full(n, enc.layout.valid_value),
                            rng.normal(0, 0.5, (n, 3)), rng.normal(0, 5, (n, 3)))
    size = enc.layout.length
    return [data[i * size:(i + 1) * size] for i in range(n)]


@PROPS
@given(st.integers(1, 40), st.integers(0, 2**32 - 1), st.integers(0, 1000), st.data())
def test_dmars_19(n: int, start: int, seed: int, data: st.DataObject) -> None:
    stream = data.draw(damaged(imu_frames("dmars-19", n, start, seed), junk_byte=0x7E))
    check(lambda: FrameCodec("dmars-19"), stream, data.draw(cuts_of(stream)))


@PROPS
@given(st.integers(1, 30), st.integers(0, 127), st.integers(0, 1000), st.data())
def test_kvh_format_a(n: int, start: int, seed: int, data: st.DataObject) -> None:
    stream = data.draw(damaged(imu_frames("kvh-format-a", n, start, seed), junk_byte=0xFE))
    check(lambda: FrameCodec("kvh-format-a"), stream, data.draw(cuts_of(stream)))


@PROPS
@given(st.sampled_from("RAP"), st.lists(st.floats(-400, 400), min_size=1, max_size=40),
       st.data())
def test_dsp_ascii(mode: str, values: list[float], data: st.DataObject) -> None:
    enc = make_kvh_codec("dsp-ascii")
    if mode != "R":  # increments, and the integrated angle they make (some beyond the range)
        values = np.cumsum(np.array(values) / 100).tolist() if mode == "P" else \
            [v / 100 for v in values]
    lines = [enc.encode(math.radians(v), data.draw(st.booleans()), mode) for v in values]
    stream = data.draw(damaged(lines, junk_byte=ord(" ")))
    check(lambda: make_kvh_codec("dsp-ascii", mode), stream, data.draw(cuts_of(stream)),
          kvh_key)


@PROPS
@given(st.sampled_from("RAP"), st.lists(st.floats(-400, 400), min_size=1, max_size=60),
       st.integers(0, 3), st.data())
def test_dsp_binary(mode: str, values: list[float], c0: int, data: st.DataObject) -> None:
    enc = make_kvh_codec("dsp-binary")
    if mode != "R":
        values = np.cumsum(np.array(values) / 1000).tolist() if mode == "P" else \
            [v / 1000 for v in values]
    words = [enc.encode(math.radians(v), True, mode, c0 + i) for i, v in enumerate(values)]
    stream = data.draw(damaged(words))
    check(lambda: make_kvh_codec("dsp-binary", mode), stream, data.draw(cuts_of(stream)),
          kvh_key)


@PROPS
@given(st.lists(st.integers(-600, 600), min_size=1, max_size=50), st.data())
def test_wheel_codec_fed_frames_in_any_batches(steps: list[int], data: st.DataObject) -> None:
    enc = WheelCodec()
    ticks = np.cumsum(steps).tolist()
    frames: list[tuple[int, bool, bytes]] = []
    for i, t in enumerate(ticks):
        payload = bytearray(enc.encode(i, t % 65536, (-t) % 65536))
        kind = data.draw(st.sampled_from(("none", "none", "flip", "foreign", "extended", "skip")))
        if kind == "flip":
            payload[data.draw(st.integers(0, 7))] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "skip":
            continue
        frames.append((0x123 if kind == "foreign" else enc.frame_id, kind == "extended",
                       bytes(payload)))
    cuts = sorted(data.draw(st.lists(st.integers(0, len(frames)), max_size=8)))
    whole, split = WheelCodec(max_step_ticks=449), WheelCodec(max_step_ticks=449)
    a = whole.feed(frames)
    b = [r for lo, hi in zip([0, *cuts], [*cuts, len(frames)], strict=True)
         for r in split.feed(frames[lo:hi])]
    assert a == b and whole.stats == split.stats


@PROPS
@given(st.lists(st.tuples(st.integers(0, 0x7FF), st.binary(max_size=8)), min_size=1,
                max_size=30), st.data())
def test_slcan_line_framing(frames: list[tuple[int, bytes]], data: st.DataObject) -> None:
    lines = [encode_line(fid, False, payload) for fid, payload in frames]
    lines += [b"\r", b"z\r", b"\a", b"V1013\r"]  # replies between the frames
    order = data.draw(st.permutations(lines))
    stream = data.draw(damaged(order, junk_byte=ord("0")))
    check(SlcanFramer, stream, data.draw(cuts_of(stream)))
