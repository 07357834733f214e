"""The counters every codec keeps; the transport merges them into its health snapshot."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class CodecStats:
    """What a codec accepted and what it rejected, and why (every rejected byte counts once).

    ``frames``: frames (lines, words) accepted; ``bytes``: bytes fed; ``checksum_failures``:
    frames that failed their integrity check (checksum, parity, the exact line shape);
    ``resyncs``: times the decoder lost step and had to search for the next frame;
    ``counter_gaps``: accepted frames whose counter did not continue by one; ``invalid_flags``:
    accepted frames the device itself flags as bad; ``dropped_bytes``: bytes outside accepted
    frames; ``out_of_range``: frames that decoded but hold a physically impossible value (a
    rate beyond the device's range, a tick step beyond the top speed), never emitted as valid.
    """

    frames: int = 0
    bytes: int = 0
    checksum_failures: int = 0
    resyncs: int = 0
    counter_gaps: int = 0
    invalid_flags: int = 0
    dropped_bytes: int = 0
    out_of_range: int = 0
