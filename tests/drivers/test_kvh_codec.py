"""KVH DSP-5000 codecs: ``dsp-ascii`` (modes R, A, P) and ``dsp-binary``."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.kvh import (
    DspAsciiCodec,
    DspBinaryCodec,
    KvhCodec,
    KvhMode,
    KvhReading,
    make_kvh_codec,
)

VECTOR = b"       0.015733   1\r\n"
PROPS = settings(max_examples=40, deadline=None)
RANGE = math.radians(375.0)  # the default datasheet range
rates = st.floats(-RANGE, RANGE, allow_nan=False)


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


def test_lines_are_cut_at_newlines_and_blank_ones_skipped() -> None:
    enc = DspAsciiCodec()
    out = DspAsciiCodec().feed(b"\n" + enc.encode(math.radians(0.5)) + b"\r\n\n"
                               + enc.encode(math.radians(-12.25), valid=False))
    assert [(round(math.degrees(r.value), 6), r.valid) for r in out] == [(0.5, True),
                                                                          (-12.25, False)]


def test_bad_lines_counted_and_skipped() -> None:
    c = DspAsciiCodec()
    good = [c.encode(math.radians(v)) for v in (1.0, 2.0)]
    out = c.feed(good[0] + b"          x.5   1\r\n       1.000000   7\r\n" + b"9" * 100
                 + b"\r\n" + good[1])
    assert [math.degrees(r.value) for r in out] == pytest.approx([1.0, 2.0])
    assert c.stats.checksum_failures == 2
    assert c.stats.resyncs == 1  # the over-long line


@pytest.mark.parametrize("line", [
    b"       0.01573   1\r\n",  # a decimal deleted (it used to parse as 0.01573)
    b"        0.01573   1\r\n",  # ... even with the width restored
    b"       0.0157333   1\r\n",  # a digit added
    b"      10.15733   1\r\n",  # ... and one deleted
    b"       0.015733  1\r\n",  # a separator space lost
    b"       0.015733\t  1\r\n",  # tabs are no part of the shape
    b"       0.015733   1\n",  # the carriage return lost
    b"      +0.015733   1\r\n",  # the format never prints a plus
    b"      00.015733   1\r\n",  # nor leading zeros
    b"       0.015733   2\r\n",  # the bit is 0 or 1
    b"      1e-2.0000   1\r\n",
    b"       0,015733   1\r\n",
])
def test_damaged_lines_lose_the_documented_shape_and_are_rejected(line: bytes) -> None:
    c = DspAsciiCodec()
    out = c.feed(VECTOR + line + VECTOR)
    assert [math.degrees(r.value) for r in out] == pytest.approx([0.015733] * 2)
    assert c.stats.checksum_failures == 1 and c.stats.frames == 2


def test_every_deleted_or_added_byte_is_rejected() -> None:
    # 5-38 % of such damaged lines used to decode as a wrong rate; now none does
    rng = np.random.default_rng(5)
    enc = DspAsciiCodec()
    for v in rng.uniform(-375, 375, 40).tolist():
        line = enc.encode(math.radians(v))
        for i in range(len(line) - 1):  # any byte but the newline (that cuts the line)
            for bad in (line[:i] + line[i + 1:], line[:i] + b"7" + line[i:]):
                c = DspAsciiCodec()
                assert c.feed(bad) == [], bad
                assert c.stats.checksum_failures == 1


def test_cut_points_do_not_change_the_output() -> None:
    # an unterminated run of garbage after a complete line used to drop that line, unless the
    # line arrived in a read of its own
    line = VECTOR
    whole = DspAsciiCodec()
    split = DspAsciiCodec()
    a = whole.feed(line + b"\xff" * 65)
    b = split.feed(line) + split.feed(b"\xff" * 65)
    assert len(a) == len(b) == 1 and same(a, b)
    assert whole.stats == split.stats
    assert whole.stats.resyncs == 1 and whole.stats.dropped_bytes == 65


@pytest.mark.parametrize("preset", ["dsp-ascii", "dsp-binary"])
def test_readings_beyond_the_datasheet_range_are_counted_not_emitted(preset: str) -> None:
    enc = make_kvh_codec(preset)
    lsb = 60e-6 if preset == "dsp-binary" else 1e-6
    lead = 8  # binary words lock after 8 good ones: lead in with the first value

    def decode(codec: KvhCodec, mode: str, values_deg: list[float]) -> list[KvhReading]:
        # (and a binary word comes out once the next one shows it whole: one more at the end)
        values_deg = [values_deg[0]] * lead + values_deg + [values_deg[-1]] * (
            preset == "dsp-binary")
        data = b"".join(enc.encode(math.radians(v), True, mode, i)
                        for i, v in enumerate(values_deg))
        return codec.feed(data)[lead:]

    c = make_kvh_codec(preset, "R")
    out = decode(c, "R", [374.9, 375.0 + 2 * lsb, -375.0 - 2 * lsb, -10.0])
    assert [round(math.degrees(r.value), 1) for r in out] == [374.9, -10.0]
    assert c.stats.out_of_range == 2 and c.stats.frames == lead + 2
    # the smaller range of a configured device
    c = make_kvh_codec(preset, "R", range_deg_s=100.0)
    assert len(decode(c, "R", [99.0, 101.0])) == 1 and c.stats.out_of_range == 1
    # an increment beyond what 375 °/s gives in a line period (+10 %)
    period = 1 / c.rate_hz
    c = make_kvh_codec(preset, "A")
    out = decode(c, "A", [375 * period, 375 * period * 1.2, -375 * period])
    assert len(out) == 2 and c.stats.out_of_range == 1
    # an integrated angle that jumps: rejected, and the chain restarts after it
    c = make_kvh_codec(preset, "P")
    step = 375 * period
    out = decode(c, "P", [10.0, 10 + step, 10 + 2 * step + 90, 11 + 2 * step, 11 + 3 * step])
    assert c.stats.out_of_range == 1
    deltas = [r.delta for r in out]
    assert deltas[1] == pytest.approx(math.radians(step), abs=1e-5)
    assert math.isnan(deltas[2]) and deltas[3] == pytest.approx(math.radians(step), abs=1e-5)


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
@given(st.floats(0, 359), st.floats(-3.7, 3.7).filter(lambda x: abs(x) > 0.01),
       st.integers(5, 300))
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
    if mode is KvhMode.INCREMENT:  # what a rate within the range turns in 1 ms
        values = [(v / 1000, ok) for v, ok in values]
    elif mode is KvhMode.ANGLE:  # integrated: a walk of such steps
        walk = itertools.accumulate(v / 1000 for v, _ in values)
        values = [(a, ok) for a, (_, ok) in zip(walk, values, strict=True)]
    data = b"".join(enc.encode(v, ok, mode, c0 + i) for i, (v, ok) in enumerate(values))
    whole = DspBinaryCodec().feed(data)
    assert same(feed_split(DspBinaryCodec(), data, cuts), whole)
    values = values[:-1]  # the last word waits for the next to show it whole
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
    assert [round(math.degrees(r.value)) for r in out] == [i for i in range(39) if i != 20]
    assert c.stats.checksum_failures == 1
    assert c.stats.resyncs == 1


def test_binary_angle_unwraps_across_360() -> None:
    enc = DspBinaryCodec()
    data = b"".join(enc.encode(math.radians(170 + 0.3 * i), True, "P", i) for i in range(500))
    out = DspBinaryCodec().feed(data)
    assert len(out) == 499  # the last waits for the next word
    assert math.degrees(out[-1].value - out[0].value) == pytest.approx(149.4, abs=1e-4)


def test_binary_random_bytes_rarely_lock() -> None:
    c = DspBinaryCodec()
    data = np.random.default_rng(3).integers(0, 256, 1 << 20).astype(np.uint8).tobytes()
    assert c.feed(data) == []


def test_unknown_preset() -> None:
    with pytest.raises(ValueError, match="known"):
        make_kvh_codec("dsp-9000")


@pytest.mark.parametrize("at", [1, 2, 3])
@pytest.mark.parametrize("slip", ["delete", "insert"])
def test_binary_word_that_lost_or_gained_a_byte_is_not_emitted(slip: str, at: int) -> None:
    # a byte lost or added in a word's low bytes leaves its valid bit, counter and type whole,
    # and it passed the 1-bit parity one time in two with wrong low bytes
    enc = DspBinaryCodec()
    words = [enc.encode(math.radians(0.5 * i), True, "R", i) for i in range(40)]
    for low in range(256):  # a byte value that keeps the parity: the hard case
        w = bytearray(words[20])
        if slip == "delete":
            del w[at]
            w += words[21][:1]
        else:
            w[at:at] = bytes([low])
            w = w[:4]
        if bin(int.from_bytes(w, "big")).count("1") % 2 == 0:
            break
    bad = bytearray(words[20])
    if slip == "delete":
        del bad[at]
    else:
        bad[at:at] = bytes([low])
    data = b"".join(words[:20]) + bytes(bad) + b"".join(words[21:])
    c = DspBinaryCodec()
    out = feed_split(c, data, [4 * 20 + 2])
    got = [round(math.degrees(r.value) * 2) for r in out]
    assert 20 not in got  # the damaged word never comes out, nor any wrong one ...
    assert set(got) <= set(range(40)) and got == sorted(got)
    # ... and all the others do, but for the one before it when the place of the new lock
    # cannot tell which of the two was cut (a word lost beats a wrong one)
    assert set(range(39)) - set(got) <= {19, 20}
    assert c.stats.checksum_failures >= 1
