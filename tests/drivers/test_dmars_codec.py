"""DMARS-I ``dmars-19`` and ``kvh-format-a`` frame codec: vectors, properties, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from drivers.dmars import FrameCodec, ImuReading
from drivers.layout import DMARS_19, KVH_FORMAT_A, crc32_mpeg2, crc32_mpeg2_rows, get_layout

GYRO_LSB = 90.0 / 2**15 * math.pi / 180.0
ACCEL_LSB = 19.6 / 2**15

VECTOR = bytes.fromhex("7E 00 00 03 E8 80 00 01 FF FE 00 03 FF FC 00 05 40 00 50")
FORMAT_A = bytes.fromhex(
    "FE 81 FF 55 37 A9 6A 6E 38 58 6C 1F B7 5B F8 62 BF 80 3E 78 BB 65 0D 28 3B 0A 37 AC"
    " 77 3D 00 28 4B FA 34 D8")

PROPS = settings(max_examples=40, deadline=None)


def frames(n: int, start: int = 0, seed: int = 0, status: int = 0xC0) -> tuple[bytes, np.ndarray]:
    """n consecutive frames with random counts; returns the bytes and the counts (n, 6)."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(-32768, 32768, (n, 6))
    codec = FrameCodec()
    data = codec.encode_block(np.arange(start, start + n), np.full(n, status),
                              counts[:, :3] * GYRO_LSB, counts[:, 3:] * ACCEL_LSB)
    return data, counts


def decode_all(data: bytes, cuts: list[int] | None = None, preset: str = "dmars-19"
               ) -> tuple[list[ImuReading], FrameCodec]:
    codec = FrameCodec(preset)
    out: list[ImuReading] = []
    prev = 0
    for cut in sorted(cuts or []):
        out += codec.feed(data[prev:cut])
        prev = cut
    out += codec.feed(data[prev:])
    return out, codec


def test_vector_encodes_byte_exact() -> None:
    codec = FrameCodec("dmars-19")
    got = codec.encode(1000, 0x80, np.array([1, -2, 3]) * GYRO_LSB,
                       np.array([-4, 5, 16384]) * ACCEL_LSB)
    assert got == VECTOR
    assert VECTOR[-1] == 0x50


def test_vector_decodes() -> None:
    # alone the frame has nothing to lock on; the next two (counters 1001, 1002) confirm it
    nxt = b"".join(FrameCodec().encode(c, 0x80, np.zeros(3), np.zeros(3)) for c in (1001, 1002))
    out, codec = decode_all(VECTOR + nxt)
    assert len(out) == 3
    r = out[0]
    assert (r.counter, r.status) == (1000, 0x80)
    assert r.gx == pytest.approx(1 * GYRO_LSB) and r.gy == pytest.approx(-2 * GYRO_LSB)
    assert r.gz == pytest.approx(3 * GYRO_LSB)
    assert (r.ax, r.ay) == (pytest.approx(-4 * ACCEL_LSB), pytest.approx(5 * ACCEL_LSB))
    assert r.az == pytest.approx(9.8)
    assert not r.valid  # 0x80: initialised but gyro not enabled
    assert codec.stats.invalid_flags == 3
    # two frames are no lock (three consistent frames make one)
    assert decode_all(VECTOR + nxt[:19])[0] == []


def test_format_a_vector() -> None:
    assert crc32_mpeg2(FORMAT_A[:32]) == 0x4BFA34D8
    rows = np.frombuffer(FORMAT_A[:32], np.uint8).reshape(1, 32)
    assert int(crc32_mpeg2_rows(rows)[0]) == 0x4BFA34D8
    out, _ = decode_all(FORMAT_A, preset="kvh-format-a")
    assert len(out) == 1
    r = out[0]
    rate = KVH_FORMAT_A.rate_hz
    assert r.counter == 61 and r.status == 0x77 and r.valid
    assert r.gx / rate == pytest.approx(2.0e-5, rel=0.02)
    assert r.gy / rate == pytest.approx(5.2e-5, rel=0.02)
    assert r.gz / rate == pytest.approx(-1.3e-5, rel=0.02)
    assert r.ax / 9.80665 == pytest.approx(-1.0019, abs=1e-4)
    assert r.ay / 9.80665 == pytest.approx(-0.0035, abs=1e-4)
    assert r.az / 9.80665 == pytest.approx(0.0021, abs=1e-4)
    # and back: the same 36 bytes
    again = FrameCodec("kvh-format-a").encode(r.counter, r.status, (r.gx, r.gy, r.gz),
                                              (r.ax, r.ay, r.az), temperature=40)
    assert again == FORMAT_A


