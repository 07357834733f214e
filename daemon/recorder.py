"""Recording to MCAP: raw device bytes, CAN frames, the fused samples, the published poses.

One writer thread owns the file; the other threads only append records to a bounded queue, so
a slow card or a full disk never holds up navigation. The writer wakes every ``write_period_s``
(0.1 s) and writes what has queued: one wake-up per period instead of one per record (hundreds
a second, each costing more CPU than the record). What only the recording wants is encoded
there too, in the batch: the samples' JSON, and the ROS 2 and Foxglove forms of the poses
(:meth:`Recorder.later`), so the fusion thread publishes sooner and spends less. Files go to
the configured directory as ``aided-ins-<UTC start>-<n>.mcap`` and are rotated at the
configured size. The writer flushes (completes the current chunk and writes it) at least
every ``flush_interval_s``, so a crash loses at most that much. Any OSError (ENOSPC above
all) stops recording, says why in :attr:`Recorder.error`, and drops further records;
navigation carries on.

Channels, their encodings and schemas: :mod:`daemon.channels` (the same table the live Foxglove
view uses).

Times: ``publish_time`` is the host monotonic ns at which a record was received or published
(what the service saw); ``log_time`` (Foxglove's timeline) is UTC ns on the device clock: a
sample at its own measurement time, a pose at its stamp, anything else at its receive time
mapped onto that clock. On a truck the device clock is the host's; on the bench (time scale X)
device time runs X times faster than the host's, so the timeline of a bench run is the drive
it simulated, not the wall time it took. The metadata record ``aided-ins`` holds the
configuration text, the version, ``time_scale`` and ``utc_offset_ns`` (log time = device ns +
that offset).
"""

from __future__ import annotations

import contextlib
import errno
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

from daemon.channels import spec_for
from daemon.sample_codec import SAMPLE_TOPICS, Sample, sample_json
from daemon.thread_names import name_this_thread
from fusion.measurements import ImuSample, WheelSample, YawGyroSample

log = logging.getLogger(__name__)

# What the raw channels hold, in the channel's own metadata (no schema can say it).
_RAW_FORMAT = {
    "aided-ins.raw": "the bytes one serial read returned; publish_time: host monotonic ns at "
                     "receipt",
    "aided-ins.can": "<I arbitration id, <B flags (1 extended, 2 remote, 4 error), <B length, "
                     "the data; publish_time: host monotonic ns at receipt",
}

# The (topic, bytes) of messages the writer encodes when it writes them (:meth:`Recorder.later`).
Encoder = Callable[[], list[tuple[str, bytes]]]
# A queued record: its bytes, a sample the writer encodes, or an encoder.
Payload = bytes | Sample | Encoder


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
    messages: int = 0  # written
    bytes_written: int = 0
    # Records not written: the queue was full, or the writer could not encode one. A pose's
    # :meth:`Recorder.later` item is one record of several messages.
    dropped: int = 0


