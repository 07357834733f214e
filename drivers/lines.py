"""Cutting a byte stream into terminated lines, the same whatever way the stream is chunked.

Shared by the text protocols (KVH ``dsp-ascii``, SLCAN). A line longer than ``max_bytes``
(terminator included) cannot be a valid one: it is dropped and counted once as a resync, however
it arrives — whole, or as an unterminated run that outgrows ``max_bytes`` (dropped at once, and
its continuation up to the next terminator dropped with it). So the buffer stays bounded and
the output and counters do not depend on the cut points. Where a line was dropped the output
holds ``b""`` (never a line: lines end in a terminator), so a decoder can break its chain of
readings at that point (e.g. the integrated angle's deltas).
"""

from __future__ import annotations

import re

from drivers.stats import CodecStats


class LineSplitter:
    """``split(data)`` -> the complete lines (each ending in one of ``terminators``), and
    ``b""`` where an over-long one was dropped."""

    __slots__ = ("_buf", "_discard", "_line", "_terminators", "max_bytes", "stats")

    def __init__(self, terminators: bytes, max_bytes: int, stats: CodecStats) -> None:
        self._terminators = terminators
        self._line = re.compile(b"[^" + re.escape(terminators) + b"]*[" + re.escape(terminators)
                                + b"]")
        self.max_bytes = max_bytes
        self.stats = stats
        self._buf = b""
        self._discard = False  # the head of the next line was dropped as over-long

    def reset(self) -> None:
        self._buf = b""
        self._discard = False

    def split(self, data: bytes) -> list[bytes]:
        buf = self._buf + data if self._buf else data
        end = max(buf.rfind(t) for t in self._terminators) + 1 if len(self._terminators) > 1 \
            else buf.rfind(self._terminators) + 1
        st = self.stats
        if end:
            lines = self._line.findall(buf, 0, end)
            rest = buf[end:]
        else:
            lines, rest = [], buf
        if self._discard:
            if not lines:  # still inside the over-long line
                st.dropped_bytes += len(rest)
                self._buf = b""
                return []
            st.dropped_bytes += len(lines[0])
            del lines[0]
            self._discard = False
        limit = self.max_bytes
        if any(len(line) > limit for line in lines):
            for i, line in enumerate(lines):
                if len(line) > limit:
                    st.resyncs += 1
                    st.dropped_bytes += len(line)
                    lines[i] = b""
        if len(rest) >= limit:  # with its terminator it would be over-long
            st.resyncs += 1
            st.dropped_bytes += len(rest)
            rest = b""
            self._discard = True
            lines.append(b"")
        self._buf = rest
        return lines
