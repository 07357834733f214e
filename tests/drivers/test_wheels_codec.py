"""Wheel-encoder CAN codec: compiled from the DBC, checked against cantools itself."""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.wheels_can import WheelCodec, WheelSignals, default_dbc_path, max_step_ticks_at

PROPS = settings(max_examples=60, deadline=None)

OTHER_DBC = """VERSION ""
NS_ :
BS_:
BU_: NODE
BO_ 2147487744 WHEELS_BE: 8 NODE
 SG_ LEFT_CNT : 7|16@0+ (1,0) [0|65535] "" NODE
 SG_ RIGHT_CNT : 23|16@0+ (1,0) [0|65535] "" NODE
 SG_ ALIVE : 35|4@0+ (1,0) [0|15] "" NODE
 SG_ SIGNED_THING : 45|10@0- (1,0) [-512|511] "" NODE
 SG_ CRC8 : 63|8@0+ (1,0) [0|255] "" NODE
"""


@pytest.fixture(scope="module")
def db() -> cantools.database.can.Database:
    d = cantools.database.can.Database()
    d.add_dbc_file(str(default_dbc_path()))
    return d


def test_default_dbc_is_package_data(db: cantools.database.can.Database) -> None:
    msg = db.get_message_by_name("REAR_WHEEL_TICKS")
    assert msg.frame_id == 0x1A0 and msg.length == 8 and not msg.is_extended_frame
    assert msg.cycle_time == 10
    c = WheelCodec()
    assert c.frame_id == 0x1A0 and c.tick_modulus == 2**16 and c.counter_modulus == 16


@PROPS
@given(st.binary(min_size=8, max_size=8))
def test_compiled_decode_equals_cantools(db: cantools.database.can.Database,
                                         payload: bytes) -> None:
    c = WheelCodec()
    want = db.decode_message(0x1A0, payload, decode_choices=False)
    little, big = int.from_bytes(payload, "little"), int.from_bytes(payload, "big")
    for spec in (c.left, c.right, c.left_valid, c.right_valid, c.left_dir, c.right_dir,
                 c.counter, c.checksum):
        assert spec is not None
        assert spec.raw(little, big) == want[spec.name]


@PROPS
@given(st.integers(0, 15), st.integers(0, 65535), st.integers(0, 65535), st.booleans(),
       st.booleans(), st.integers(0, 3), st.integers(0, 3))
def test_encode_equals_cantools_and_roundtrips(db: cantools.database.can.Database, counter: int,
                                               lt: int, rt: int, lv: bool, rv: bool,
                                               ld: int, rd: int) -> None:
    c = WheelCodec()
    payload = c.encode(counter, lt, rt, lv, rv, ld, rd)
    values = db.decode_message(0x1A0, payload, decode_choices=False)
    assert (values["ROLLING_COUNTER"], values["RL_TICKS"], values["RR_TICKS"]) == (counter, lt,
                                                                                   rt)
    assert (values["RL_VALID"], values["RR_VALID"], values["RL_DIR"], values["RR_DIR"]) == (
        int(lv), int(rv), ld, rd)
    body = payload[:7]
    assert values["CHECKSUM"] == 0xFF ^ ((sum(body) + 0xA0 + 0x01) & 0xFF)
    r = WheelCodec().feed_frame(0x1A0, False, payload)
    assert r is not None and (r.counter, r.left_ticks, r.right_ticks) == (counter, lt, rt)


def test_other_dbc_big_endian_extended(tmp_path: Path) -> None:
    path = tmp_path / "other.dbc"
    path.write_text(OTHER_DBC)
    d = cantools.database.can.Database()
    d.add_dbc_file(str(path))
    sig = WheelSignals(message="WHEELS_BE", left_ticks="LEFT_CNT", right_ticks="RIGHT_CNT",
                       left_valid=None, right_valid=None, left_direction=None,
                       right_direction=None, counter="ALIVE", checksum="CRC8",
                       checksum_kind="xor8")
    c = WheelCodec(path, sig)
    assert c.is_extended and c.frame_id == 0x1000
    import random
    rnd = random.Random(4)
    for _ in range(200):
        payload = bytes(rnd.randrange(256) for _ in range(8))
        want = d.decode_message(c.frame_id, payload, decode_choices=False)
        little, big = int.from_bytes(payload, "little"), int.from_bytes(payload, "big")
        for spec in (c.left, c.right, c.counter, c.checksum):
            assert spec is not None
            assert spec.raw(little, big) == want[spec.name]
    payload = c.encode(9, 40000, 123)
    want = d.decode_message(c.frame_id, payload, decode_choices=False)
    assert (want["ALIVE"], want["LEFT_CNT"], want["RIGHT_CNT"]) == (9, 40000, 123)
    x = 0
    for b in payload[:7]:
        x ^= b
    assert want["CRC8"] == x


def test_unknown_signal_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="NO_SUCH"):
        WheelCodec(signals=WheelSignals(left_ticks="NO_SUCH"))