class Recorder:
    """Thread-safe front; one background thread writes. Call :meth:`close` to finish the file."""

    def __init__(self, directory: Path, max_file_bytes: int, flush_interval_s: float = 1.0,
                 metadata: dict[str, str] | None = None, prefix: str = "truck/nav",
                 queue_size: int = 100_000,
                 opener: Callable[[Path], BinaryIO] | None = None,
                 write_period_s: float = 0.1, time_scale: float = 1.0,
                 utc_offset_ns: int | None = None) -> None:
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
        self._queue: deque[tuple[str, int, int, Payload]] = deque()
        self._queue_size = queue_size
        self._closing = threading.Event()
        self._encode_failures = 0
        self._next_encode_report = 10
        # One offset per recording: log_time stays monotonic, and readable as UTC; host times
        # are mapped onto the device clock (time_scale: the bench's, 1 on a truck). The service
        # gives its own (UTC minus device ns), so poses and records share one clock.
        self.time_scale = time_scale
        self._utc_offset_ns = (utc_offset_ns if utc_offset_ns is not None
                               else time.time_ns() - round(time.monotonic_ns() * time_scale))
        self._stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    # ---- producers (any thread) ------------------------------------------------------------
    def _put(self, topic: str, t_ns: int, data: Payload, log_ns: int | None = None) -> None:
        """``t_ns``: host monotonic ns (publish_time); ``log_ns``: UTC ns on the device clock,
        default ``t_ns`` mapped onto it."""
        if self.error is not None:
            return
        if len(self._queue) >= self._queue_size:
            self.stats.dropped += 1
        else:
            if log_ns is None:
                log_ns = self.log_time_ns(t_ns)
            self._queue.append((topic, t_ns, log_ns, data))

    def log_time_ns(self, host_ns: int) -> int:
        """A host monotonic time as this recording's log time (UTC ns, device clock)."""
        return round(host_ns * self.time_scale) + self._utc_offset_ns

    def device_log_time_ns(self, device_t_s: float) -> int:
        """A device time (a sample's ``t``, s) as this recording's log time."""
        return round(device_t_s * 1e9) + self._utc_offset_ns

    def raw(self, device: str, t_ns: int, data: bytes) -> None:
        self._put(f"/raw/{device}", t_ns, bytes(data))

    def can(self, t_ns: int, arbitration_id: int, data: bytes, is_extended: bool = False) -> None:
        self._put("/raw/can", t_ns, can_record(arbitration_id, data, is_extended))

    def sample(self, t_ns: int, s: Sample, encoded: tuple[str, bytes] | None = None) -> None:
        """One fusion input, logged at its own measurement time: encoded by the writer
        thread, or ``encoded`` (its :func:`daemon.sample_codec.sample_json`), when the caller
        has it already. Samples are frozen, so the writer sees the one given."""
        log_ns = self.device_log_time_ns(s.t)
        if encoded is None:
            self._put(SAMPLE_TOPICS[type(s)], t_ns, s, log_ns)
        else:
            self._put(encoded[0], t_ns, encoded[1], log_ns)

    def later(self, t_ns: int, log_ns: int, encode: Encoder) -> None:
        """Messages the writer thread encodes when it writes them: ``encode()`` gives their
        (topic, bytes), each logged at ``t_ns`` / ``log_ns``. It must read only what no other
        thread changes. One that raises loses its messages, counted in ``stats.dropped`` and
        logged (the first with its traceback); recording goes on."""
        self._put("", t_ns, encode, log_ns)

    def event(self, name: str, t_ns: int, payload: bytes) -> None:
        self._put(f"/{name}", t_ns, payload)

    def pose(self, t_ns: int, payload: bytes, log_ns: int | None = None) -> None:
        self._put(f"{self.prefix}/pose", t_ns, payload, log_ns)

    def message(self, topic: str, t_ns: int, payload: bytes, log_ns: int | None = None) -> None:
        """Any other channel of :mod:`daemon.channels` (``/pose``, ``/odom``, ``/tf``, ...)."""
        self._put(topic, t_ns, payload, log_ns)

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
                    topic, t_ns, log_ns, data = items.popleft()
                    if writer is None:
                        writer = self._open(len(self.paths))
                    if isinstance(data, bytes):
                        messages = [(topic, data)]
                    else:
                        messages = self._encode(topic, data)
                    for message_topic, message_data in messages:
                        writer.add(message_topic, t_ns, log_ns, message_data)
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

    def _encode(self, topic: str, data: Payload) -> list[tuple[str, bytes]]:
        """The messages of a record the writer encodes; none, counted and logged, when its
        encoding fails (one pose's forms, not the recording)."""
        try:
            if isinstance(data, ImuSample | YawGyroSample | WheelSample):
                return [(topic, sample_json(data)[1])]
            if callable(data):
                return data()
            raise TypeError(f"{topic!r}: cannot record a {type(data).__name__}")
        except Exception:
            self.stats.dropped += 1
            n = self._encode_failures = self._encode_failures + 1
            if n == 1:
                log.exception("recording: a record could not be encoded and is dropped")
            elif n >= self._next_encode_report:  # 10, 100, 1000...: not 50 lines a second
                self._next_encode_report *= 10
                log.warning("recording: %d records could not be encoded and are dropped", n)
            return []

    def _stopped(self, error: str, writer: _File | None) -> None:
        self.error = error  # producers drop their records from now on
        if writer is not None:
            writer.abandon()
        self._queue.clear()

    def _open(self, index: int) -> _File:
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / f"aided-ins-{self._stamp}-{index:03d}.mcap"
        meta = {**self.metadata, "utc_offset_ns": str(self._utc_offset_ns),
                "log_time": "UTC ns on the device clock: device ns + utc_offset_ns",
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
        self._schemas: dict[tuple[str, str], int] = {}

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            spec = spec_for(topic, self._prefix)
            schema_id = 0
            if spec.schema_encoding:
                key = (spec.schema_name, spec.schema_encoding)
                schema_id = self._schemas.get(key, 0)
                if not schema_id:
                    schema_id = self._writer.register_schema(spec.schema_name,
                                                             spec.schema_encoding,
                                                             spec.schema_data)
                    self._schemas[key] = schema_id
            meta = ({"format": _RAW_FORMAT[spec.message_encoding]}
                    if spec.message_encoding in _RAW_FORMAT else {})
            cid = self._writer.register_channel(topic, spec.message_encoding, schema_id, meta)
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