def test_format_a_rejects_bad_crc() -> None:
    bad = bytearray(FORMAT_A)
    bad[10] ^= 0x01
    out, codec = decode_all(bytes(bad) + FORMAT_A, preset="kvh-format-a")
    assert len(out) == 1
    assert codec.stats.frames == 1


def test_unknown_preset() -> None:
    with pytest.raises(ValueError, match="known"):
        get_layout("nope")


@PROPS
@given(n=st.integers(3, 60), start=st.integers(0, 2**32 - 1), seed=st.integers(0, 1000),
       data=st.data())
def test_split_anywhere_same_samples(n: int, start: int, seed: int, data: st.DataObject) -> None:
    stream, _ = frames(n, start, seed)
    garbage = data.draw(st.binary(max_size=40))
    stream = garbage + stream
    cuts = data.draw(st.lists(st.integers(0, len(stream)), max_size=8))
    whole, c1 = decode_all(stream)
    split, c2 = decode_all(stream, cuts)
    assert split == whole
    assert c1.stats == c2.stats
    assert len(whole) == n


@PROPS
@given(n=st.integers(3, 50), start=st.integers(0, 2**32 - 1), seed=st.integers(0, 1000))
def test_encode_decode_identity(n: int, start: int, seed: int) -> None:
    stream, counts = frames(n, start, seed)
    out, codec = decode_all(stream)
    assert [r.counter for r in out] == [(start + i) % 2**32 for i in range(n)]
    got = np.array([[r.gx, r.gy, r.gz, r.ax, r.ay, r.az] for r in out])
    back = np.rint(got / np.array([GYRO_LSB] * 3 + [ACCEL_LSB] * 3)).astype(np.int64)
    np.testing.assert_array_equal(back, counts)
    # and re-encoding the readings gives the very same bytes
    again = FrameCodec().encode_block(np.array([r.counter for r in out]),
                                      np.array([r.status for r in out]), got[:, :3], got[:, 3:])
    assert again == stream
    assert codec.stats.checksum_failures == codec.stats.resyncs == codec.stats.counter_gaps == 0


@PROPS
@given(n=st.integers(3, 30), seed=st.integers(0, 1000),
       junk=st.lists(st.binary(min_size=1, max_size=60), min_size=1, max_size=30))
def test_frames_between_garbage_all_recovered(n: int, seed: int, junk: list[bytes]) -> None:
    stream, _ = frames(n, 5000, seed)
    pieces = [stream[i * 19:(i + 1) * 19] for i in range(n)]
    mixed = b""
    for i, frame in enumerate(pieces):
        mixed += junk[i % len(junk)] + frame
    out, codec = decode_all(mixed)
    assert [r.counter for r in out] == list(range(5000, 5000 + n))
    assert codec.stats.counter_gaps == 0


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=600), st.lists(st.integers(0, 600), max_size=5))
def test_any_bytes_never_raise(data: bytes, cuts: list[int]) -> None:
    for preset in ("dmars-19", "kvh-format-a"):
        out, _ = decode_all(data, [c for c in cuts if c <= len(data)], preset)
        assert isinstance(out, list)


def test_megabytes_of_random_bytes_give_no_frames() -> None:
    rng = np.random.default_rng(1)
    codec = FrameCodec()
    total = 0
    for _ in range(8):
        total += len(codec.feed(rng.integers(0, 256, 1 << 19).astype(np.uint8).tobytes()))
    assert total == 0
    assert codec.stats.bytes == 4 << 20
    # the same decoder still locks onto real frames afterwards
    stream, _ = frames(10)
    assert len(codec.feed(stream)) == 10


def test_random_bytes_with_sync_bytes_seeded() -> None:
    # lots of 0x7E and valid XORs: only counter continuity can reject these
    rng = np.random.default_rng(2)
    body = rng.integers(0, 256, (50000, 18)).astype(np.uint8)
    body[:, 0] = 0x7E
    xor = np.bitwise_xor.reduce(body, axis=1)
    fake = np.concatenate([body, xor[:, None]], axis=1).tobytes()
    out, _ = decode_all(fake)
    assert out == []


def test_counter_rolls_over_2_pow_32() -> None:
    stream, _ = frames(20, 2**32 - 10)
    out, codec = decode_all(stream)
    assert [r.counter for r in out][:12] == [*range(2**32 - 10, 2**32), 0, 1]
    assert codec.stats.counter_gaps == 0


