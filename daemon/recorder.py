"""Recording to MCAP: raw device bytes, CAN frames, the fused samples, the published poses.

One writer thread owns the file; the other threads only append records to a bounded queue, so
a slow card or a full disk never holds up navigation. The writer wakes every ``write_period_s``
(0.1 s) and writes what has queued: one wake-up per period instead of one per record (hundreds
a second, each costing more CPU than the record). Files go to the configured directory as
``aided-ins-<UTC start>-<n>.mcap`` and are rotated at the configured size. The writer flushes
(completes the current chunk and writes it) at least every ``flush_interval_s``, so a crash
loses at most that much. Any OSError (ENOSPC above all) stops recording, says why in
:attr:`Recorder.error`, and drops further records; navigation carries on.

Channels (``message_encoding``):

- ``/raw/<device>`` (``aided-ins.raw``): the bytes one read returned; ``publish_time`` is the
  receive time stamp, ns on the host monotonic clock
- ``/raw/can`` (``aided-ins.can``): ``<I`` arbitration id, ``<B`` flags (1 extended, 2 remote,
  4 error), ``<B`` length, then the data
- ``/samples`` (``aided-ins.samples``): the samples in the exact order the fusion thread took
  them, see :mod:`daemon.sample_codec` — this is what replay feeds the pipeline
- ``/set_pose``, ``/clock`` (JSON): inputs to the fusion thread other than samples
- ``<prefix>/pose``, ``<prefix>/status`` (``json`` with a JSON schema): what was published

``log_time`` is UTC ns (for Foxglove's timeline); ``publish_time`` the host monotonic ns.
The metadata record ``aided-ins`` holds the configuration text and the version.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from mcap.writer import CompressionType, Writer

from daemon.thread_names import name_this_thread

log = logging.getLogger(__name__)

RAW_ENCODING = "aided-ins.raw"
CAN_ENCODING = "aided-ins.can"
SAMPLES_ENCODING = "aided-ins.samples"

_POSE_SCHEMA = {
    "type": "object",
    "title": "aided-ins pose",
    "properties": {
        "seq": {"type": "integer"}, "t_mono": {"type": "number"}, "utc": {"type": "string"},
        "state": {"type": "string"},
        "ned_m": {"type": "array", "items": {"type": "number"}},
        "lat_deg": {"type": "number"}, "lon_deg": {"type": "number"},
        "height_m": {"type": "number"},
        "vel_ned_mps": {"type": "array", "items": {"type": "number"}},
        "rpy_deg": {"type": "array", "items": {"type": "number"}},
        "quat_wxyz": {"type": "array", "items": {"type": "number"}},
        "std": {"type": "object"},
    },
}
_OBJECT_SCHEMA = {"type": "object"}

def can_record(arbitration_id: int, data: bytes, is_extended: bool = False,
               is_remote: bool = False, is_error: bool = False) -> bytes:
    flags = (1 if is_extended else 0) | (2 if is_remote else 0) | (4 if is_error else 0)
    return struct.pack("<IBB", arbitration_id, flags, len(data)) + bytes(data)


def parse_can_record(data: bytes) -> tuple[int, bytes, bool]:
    arbitration_id, flags, n = struct.unpack_from("<IBB", data)
    return arbitration_id, bytes(data[6:6 + n]), bool(flags & 1)


@dataclass(slots=True)
class RecorderStats:
    files: int = 0
    messages: int = 0
    bytes_written: int = 0
    dropped: int = 0


class Recorder:
    """Thread-safe front; one background thread writes. Call :meth:`close` to finish the file."""

    def __init__(self, directory: Path, max_file_bytes: int, flush_interval_s: float = 1.0,
                 metadata: dict[str, str] | None = None, prefix: str = "truck/nav",
                 queue_size: int = 100_000,
                 opener: Callable[[Path], BinaryIO] | None = None,
                 write_period_s: float = 0.1) -> None:
        self.directory = Path(directory)
        self.max_file_bytes = max_file_bytes
        self.flush_interval_s = flush_interval_s
        self.metadata = dict(metadata or {})
        self.prefix = prefix.rstrip("/")
        self.stats = RecorderStats()
        self.error: str | None = None
        self.paths: list[Path] = []
        self._opener = opener or (lambda p: p.open("wb"))
        self.write_period_s = min(write_period_s, flush_interval_s)
        # deque append/popleft are atomic: producers never wait for the writer.
        self._queue: deque[tuple[str, int, bytes]] = deque()
        self._queue_size = queue_size
        self._closing = threading.Event()
        # One UTC offset per recording: log_time stays monotonic, and readable as wall time.
        self._utc_offset_ns = time.time_ns() - time.monotonic_ns()
        self._stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    # ---- producers (any thread) ------------------------------------------------------------
    def _put(self, topic: str, t_ns: int, data: bytes) -> None:
        if self.error is not None:
            return
        if len(self._queue) >= self._queue_size:
            self.stats.dropped += 1
        else:
            self._queue.append((topic, t_ns, data))

    def raw(self, device: str, t_ns: int, data: bytes) -> None:
        self._put(f"/raw/{device}", t_ns, bytes(data))

    def can(self, t_ns: int, arbitration_id: int, data: bytes, is_extended: bool = False) -> None:
        self._put("/raw/can", t_ns, can_record(arbitration_id, data, is_extended))

    def samples(self, t_ns: int, data: bytes) -> None:
        self._put("/samples", t_ns, data)

    def event(self, name: str, t_ns: int, payload: bytes) -> None:
        self._put(f"/{name}", t_ns, payload)

    def pose(self, t_ns: int, payload: bytes) -> None:
        self._put(f"{self.prefix}/pose", t_ns, payload)

    def status(self, t_ns: int, payload: bytes) -> None:
        self._put(f"{self.prefix}/status", t_ns, payload)

    @property
    def active(self) -> bool:
        return self.error is None and self._thread.is_alive()

    def close(self, timeout: float = 5.0) -> None:
        """Write what is queued, finish the file (summary and footer) and stop the thread."""
        self._closing.set()
        self._thread.join(timeout)
        if self._thread.is_alive():
            log.warning("recorder did not finish within %.1f s; the last records are lost",
                        timeout)

    # ---- writer thread ---------------------------------------------------------------------
    def _run(self) -> None:
        name_this_thread("recorder")
        log.debug("recorder: thread %d", threading.get_native_id())
        writer: _File | None = None
        last_flush = time.monotonic()
        items = self._queue
        try:
            while True:
                closing = self._closing.wait(self.write_period_s)
                while items:
                    topic, t_ns, data = items.popleft()
                    if writer is None:
                        writer = self._open(len(self.paths))
                    writer.add(topic, t_ns, t_ns + self._utc_offset_ns, data)
                    self.stats.messages += 1
                    if writer.size() >= self.max_file_bytes:
                        self.stats.bytes_written += writer.finish()
                        writer = None
                if closing:
                    break
                now = time.monotonic()
                if writer is not None and now - last_flush >= self.flush_interval_s:
                    writer.flush()
                    last_flush = now
            if writer is not None:
                self.stats.bytes_written += writer.finish()
                writer = None
        except OSError as exc:
            what = "disk full" if exc.errno == errno.ENOSPC else f"write failed ({exc.strerror})"
            self._stopped(f"recording stopped: {what}", writer)
            log.error("%s: %s", self.error, exc)
        except Exception as exc:  # any writer failure must stop recording, not navigation
            self._stopped(f"recording stopped: {type(exc).__name__}: {exc}", writer)
            log.exception("%s", self.error)

    def _stopped(self, error: str, writer: _File | None) -> None:
        self.error = error  # producers drop their records from now on
        if writer is not None:
            writer.abandon()
        self._queue.clear()

    def _open(self, index: int) -> _File:
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / f"aided-ins-{self._stamp}-{index:03d}.mcap"
        meta = {**self.metadata, "utc_offset_ns": str(self._utc_offset_ns),
                "file_index": str(index)}
        # Chunks well below the rotation size, so files end close to it.
        chunk = max(4096, min(256 * 1024, self.max_file_bytes // 8))
        file = _File(self._opener(path), meta, self.prefix, chunk)
        self.paths.append(path)  # listed once it exists, for readers in other threads
        self.stats.files += 1
        log.info("recording to %s", path)
        return file


class _File:
    """One open MCAP file with channels registered on first use."""

    def __init__(self, stream: BinaryIO, metadata: dict[str, str], prefix: str,
                 chunk_size: int) -> None:
        self._stream = stream
        self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="aided-ins")
        self._writer.add_metadata("aided-ins", metadata)
        self._prefix = prefix
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._json_schema = self._writer.register_schema(
            "aided-ins/pose", "jsonschema", json.dumps(_POSE_SCHEMA).encode())
        self._object_schema = self._writer.register_schema(
            "aided-ins/object", "jsonschema", json.dumps(_OBJECT_SCHEMA).encode())

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            if topic.startswith("/raw/can"):
                cid = self._writer.register_channel(topic, CAN_ENCODING, 0)
            elif topic.startswith("/raw/"):
                cid = self._writer.register_channel(topic, RAW_ENCODING, 0)
            elif topic == "/samples":
                cid = self._writer.register_channel(topic, SAMPLES_ENCODING, 0)
            elif topic == f"{self._prefix}/pose":
                cid = self._writer.register_channel(topic, "json", self._json_schema)
            else:
                cid = self._writer.register_channel(topic, "json", self._object_schema)
            self._channels[topic] = cid
            self._seq[topic] = 0
        return cid

    def add(self, topic: str, t_mono_ns: int, t_utc_ns: int, data: bytes) -> None:
        cid = self._channel(topic)
        self._seq[topic] += 1
        self._writer.add_message(cid, log_time=t_utc_ns, data=data, publish_time=t_mono_ns,
                                 sequence=self._seq[topic])

    def size(self) -> int:
        return self._stream.tell()

    def flush(self) -> None:
        self._writer.flush()

    def finish(self) -> int:
        """Write the summary and footer, close; returns the file size."""
        self._writer.finish()
        size = self._stream.tell()
        self._stream.close()
        return size

    def abandon(self) -> None:
        with contextlib.suppress(OSError):
            self._stream.close()
