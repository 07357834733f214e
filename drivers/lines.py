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

    __slots__ = ("DROPPED", "_buf", "_discard", "_sep", "_split", "max_bytes", "stats")

    def __init__(self, terminators: bytes, max_bytes: int, stats: CodecStats) -> None:
        self.DROPPED = terminators[:1]
        # one terminator: bytes.split; more: a regex split (a lambda per call would cost more)
        self._sep = terminators if len(terminators) == 1 else None
        self._split = re.compile(b"[" + re.escape(terminators) + b"]").split
        self.max_bytes = max_bytes
        self.stats = stats
        self._buf = b""
        self._discard = False  # the head of the next line was dropped as over-long

    def reset(self) -> None:
        self._buf = b""
        self._discard = False

    def split(self, data: bytes) -> list[bytes]:
        buf = self._buf + data if self._buf else data
        lines = buf.split(self._sep) if self._sep is not None else self._split(buf)
        rest = lines.pop()
        if self._discard:
            if not lines:  # still inside the over-long line
                self.stats.dropped_bytes += len(rest)
                self._buf = b""
                return []
            self.stats.dropped_bytes += len(lines[0]) + 1
            del lines[0]
            self._discard = False
        if len(buf) > self.max_bytes:  # (else no line, nor the rest, can be over-long)
            rest = self._drop_long(lines, rest)
        self._buf = rest
        return lines

    def _drop_long(self, lines: list[bytes], rest: bytes) -> bytes:
        st, limit = self.stats, self.max_bytes
        if lines and max(map(len, lines)) > limit:
            for i, line in enumerate(lines):
                if len(line) > limit:
                    st.resyncs += 1
                    st.dropped_bytes += len(line) + 1
                    lines[i] = self.DROPPED
        if len(rest) > limit:
            st.resyncs += 1
            st.dropped_bytes += len(rest)
            self._discard = True
            lines.append(self.DROPPED)
            return b""
        return rest
