"""Read an input text file with a size bound and strict decoding; errors name file and line.

Every file the daemon takes from a user (configuration, DBC, certificates, dataset CSVs and
``meta.toml``) goes through here, so ``/dev/zero`` or a multi-gigabyte file is refused before it
is read, and a byte that is not valid text is reported as ``path:line: ...`` instead of ending
in a ``UnicodeDecodeError`` traceback.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

KIB = 1024
MIB = 1024 * KIB


class TextFileError(ValueError):
    """The file cannot be used; the message starts with the path (and the line if known)."""


def _size_text(n: int) -> str:
    return f"{n // MIB} MiB" if n >= MIB else f"{n // KIB} KiB"


def require_regular(path: Path) -> None:
    """Fail unless ``path`` is a regular file (after symlinks), without opening it: opening a
    FIFO no one writes to blocks for ever."""
    try:
        st = os.stat(path)
    except FileNotFoundError as exc:
        raise TextFileError(f"{path}: no such file") from exc
    except OSError as exc:
        raise TextFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    if stat.S_ISDIR(st.st_mode):
        raise TextFileError(f"{path}: is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise TextFileError(f"{path}: not a regular file")


def read_bytes(path: Path, max_bytes: int, *, regular_only: bool = False) -> bytes:
    """At most ``max_bytes`` of ``path``; larger files (or devices that never end) fail.

    ``regular_only`` refuses devices, FIFOs and sockets outright (a dataset is a directory of
    files); otherwise they are read up to the bound (``check-config /dev/stdin`` works).
    """
    if regular_only:
        require_regular(path)
    try:
        with path.open("rb") as f:
            st = os.fstat(f.fileno())
            regular = stat.S_ISREG(st.st_mode)
            if stat.S_ISDIR(st.st_mode):
                raise TextFileError(f"{path}: is a directory, not a file")
            if regular_only and not regular:
                raise TextFileError(f"{path}: not a regular file")
            if regular and st.st_size > max_bytes:
                raise TextFileError(f"{path}: {st.st_size} bytes, larger than the "
                                    f"{_size_text(max_bytes)} allowed")
            data = f.read(max_bytes + 1)
    except FileNotFoundError as exc:
        raise TextFileError(f"{path}: no such file") from exc
    except IsADirectoryError as exc:
        raise TextFileError(f"{path}: is a directory, not a file") from exc
    except OSError as exc:
        raise TextFileError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    if len(data) > max_bytes:
        raise TextFileError(f"{path}: larger than the {_size_text(max_bytes)} allowed")
    return data


def decode(path: Path, data: bytes, encoding: str = "utf-8") -> str:
    """``data`` as text; a byte that does not decode is reported with its line and column."""
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        hint = ""
        if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
            hint = " (the file looks like UTF-16: save it as UTF-8)"
        raise TextFileError(f"{path}:{line}: byte 0x{data[exc.start]:02x} at column {column} "
                            f"is not {encoding.upper()} text{hint}") from None


def read_text(path: Path, max_bytes: int, *, encoding: str = "utf-8",
              regular_only: bool = False) -> str:
    """:func:`read_bytes` then :func:`decode`."""
    return decode(path, read_bytes(path, max_bytes, regular_only=regular_only), encoding)
