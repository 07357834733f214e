"""KVH DSP-5000 codecs: ``dsp-ascii`` (modes R, A, P) and ``dsp-binary``."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.kvh import DspAsciiCodec, DspBinaryCodec, KvhMode, KvhReading, make_kvh_codec

VECTOR = b"       0.015733   1\r\n"
PROPS = settings(max_examples=40, deadline=None)
rates = st.floats(-math.radians(500), math.radians(500), allow_nan=False)


def feed_split(codec: DspAsciiCodec | DspBinaryCodec, data: bytes, cuts: list[int]
               ) -> list[KvhReading]:
    out: list[KvhReading] = []
    prev = 0
    for cut in sorted(c for c in cuts if c <= len(data)):
        out += codec.feed(data[prev:cut])
        prev = cut
    return out + codec.feed(data[prev:])


def same(a: list[KvhReading], b: list[KvhReading]) -> bool:
    def key(r: KvhReading) -> tuple[object, ...]:
        return (r.mode, r.value, None if math.isnan(r.delta) else r.delta, r.valid, r.counter)
    return [key(r) for r in a] == [key(r) for r in b]


def test_vector_line() -> None:
    assert len(VECTOR) == 21
    out = DspAsciiCodec().feed(VECTOR)
    assert len(out) == 1
    assert out[0].value == pytest.approx(math.radians(0.015733), rel=1e-12)
    assert out[0].valid and out[0].mode is KvhMode.RATE
    assert DspAsciiCodec().encode(math.radians(0.015733)) == VECTOR


def test_parse_by_whitespace_not_width() -> None:
    out = DspAsciiCodec().feed(b"0.5 1\r\n\0\n  -12.25\t0\n\r\n")
    assert [(round(math.degrees(r.value), 6), r.valid) for r in out] == [(0.5, True),
                                                                          (-12.25, False)]


def test_bad_lines_counted_and_skipped() -> None:
    c = DspAsciiCodec()
    out = c.feed(b"   1.0   1\r\n  x.5   1\r\n   1.0   7\r\n" + b"9" * 100 + b"\r\n   2.0   1\r\n")
    assert [math.degrees(r.value) for r in out] == pytest.approx([1.0, 2.0])
    assert c.stats.checksum_failures == 2
    assert c.stats.resyncs == 1  # the over-long line


@PROPS
@given(st.lists(st.tuples(rates, st.booleans()), min_size=1, max_size=40),
       st.lists(st.integers(0, 900), max_size=6))
def test_ascii_split_and_identity(values: list[tuple[float, bool]], cuts: list[int]) -> None:
    enc = DspAsciiCodec()
    data = b"".join(enc.encode(v, ok) for v, ok in values)
    whole = DspAsciiCodec().feed(data)
    assert same(feed_split(DspAsciiCodec(), data, cuts), whole)
    assert len(whole) == len(values)
    for r, (v, ok) in zip(whole, values, strict=True):
        assert r.value == pytest.approx(v, abs=math.radians(0.6e-6))
        assert r.valid == ok
    # encoding what came out reproduces the bytes
    assert b"".join(enc.encode(r.value, r.valid) for r in whole) == data


@PROPS
@given(st.lists(rates, min_size=1, max_size=30),
       st.lists(st.binary(min_size=1, max_size=30).filter(lambda b: b"\n" not in b),
                min_size=1, max_size=10))
def test_ascii_lines_between_garbage_recovered(values: list[float], junk: list[bytes]) -> None:
    enc = DspAsciiCodec()
    # garbage ends in a newline (else it merges into, and costs, the next line)
    data = b"".join(junk[i % len(junk)] + b"\n" + enc.encode(v) for i, v in enumerate(values))
    out = DspAsciiCodec().feed(data)
    assert [r.value for r in out] == pytest.approx(values, abs=math.radians(1e-6))


def test_increment_mode_delta_is_the_increment() -> None:
    c = DspAsciiCodec("A")
    out = c.feed(c.encode(math.radians(0.01)) * 3)
    assert all(r.delta == pytest.approx(math.radians(0.01)) for r in out)


@PROPS
@given(st.floats(0, 359), st.floats(-30, 30).filter(lambda x: abs(x) > 0.01),
       st.integers(5, 80))
def test_integrated_angle_unwraps_across_360(start: float, step_deg: float, n: int) -> None:
    c = DspAsciiCodec("P")
    angles = [math.radians(start + i * step_deg) for i in range(n)]
    out = c.feed(b"".join(c.encode(a) for a in angles))
    assert len(out) == n
    got = [r.value for r in out]
    assert [g - got[0] for g in got] == pytest.approx([a - angles[0] for a in angles],
                                                      abs=1e-6)
    assert math.isnan(out[0].delta)
    assert [r.delta for r in out[1:]] == pytest.approx([math.radians(step_deg)] * (n - 1),
                                                       abs=1e-6)


def test_zero_restarts_the_chain() -> None:
    c = DspAsciiCodec("P")
    c.feed(c.encode(math.radians(100.0)) + c.encode(math.radians(101.0)))
    assert c.zero_command() == b"ZZZ"
    out = c.feed(c.encode(0.0) + c.encode(math.radians(1.0)))
    assert math.isnan(out[0].delta) and out[1].delta == pytest.approx(math.radians(1.0))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=400), st.lists(st.integers(0, 400), max_size=5))
def test_any_bytes_never_raise(data: bytes, cuts: list[int]) -> None:
    for preset in ("dsp-ascii", "dsp-binary"):
        for mode in "RAP":
            assert isinstance(feed_split(make_kvh_codec(preset, mode), data, cuts), list)


@PROPS
@given(st.sampled_from(list(KvhMode)), st.lists(st.tuples(rates, st.booleans()), min_size=8,
                                                 max_size=60),
       st.integers(0, 3), st.lists(st.integers(0, 300), max_size=6))
def test_binary_split_and_identity(mode: KvhMode, values: list[tuple[float, bool]], c0: int,
                                   cuts: list[int]) -> None:
    enc = DspBinaryCodec()
    if mode is not KvhMode.RATE:
        values = [(v / 100, ok) for v, ok in values]  # angles within the 26-bit range
    data = b"".join(enc.encode(v, ok, mode, c0 + i) for i, (v, ok) in enumerate(values))
    whole = DspBinaryCodec().feed(data)
    assert same(feed_split(DspBinaryCodec(), data, cuts), whole)
    assert len(whole) == len(values)
    lsb = math.radians(60e-6 if mode is KvhMode.RATE else 6e-6)
    assert all(r.mode is mode for r in whole)
    if mode is KvhMode.ANGLE:
        got = [r.delta for r in whole[1:]]
        want = [math.remainder(b[0] - a[0], 2 * math.pi) for a, b in itertools.pairwise(values)]
        assert got == pytest.approx(want, abs=2 * lsb)
    else:
        assert [r.value for r in whole] == pytest.approx([v for v, _ in values], abs=lsb)
    assert [r.valid for r in whole] == [ok for _, ok in values]
    assert [r.counter for r in whole] == [(c0 + i) % 4 for i in range(len(values))]


def test_binary_corrupt_word_costs_only_itself() -> None:
    enc = DspBinaryCodec()
    data = bytearray(b"".join(enc.encode(math.radians(i), True, "R", i) for i in range(40)))
    data[4 * 20 + 1] ^= 0x10  # one bit: parity catches it
    c = DspBinaryCodec()
    out = c.feed(b"\x01\x02\x03" + bytes(data))
    assert [round(math.degrees(r.value)) for r in out] == [i for i in range(40) if i != 20]
    assert c.stats.checksum_failures == 1
    assert c.stats.resyncs == 1


def test_binary_angle_unwraps_across_360() -> None:
    enc = DspBinaryCodec()
    data = b"".join(enc.encode(math.radians(170 + 3 * i), True, "P", i) for i in range(50))
    out = DspBinaryCodec().feed(data)
    assert math.degrees(out[-1].value - out[0].value) == pytest.approx(147.0, abs=1e-4)


def test_binary_random_bytes_rarely_lock() -> None:
    import numpy as np

    c = DspBinaryCodec()
    data = np.random.default_rng(3).integers(0, 256, 1 << 20).astype(np.uint8).tobytes()
    assert c.feed(data) == []


def test_unknown_preset() -> None:
    with pytest.raises(ValueError, match="known"):
        make_kvh_codec("dsp-9000")
