"""Reading aided-ins MCAP recordings, also ones a crash cut short (no footer, torn record).

The writer flushes whole chunks, so a file cut at any point holds every chunk written before
the cut; a stream reader takes them in file order until the torn end.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader


@dataclass(slots=True, frozen=True)
class RecordedMessage:
    topic: str
    t_mono_ns: int  # publish_time: host monotonic receive or publication time
    t_utc_ns: int  # log_time
    data: bytes


@dataclass(slots=True)
class Recording:
    metadata: dict[str, str]
    messages: list[RecordedMessage]
    complete: bool  # the file ended with its footer


def read_recording(path: Path) -> Recording:
    """Every message of one file in file order (the order the writer got them)."""
    channels: dict[int, str] = {}
    metadata: dict[str, str] = {}
    messages: list[RecordedMessage] = []
    complete = False
    with Path(path).open("rb") as f:
        reader = StreamReader(f, record_size_limit=1 << 30)
        try:
            for record in reader.records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    messages.append(RecordedMessage(channels.get(record.channel_id, "?"),
                                                    record.publish_time, record.log_time,
                                                    bytes(record.data)))
                elif isinstance(record, Metadata) and record.name == "aided-ins":
                    metadata = dict(record.metadata)
            complete = True
        except (McapError, EOFError, struct.error, ValueError):
            # A torn tail after a crash: keep what was complete.
            pass
    return Recording(metadata, messages, complete)


def iter_topic(rec: Recording, topic: str) -> Iterator[RecordedMessage]:
    return (m for m in rec.messages if m.topic == topic)
