"""SLCAN (Lawicel) line framing: frames out, replies skipped, damaged lines counted."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.slcan import MAX_LINE, SlcanFramer, encode_line


def test_frames_of_every_kind() -> None:
    text = (b"t1A08DEADBEEF00112233\r"  # standard, 8 bytes
            b"T000010002BEEF\r"  # extended, 2 bytes
            b"t1230\r"  # no payload
            b"t1A01ab1234\r"  # a time stamp after the payload, lower-case hex
            b"r1A08\rR000010002\r"  # remote frames: no data, skipped
            b"d1A09" + b"00" * 12 + b"\r")  # CAN FD: length code 9 = 12 bytes
    c = SlcanFramer()
    assert c.feed(text) == [(0x1A0, False, bytes.fromhex("DEADBEEF00112233")),
                            (0x1000, True, b"\xbe\xef"), (0x123, False, b""),
                            (0x1A0, False, b"\xab"), (0x1A0, False, bytes(12))]
    assert c.stats.checksum_failures == 0 and c.stats.dropped_bytes == 0


def test_replies_to_commands_are_no_frames_and_no_damage() -> None:
    c = SlcanFramer()
    assert c.feed(b"\r\a\rz\rZ\rV1013\rNA123\rF00\rv0101\r") == []
    assert c.stats.checksum_failures == 0


@pytest.mark.parametrize("line", [
    b"t1A\r",  # python-can: IndexError
    b"t1A0\r",  # python-can: IndexError
    b"t1A08AB\r",  # payload shorter than its length (python-can took one byte)
    b"t1A08" + b"00" * 9 + b"\r",  # longer
    b"t1A09" + b"00" * 9 + b"\r",  # classical length 9
    b"t8000\r",  # an 11-bit identifier beyond 0x7FF
    b"T200000000\r",  # a 29-bit one beyond 0x1FFFFFFF
    b"t1A02 0FF\r",  # whitespace (python-can's fromhex skipped it)
    b"t1A02G0FF\r",
    b"\xff\xfe\r",  # not ASCII (python-can: UnicodeDecodeError)
    b"hello\r",
])
def test_damaged_lines_are_counted_never_raised(line: bytes) -> None:
    good = encode_line(0x1A0, False, b"\x01" * 8)
    c = SlcanFramer()
    assert c.feed(good + line + good) == [(0x1A0, False, b"\x01" * 8)] * 2
    assert c.stats.checksum_failures == 1 and c.stats.dropped_bytes == len(line)  # with CR


def test_an_unterminated_run_is_dropped_as_one_resync() -> None:
    good = encode_line(0x1A0, False, b"\x02" * 8)
    c = SlcanFramer()
    out = c.feed(good + b"t" * (MAX_LINE + 10)) + c.feed(b"0" * 500) + c.feed(b"\r" + good)
    assert out == [(0x1A0, False, b"\x02" * 8)] * 2
    assert c.stats.resyncs == 1 and c.stats.checksum_failures == 0
    assert c.stats.dropped_bytes == MAX_LINE + 10 + 500 + 1


def test_slcan_alphabet_noise_never_raises() -> None:
    # 10^5 bytes of the characters SLCAN lines are made of: python-can's parser raised
    # IndexError on about 1.6 in 1000 bytes of this
    rng = np.random.default_rng(7)
    alphabet = np.frombuffer(b"tTrR0123456789ABCDEF\r", np.uint8)
    noise = alphabet[rng.integers(0, alphabet.size, 100_000)].tobytes()
    c = SlcanFramer()
    frames = c.feed(noise)
    assert c.stats.checksum_failures > 1000
    # what comes out is well-formed: identifiers in range, payloads of a classical length
    assert all(0 <= fid <= (0x1FFFFFFF if ext else 0x7FF) and len(data) <= 8
               for fid, ext, data in frames)


def test_encode_line_is_what_the_framer_reads() -> None:
    frames = [(0x7FF, False, b""), (0x1FFFFFFF, True, bytes(range(8))), (0x1A0, False, b"\x00")]
    assert SlcanFramer().feed(b"".join(encode_line(*f) for f in frames)) == frames
    assert encode_line(0x1A0, False, b"\xab\x01") == b"t1A02AB01\r"
