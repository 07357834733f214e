"""A rate's means over 0.1 s blocks and the change from one block to the next.

Two places need how much a yaw rate changed, free of its white noise (which adds up over
single samples): the KVH heading, for what a changing stamp error leaves in its integral
(:mod:`fusion.aid_heading`), and the yaw-gyro monitor, for the rate's total variation over its
window (:mod:`fusion.gyro_monitor`).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

BLOCK_S = 0.1  # the blocks' length (s)


class RateBlocks:
    """Accumulates (rate, interval) samples into blocks of at least ``BLOCK_S``."""

    def __init__(self) -> None:
        self._sum = self._dt = 0.0
        self._mean = math.nan

    def add(self, rate: float, dt: float) -> float:
        """One sample; the change of the block mean when it completes a block after the
        first one, else 0.0."""
        self._sum += rate * dt
        self._dt += dt
        if self._dt < BLOCK_S:
            return 0.0
        mean = self._sum / self._dt
        change = 0.0 if math.isnan(self._mean) else mean - self._mean
        self._mean = mean
        self._sum = self._dt = 0.0
        return change