@PROPS
@given(st.integers(0, 65535), st.lists(st.integers(-3000, 3000), min_size=1, max_size=40),
       st.integers(0, 15))
def test_deltas_across_16_bit_rollover(start: int, steps: list[int], c0: int) -> None:
    enc = WheelCodec()
    dec = WheelCodec()
    ticks = start
    frames = [enc.encode(c0, ticks, 65535 - ticks)]
    for i, s in enumerate(steps, 1):
        ticks += s
        frames.append(enc.encode(c0 + i, ticks % 65536, (65535 - ticks) % 65536))
    out = dec.feed((0x1A0, False, f) for f in frames)
    assert not out[0].valid
    assert [(r.left_delta, r.right_delta) for r in out[1:]] == [(s, -s) for s in steps]
    assert all(r.valid for r in out[1:])


def test_counter_gap_breaks_chain_and_is_counted() -> None:
    enc = WheelCodec()
    dec = WheelCodec()
    frames = [enc.encode(0, 0, 0), enc.encode(1, 10, 10), enc.encode(3, 30, 30),
              enc.encode(4, 40, 40)]
    out = dec.feed((0x1A0, False, f) for f in frames)
    assert [r.valid for r in out] == [False, True, False, True]
    assert out[3].left_delta == 10
    assert dec.stats.counter_gaps == 1


def test_checksum_invalid_bits_and_foreign_ids() -> None:
    enc = WheelCodec()
    dec = WheelCodec()
    bad = bytearray(enc.encode(1, 10, 10))
    bad[0] ^= 1
    frames = [(0x1A0, False, enc.encode(0, 0, 0)), (0x1A0, False, bytes(bad)),
              (0x123, False, b"\0" * 8), (0x1A0, False, enc.encode(2, 20, 20, left_valid=False)),
              (0x1A0, False, enc.encode(3, 30, 30)),
              (0x1A0, False, enc.encode(4, 40, 40, right_direction=3)),
              (0x1A0, False, b"\0" * 3)]
    out = dec.feed(frames)
    assert [r.valid for r in out] == [False, False, False, False]
    assert dec.stats.checksum_failures == 2 and dec.stats.invalid_flags == 2


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0x1A0, 0x1A1, 0]), st.booleans(),
                          st.binary(max_size=9)),
                max_size=30))
def test_any_frames_never_raise(frames: list[tuple[int, bool, bytes]]) -> None:
    assert isinstance(WheelCodec().feed(frames), list)


def test_an_extended_frame_never_aliases_the_standard_id() -> None:
    # a 29-bit frame with identifier 0x1A0 used to decode as the 11-bit wheel message
    enc = WheelCodec()
    dec = WheelCodec()
    frames = [enc.encode(i, 10 * i, 10 * i) for i in range(4)]
    assert dec.feed((0x1A0, True, f) for f in frames) == []
    assert dec.stats.frames == 0 and dec.stats.bytes == 0
    assert len(dec.feed((0x1A0, False, f) for f in frames)) == 4


def test_extended_dbc_message_needs_the_extended_flag(tmp_path: Path) -> None:
    path = tmp_path / "other.dbc"
    path.write_text(OTHER_DBC)
    sig = WheelSignals(message="WHEELS_BE", left_ticks="LEFT_CNT", right_ticks="RIGHT_CNT",
                       left_valid=None, right_valid=None, left_direction=None,
                       right_direction=None, counter="ALIVE", checksum="CRC8",
                       checksum_kind="xor8")
    c = WheelCodec(path, sig)
    payload = c.encode(1, 5, 5)
    assert c.feed_frame(0x1000, False, payload) is None
    assert c.feed_frame(0x1000, True, payload) is not None


def test_top_speed_bound_from_the_vehicle() -> None:
    # 45 m/s on 0.36 m wheels with 2048 ticks per turn: 407.4 ticks per 10 ms frame, +10 %
    assert max_step_ticks_at(45.0, 0.36, 2048, 0.01) == 449
    assert max_step_ticks_at(22.5, 0.36, 2048, 0.01) == 225  # 224.09
    assert max_step_ticks_at(45.0, 0.36, 1024, 0.02) == 449


def test_tick_step_beyond_the_top_speed_is_rejected_and_counted() -> None:
    enc = WheelCodec()
    dec = WheelCodec(max_step_ticks=449)
    ticks = [(0, 0), (449, -449), (449 + 450, 0), (449 + 451, 1), (65535, 1)]
    out = dec.feed((0x1A0, False, enc.encode(i, lt % 65536, rt % 65536))
                   for i, (lt, rt) in enumerate(ticks))
    assert [r.valid for r in out] == [False, True, False, True, False]
    assert [(r.left_delta, r.right_delta) for r in out] == [(0, 0), (449, -449), (0, 0), (1, 1),
                                                            (0, 0)]
    assert dec.stats.out_of_range == 2
    # no bound without a vehicle (the codec alone knows no wheel)
    assert all(r.valid for r in WheelCodec().feed(
        (0x1A0, False, enc.encode(i, 5000 * i, 0)) for i in range(1, 4))[1:])
