"""Cutting a byte stream into terminated lines, the same whatever way the stream is chunked.

Shared by the text protocols (KVH ``dsp-ascii``, SLCAN). A line longer than ``max_bytes``
(without its terminator) cannot be a valid one: it is dropped and counted once as a resync,
however it arrives — whole, or as an unterminated run that outgrows ``max_bytes`` (dropped at
once, and its continuation up to the next terminator dropped with it). So the buffer stays
bounded and the output and counters do not depend on the cut points. Where a line was dropped
the output holds ``DROPPED`` (a terminator: never a line's content), so a decoder can break its
chain of readings there (e.g. the integrated angle's deltas).
"""

from __future__ import annotations

import re

from drivers.stats import CodecStats


class LineSplitter:
    """``split(data)`` -> the contents of the lines completed (terminators removed)."""

    __slots__ = ("DROPPED", "_buf", "_discard", "_split", "_terminators", "max_bytes", "stats")

    def __init__(self, terminators: bytes, max_bytes: int, stats: CodecStats) -> None:
        self._terminators = terminators
        self.DROPPED = terminators[:1]
        if len(terminators) == 1:
            self._split = lambda buf: buf.split(terminators)
        else:
            self._split = re.compile(b"[" + re.escape(terminators) + b"]").split
        self.max_bytes = max_bytes
        self.stats = stats
        self._buf = b""
        self._discard = False  # the head of the next line was dropped as over-long

    def reset(self) -> None:
        self._buf = b""
        self._discard = False

    def split(self, data: bytes) -> list[bytes]:
        st = self.stats
        lines = self._split(self._buf + data if self._buf else data)
        rest = lines.pop()
        if self._discard:
            if not lines:  # still inside the over-long line
                st.dropped_bytes += len(rest)
                self._buf = b""
                return []
            st.dropped_bytes += len(lines[0]) + 1
            del lines[0]
            self._discard = False
        limit = self.max_bytes
        if lines and max(map(len, lines)) > limit:
            for i, line in enumerate(lines):
                if len(line) > limit:
                    st.resyncs += 1
                    st.dropped_bytes += len(line) + 1
                    lines[i] = self.DROPPED
        if len(rest) > limit:
            st.resyncs += 1
            st.dropped_bytes += len(rest)
            rest = b""
            self._discard = True
            lines.append(self.DROPPED)
        self._buf = rest
        return lines
