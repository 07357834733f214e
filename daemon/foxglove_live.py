"""The live Foxglove view: a Foxglove WebSocket server in the daemon (``[foxglove]``, off by
default), showing the channels of a recording as they happen (:mod:`daemon.channels`).

foxglove-sdk runs the server (its own threads, the Foxglove WebSocket protocol, each client's
subscriptions and back-pressure: a slow client loses its oldest messages, never the daemon's
time). The daemon hands it the bytes it has already encoded for the recording, so the live view
and the file show the same messages; a channel nobody watches costs one check per message.
Its context is the server's own, so nothing else in the process logs to it.
"""

from __future__ import annotations

import logging
from typing import Any

from daemon.channels import spec_for

log = logging.getLogger(__name__)


class FoxgloveLive:
    def __init__(self, host: str, port: int, prefix: str, name: str = "aided-ins") -> None:
        import foxglove

        self._foxglove = foxglove
        self._prefix = prefix.rstrip("/")
        self._context = foxglove.Context()
        self._server = foxglove.start_server(name=name, host=host, port=port,
                                             context=self._context)
        self._channels: dict[str, Any] = {}
        log.info("foxglove: live view on ws://%s:%d", host, self._server.port)

    @property
    def port(self) -> int:
        return int(self._server.port)

    def log(self, topic: str, log_ns: int, data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            spec = spec_for(topic, self._prefix)
            fg = self._foxglove
            schema = (fg.Schema(name=spec.schema_name, encoding=spec.schema_encoding,
                                data=spec.schema_data) if spec.schema_encoding else None)
            channel = fg.Channel(topic, schema=schema, message_encoding=spec.message_encoding,
                                 context=self._context)
            self._channels[topic] = channel
        if channel.has_sinks():
            channel.log(data, log_time=log_ns)

    def close(self) -> None:
        self._server.stop()