def test_rollover_across_2_pow_16_ticks() -> None:
    stream, _ = frames(20, 2**16 - 10)
    out, _ = decode_all(stream)
    assert [r.counter for r in out] == list(range(2**16 - 10, 2**16 + 10))


def test_corrupted_byte_costs_only_its_frame() -> None:
    stream, _ = frames(30, 100)
    bad = bytearray(stream)
    bad[10 * 19 + 7] ^= 0x5A
    out, codec = decode_all(bytes(bad))
    got = [r.counter for r in out]
    assert got == [c for c in range(100, 130) if c != 110]
    assert codec.stats.checksum_failures == 1
    assert codec.stats.counter_gaps == 1
    assert codec.stats.resyncs == 1


def test_dropped_byte_costs_only_its_frame() -> None:
    stream, _ = frames(30, 100)
    bad = stream[: 5 * 19 + 3] + stream[5 * 19 + 4:]
    out, codec = decode_all(bad)
    assert [r.counter for r in out] == [c for c in range(100, 130) if c != 105]
    assert codec.stats.resyncs == 1


def test_counter_jump_relocks_and_counts_gap() -> None:
    a, _ = frames(10, 0)
    b, _ = frames(10, 50000)
    out, codec = decode_all(a + b)
    assert len(out) == 20
    assert codec.stats.counter_gaps == 1


def test_invalid_status_counted() -> None:
    stream, _ = frames(5, 0, status=0x40)
    out, codec = decode_all(stream)
    assert len(out) == 5 and not any(r.valid for r in out)
    assert codec.stats.invalid_flags == 5


def test_feed_block_matches_feed() -> None:
    stream, _ = frames(100, 7)
    block = FrameCodec().feed_block(stream)
    assert block.readings() == FrameCodec().feed(stream)
    assert block.gyro.shape == (100, 3) and block.accel.shape == (100, 3)


def test_layout_table_drives_the_decoder() -> None:
    assert DMARS_19.record_dtype().itemsize == 19
    assert KVH_FORMAT_A.record_dtype().itemsize == 36


