"""Pure codec for the SLCAN (Lawicel) text an adapter sends: lines -> CAN frames.

No I/O. ``SlcanFramer.feed(bytes)`` returns the data frames completed so far as
``(arbitration_id, is_extended, payload)``; ``encode_line`` gives an adapter's line for one
frame (the fake adapter's). Lines end in CR; an adapter answers a command with CR (OK) or BEL
(error), ``z``/``Z`` (sent), ``V``/``v``/``N``/``F`` plus a few characters (version, serial
number, status): those are no frames and are skipped. (A BEL is no frame's end, but a line cut
by one is read like one cut by CR.)

A frame line is checked exactly — ``t``/``r`` + 3 hex digits (≤ 0x7FF), ``T``/``R`` + 8 (≤
0x1FFFFFFF), the length digit (0-8), twice that many hex digits of payload (none for the remote
``r``/``R``), and optionally the 4 hex digits of an adapter's time stamp; CAN FD ``d``/``D``/
``b``/``B`` with their length code (0-F). Anything else is a damaged line: counted in
``stats.checksum_failures`` (and its bytes in ``dropped_bytes``), never raised. (python-can's own
parser raises ``IndexError`` on a short line such as ``t1A`` and takes a short payload.) Remote
frames are skipped. The output does not depend on how the stream is cut (``drivers.lines``).
"""

from __future__ import annotations

import binascii
import re
from typing import Literal

from drivers.lines import LineSplitter
from drivers.stats import CodecStats
from drivers.wheels_can import CanFrame

# first byte -> (identifier digits, extended, remote, CAN FD)
_KINDS = {
    ord("t"): (3, False, False, False), ord("T"): (8, True, False, False),
    ord("r"): (3, False, True, False), ord("R"): (8, True, True, False),
    ord("d"): (3, False, False, True), ord("D"): (8, True, False, True),
    ord("b"): (3, False, False, True), ord("B"): (8, True, False, True),
}
_FD_BYTES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
# an adapter's answers to the host's commands (python-can sends C, S<n>, O/L, V, N, F)
_REPLY = re.compile(rb"[zZ]?|[Vv][0-9A-Za-z]{4}|N[0-9A-Za-z]{4}|F[0-9A-Fa-f]{2}")
_HEX = re.compile(rb"[0-9A-Fa-f]*")
_STAMP_DIGITS = 4
#: The longest line: an extended CAN FD frame of 64 bytes with a time stamp (and its CR).
MAX_LINE = 1 + 8 + 1 + 2 * 64 + _STAMP_DIGITS


class SlcanFramer:
    """SLCAN lines -> data frames. ``stats`` may be shared with the frame decoder: the framer
    counts only what it rejects (``checksum_failures``, ``resyncs``, ``dropped_bytes``)."""

    def __init__(self, stats: CodecStats | None = None) -> None:
        self.stats = stats if stats is not None else CodecStats()
        self._lines = LineSplitter(b"\r\a", MAX_LINE, self.stats)

    def reset(self) -> None:
        self._lines.reset()

    def feed(self, data: bytes) -> list[CanFrame]:
        """Data frames completed by ``data`` (any bytes; never raises)."""
        out: list[CanFrame] = []
        st = self.stats
        dropped = self._lines.DROPPED
        for line in self._lines.split(data):
            if line is dropped:  # an over-long line, counted by the splitter
                continue
            frame = _parse(line)
            if frame is False:
                st.checksum_failures += 1
                st.dropped_bytes += len(line) + 1
            elif frame is not None:
                out.append(frame)
        return out


def _parse(body: bytes) -> CanFrame | Literal[False] | None:
    """The data frame on a line (without its CR or BEL); None for a reply to a command or a
    remote frame; False for a damaged line."""
    kind = _KINDS.get(body[0]) if body else None
    if kind is None:
        return None if _REPLY.fullmatch(body) else False
    id_digits, extended, remote, fd = kind
    head = 1 + id_digits
    n = len(body)
    if n <= head or not _HEX.fullmatch(body, 1):
        return False
    code = int(body[head:head + 1], 16)
    if fd:
        size = _FD_BYTES[code]
    elif code > 8:
        return False
    else:
        size = 0 if remote else code
    end = head + 1 + 2 * size
    arbitration_id = int(body[1:head], 16)
    if n not in (end, end + _STAMP_DIGITS) or arbitration_id > (0x1FFFFFFF if extended else 0x7FF):
        return False
    if remote:
        return None
    return arbitration_id, extended, binascii.a2b_hex(body[head + 1:end])


def encode_line(arbitration_id: int, is_extended: bool, data: bytes) -> bytes:
    """An adapter's line for a classical data frame (no time stamp)."""
    head = f"T{arbitration_id:08X}" if is_extended else f"t{arbitration_id:03X}"
    return f"{head}{len(data):d}{data.hex().upper()}\r".encode("ascii")
