"""OS names for the daemon's threads, so ``top -H``, ``ps -L`` and ``/proc/PID/task/*/comm``
tell them apart (Python 3.11 names threads only inside Python)."""

from __future__ import annotations

import contextlib
import threading


def name_this_thread(name: str) -> None:
    """Best effort: the kernel keeps 15 characters; a failure only costs the name."""
    with contextlib.suppress(OSError), open(
            f"/proc/self/task/{threading.get_native_id()}/comm", "w") as f:
        f.write(name[:15])