@PROPS
@given(n=st.integers(4, 80), seed=st.integers(0, 1000), data=st.data())
def test_damage_costs_only_the_frames_it_touches(n: int, seed: int, data: st.DataObject) -> None:
    stream, _ = frames(n, 77, seed)
    # the first three frames make the lock; damage from the fourth on
    hit = data.draw(st.sets(st.integers(3, n - 1), max_size=max(1, n // 4)))
    pieces = []
    for i in range(n):
        frame = bytearray(stream[i * 19:(i + 1) * 19])
        if i in hit:
            at = data.draw(st.integers(0, 18))
            if data.draw(st.booleans()):
                frame[at] ^= data.draw(st.integers(1, 255))  # corrupted byte
            else:
                del frame[at]  # dropped byte
        pieces.append(bytes(frame))
    whole = b"".join(pieces)
    start = 0
    for i, piece in enumerate(pieces):
        # a dropped byte that equals the next frame's sync leaves a frame whose XOR still
        # holds: no 8-bit XOR can see that, so such draws are not the decoder's to catch
        window = whole[start:start + 19]
        undetectable = (i in hit and len(window) == 19 and window[0] == 0x7E
                        and np.bitwise_xor.reduce(np.frombuffer(window, np.uint8)) == 0)
        assume(not undetectable)
        start += len(piece)
    out, _ = decode_all(whole)
    got = [r.counter for r in out]
    assert got == sorted(set(got))
    assert {77 + i for i in range(n) if i not in hit} <= set(got)
    # what comes out is genuine (a damaged frame can still come out whole, e.g. a dropped sync
    # byte after a checksum byte that happens to be 0x7E)
    original = {r.counter: r for r in decode_all(stream)[0]}
    assert all(r == original[r.counter] for r in out)


def test_frame_at_a_time_equals_whole_stream_through_faults() -> None:
    # One frame per feed takes the in-step fast path; the whole stream takes the array path.
    # A corrupted frame, a counter gap and a stray byte in between must not make them differ.
    enc = FrameCodec("dmars-19")
    counters = [*range(10, 30), *range(35, 60)]  # a gap of 5
    frames = [enc.encode(c, 0xC0, (0.01 * c, -0.02, 0.03), (0.1, 0.2, 9.8)) for c in counters]
    bad = bytearray(frames[7])
    bad[9] ^= 0x40  # checksum failure
    frames[7] = bytes(bad)
    frames[30] = b"\x7e" + frames[30]  # a stray sync byte before a frame
    whole, split = FrameCodec("dmars-19"), FrameCodec("dmars-19")
    a = whole.feed(b"".join(frames))
    b = [r for f in frames for r in split.feed(f)]
    assert a == b
    assert whole.stats == split.stats
    assert len(a) == len(counters) - 1
    # failures: the corrupted frame and the misaligned frame at the stray byte; gaps: the
    # frame lost to corruption and the deliberate jump
    assert split.stats.checksum_failures == 2 and split.stats.counter_gaps == 2


@pytest.mark.parametrize("preset", ["dmars-19", "kvh-format-a"])
def test_one_frame_paths_equal_the_array_path(preset: str) -> None:
    # feed() one frame at a time decodes with struct, feed_block() with numpy: same readings,
    # same statistics (invalid flags included), for every layout.
    enc = FrameCodec(preset)
    valid = enc.layout.valid_value
    rng = np.random.default_rng(3)
    frames = [enc.encode(c, valid if c % 7 else 0, tuple(rng.normal(0, 0.5, 3)),
                         tuple(rng.normal(0, 5.0, 3))) for c in range(1, 60)]
    one, blocks, whole = FrameCodec(preset), FrameCodec(preset), FrameCodec(preset)
    a = [r for f in frames for r in one.feed(f)]
    b = [r for f in frames for r in blocks.feed_block(f).readings()]
    c = whole.feed(b"".join(frames))
    assert a == b == c and len(a) == len(frames)
    assert one.stats == blocks.stats == whole.stats
    assert one.stats.invalid_flags == sum(1 for k in range(1, 60) if k % 7 == 0)


@pytest.mark.parametrize("p_sync", [0.5, 0.75])
def test_noise_rich_in_sync_bytes_gives_no_frames(p_sync: float) -> None:
    # 0x7E-rich noise has structured "counters" (0x7E7E7E..) that continue each other: one
    # confirming frame made a lock on it (25 false frames in 2.5 MB); three consistent ones
    # make none
    rng = np.random.default_rng(11)
    noise = rng.integers(0, 256, 1 << 20).astype(np.uint8)
    noise[rng.random(noise.size) < p_sync] = 0x7E
    codec = FrameCodec()
    out = [r for i in range(0, noise.size, 4096) for r in codec.feed(noise[i:i + 4096].tobytes())]
    assert out == []
    stream, _ = frames(10)  # and it still locks onto real frames after
    assert len(codec.feed(stream)) == 10


def _straddle_case(k: int) -> tuple[bytes, dict[int, ImuReading]]:
    """Frames 0-20 with frame 10 cut after ``k`` bytes, chosen so that the straddle of frame 10's
    head and frame 11's start passes the XOR and continues the counter (what made it decode)."""
    # counters whose bytes make the mixed counter of a cut inside it continue the one before
    base = {2: 0x007DFFF0 - 10, 3: 0x00007DF0 - 10, 4: 0x00001070 - 10}.get(k, 1000)
    enc = FrameCodec()
    for seed in range(100_000):
        rng = np.random.default_rng(seed)
        counts = rng.integers(-32768, 32768, (21, 6))
        data = enc.encode_block(np.arange(base, base + 21), np.full(21, 0xC0),
                                counts[:, :3] * GYRO_LSB, counts[:, 3:] * ACCEL_LSB)
        f10, f11 = data[190:209], data[209:228]
        s = f10[:k] + f11[:19 - k]
        c_s = int.from_bytes(s[1:5], "big")
        if (np.bitwise_xor.reduce(np.frombuffer(s, np.uint8)) == 0
                and 0 < c_s - (base + 9) <= 200):
            original = {r.counter: r for r in FrameCodec().feed(data)}
            return data[:190] + f10[:k] + data[209:], original
    raise AssertionError(f"no straddle case for k={k}")


@pytest.mark.parametrize("k", range(2, 18))
def test_a_frame_cut_short_never_straddles_into_a_false_frame(k: int) -> None:
    # a truncated frame and the start of the next passed as one frame one time in 256 (the
    # XOR), with a continuing counter and wrong values; its tail holds the next frame's head
    stream, original = _straddle_case(k)
    for cuts in ([], list(range(0, len(stream), 19)), [190 + k, 209 + k - 1]):
        out, _ = decode_all(stream, cuts)
        assert all(r == original.get(r.counter) for r in out), cuts
        # the frame after the cut one is recovered (the straddle is rejected, not its tail)
        assert [r.counter - out[0].counter for r in out] == [*range(10), *range(11, 21)]
