"""Serial ports by path or pyserial URL, read with one system call where the port allows it.

``open_port`` goes through ``serial.serial_for_url``, so besides a device path any pyserial
URL works: ``loop://`` (bytes written come back), ``spy://PORT?file=trace.txt`` (a hex trace of
a real port), ``socket://host:port`` (a serial server), ``rfc2217://``. ``PortReader.read``
returns what arrived within a time-out: on a plain port one ``poll`` and one ``read`` on the
descriptor (pyserial's own ``read()`` costs two selects, two reads and two ioctls per frame);
URL handlers are read through pyserial (``spy://`` must see the bytes to trace them).
"""

from __future__ import annotations

import contextlib
import os
import select

import serial

from drivers.reader import LinkLost

_READ_MAX = 65536


def open_port(url: str, baudrate: int, *, exclusive: bool = True) -> serial.SerialBase:
    """Open ``url`` (a path or a pyserial URL) non-blocking, its input queue flushed (bytes
    queued while nobody listened are stale). Raises what pyserial raises."""
    port = serial.serial_for_url(url, baudrate, timeout=0, exclusive=exclusive)
    try:
        port.reset_input_buffer()
    except BaseException:  # vanished between open and flush: release the exclusive lock
        with contextlib.suppress(Exception):
            port.close()
        raise
    return port


class PortReader:
    """Reads an open pyserial port; ``read`` raises ``LinkLost`` when the port is gone."""

    def __init__(self, port: serial.SerialBase) -> None:
        self.port = port
        # only pyserial's own port class is read past pyserial: a subclass (spy://) or another
        # handler may do something with the bytes, or have no descriptor at all
        fd = port.fd if type(port) is serial.Serial else None
        self.fd: int = -1 if fd is None else fd
        self._poll: select.poll | None = None
        if self.fd >= 0:
            self._poll = select.poll()
            self._poll.register(self.fd, select.POLLIN)
        self._timeout: float | None = None

    def read(self, timeout: float) -> bytes:
        """Bytes received within about ``timeout`` s (>= 0; b"" on time-out)."""
        try:
            if self._poll is not None:
                if not self._poll.poll(timeout * 1e3):
                    return b""
                data = os.read(self.fd, _READ_MAX)
                if not data:  # readable but empty: the other end is gone
                    raise LinkLost(f"{self.port.port}: readable but returned no data")
                return data
            return self._read_pyserial(timeout)
        except BlockingIOError:  # a spurious wake-up
            return b""
        except (OSError, serial.SerialException) as exc:
            raise LinkLost(f"{self.port.port}: {exc}") from exc

    def _read_pyserial(self, timeout: float) -> bytes:
        port = self.port
        if timeout != self._timeout:  # setting it reconfigures some ports: only on a change
            port.timeout = self._timeout = timeout
        data = port.read(1)  # waits up to the time-out for the first byte
        if data:
            waiting: int = getattr(port, "in_waiting", 0)  # in every handler, not in the stubs
            if waiting:
                data += port.read(min(waiting, _READ_MAX))
        return bytes(data)

    def write(self, data: bytes) -> None:
        """Write all of ``data``; ``LinkLost`` when the port is gone."""
        try:
            self.port.write(data)
        except (OSError, serial.SerialException) as exc:
            raise LinkLost(f"{self.port.port}: {exc}") from exc
