"""A pseudo-terminal in raw mode behind a stable symlink: the wire of a fake serial device.

The fake holds the master; the symlink at ``path`` points to the slave, which the transport
opens like any serial port. ``close()`` removes the link and the pty (a USB adapter unplugged:
the reader's next read fails with EIO); ``open()`` makes a new pty and points the same path at
it, atomically. The fake keeps its own slave descriptor open so the master never sees a hang-up
while no reader is attached; writes are non-blocking and bytes nobody reads are dropped once
the terminal's queue is full, as on a real line.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import select
import tty
from pathlib import Path

log = logging.getLogger(__name__)


class PtyLink:
    """``open()``/``close()`` the pty+symlink; ``write`` device bytes, ``read`` host bytes."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.master: int | None = None
        self._slave: int | None = None
        self.slave_name = ""
        self.dropped = 0

    @property
    def is_open(self) -> bool:
        return self.master is not None

    def open(self) -> None:
        if self.master is not None:
            return
        master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(master)
        os.set_blocking(master, False)
        self.master, self._slave = master, slave
        self.slave_name = os.ttyname(slave)
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(self.slave_name, tmp)
        os.replace(tmp, self.path)
        log.debug("pty %s -> %s", self.path, self.slave_name)

    def close(self) -> None:
        """Remove the link (if it is still ours) and the pty."""
        if self.master is None:
            return
        with contextlib.suppress(OSError):
            if os.readlink(self.path) == self.slave_name:
                self.path.unlink()
        for fd in (self.master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self._slave = None

    def write(self, data: bytes) -> int:
        """Write what fits; the rest is dropped (counted in ``dropped``). Returns bytes sent."""
        if self.master is None or not data:
            return 0
        sent = 0
        view = memoryview(data)
        while sent < len(data):
            try:
                sent += os.write(self.master, view[sent:])
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno in (errno.EIO, errno.EAGAIN):
                    break
                raise
        self.dropped += len(data) - sent
        return sent

    def read(self, timeout: float = 0.0) -> bytes:
        """Bytes the host wrote (commands), waiting at most ``timeout`` s."""
        if self.master is None:
            return b""
        try:
            ready, _, _ = select.select([self.master], [], [], timeout)
            if not ready:
                return b""
            return os.read(self.master, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:
                return b""
            raise

    def __enter__(self) -> PtyLink:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
