"""The delayed horizon (DESIGN.md 4.4): the order in which the filter sees the samples.

The filter runs a fixed delay behind the newest IMU sample: raw sample ``j`` is stepped once
the denoiser has made it final (``delay`` samples later; MCRA's N - 1, none without MCRA) and
the raw stream is ``reorder_window_s`` past it, so every aiding sample up to ``t_j`` has
arrived, whatever thread it came from. Aiding samples wait in their own queues and are handed
out in time order (wheels before the KVH at equal times) up to each filter time.

An IMU outage breaks the denoiser's frames: a frame that spans it joins two stretches of
signal as if they were one, and what MCRA removes there is no noise. The samples whose frames
touch an outage (``delay`` either side of it) reach the filter raw.

Rules, each counted in :class:`fusion.counters.Counters`: an invalid or non-finite aiding sample
is dropped (``*_invalid``); one not newer than the previous of its kind is dropped
(``*_backwards``); one not newer than the filter is too late to be fused (``*_late``).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Protocol, cast

import numpy as np
from numpy.typing import NDArray

from fusion.counters import Counters
from fusion.floats import finite

FloatArray = NDArray[np.float64]

WHEELS = 1
YAW_GYRO = 2


class Denoiser(Protocol):
    """What the horizon needs from MCRA: final samples in order and a latency bound."""

    @property
    def latency_samples(self) -> int: ...

    def push_sample(self, values: list[float]) -> FloatArray: ...


class BlockDenoiser(Denoiser, Protocol):
    """A denoiser whose output can only change once a block of ``hop`` samples is complete
    (MCRA: a hop of its frames). The horizon keeps the samples and pushes them a block at a
    time (``push``: (n, 3) samples in, those that became final out): the same output at the
    same sample, for one call a block instead of one a sample."""

    @property
    def hop(self) -> int: ...

    @property
    def pushed(self) -> int: ...

    def push(self, x: FloatArray) -> FloatArray: ...


class PassThrough:
    """The denoiser with MCRA off: every sample is final at once."""

    latency_samples = 0

    def push_sample(self, values: list[float]) -> FloatArray:
        return np.asarray(values, dtype=np.float64).reshape(1, 3)


class DelayedHorizon:
    """Raw IMU samples waiting for the filter, their denoised accelerations, aiding queues."""

    def __init__(self, denoiser: Denoiser, reorder_window_s: float, counters: Counters) -> None:
        self.denoiser = denoiser
        self.delay = int(denoiser.latency_samples)
        hop: int = getattr(denoiser, "hop", 1)  # 1: not a BlockDenoiser
        blocks = cast(BlockDenoiser, denoiser)
        self._push_block: Callable[[FloatArray], FloatArray] | None = (
            blocks.push if hop > 1 else None)
        self._hop = hop
        # The samples of the block being filled (flat) and how many it still needs; the first
        # block completes the denoiser's own (a fresh one has none).
        self._block: list[float] = []
        self._block_left = hop - blocks.pushed % hop if hop > 1 else 1
        self.window_s = reorder_window_s
        self.counters = counters
        # Raw samples waiting for the filter: (k, t, ax, ay, az, gx, gy, gz); denoised
        # accelerations.
        self._raw: deque[tuple[int, float, float, float, float, float, float, float]] = deque()
        self._den: deque[tuple[float, float, float]] = deque()
        self._den_next = 0  # raw index of the next denoised sample to arrive
        self._wheel_q: deque[tuple[float, float, float]] = deque()
        self._yaw_q: deque[tuple[float, float]] = deque()
        self._wheel_last_t = -math.inf
        self._yaw_last_t = -math.inf
        # The filter's time: aiding samples up to it can no longer be fused.
        self.filter_t = -math.inf
        # Raw indices around the last outage whose denoised samples are not used.
        self._raw_from = -1
        self._raw_until = -1
        self._last_k_t = (-1, -math.inf)

    # ---- IMU --------------------------------------------------------------------------------
    def _denoise(self, ax: float, ay: float, az: float) -> FloatArray | None:
        """One sample into the denoiser; the samples that became final (None: none did)."""
        push = self._push_block
        if push is None:
            return self.denoiser.push_sample([ax, ay, az])
        block = self._block
        block.append(ax)
        block.append(ay)
        block.append(az)
        self._block_left -= 1
        if self._block_left:
            return None
        out = push(np.array(block, dtype=np.float64).reshape(-1, 3))  # no dtype discovery
        block.clear()
        self._block_left = self._hop
        return out

    def warm(self, ax: float, ay: float, az: float) -> None:
        """A sample before navigation starts: it only fills the denoiser's frames."""
        out = self._denoise(ax, ay, az)
        if out is not None:
            self._den_next += out.shape[0]

    def add_imu(self, k: int, t: float, ax: float, ay: float, az: float, gx: float, gy: float,
                gz: float, first_k: int, max_gap_s: float) -> None:
        """Raw sample ``k``; denoised samples from ``first_k`` on are kept for the filter."""
        last_k, last_t = self._last_k_t
        if self.delay and last_k >= 0 and t - last_t > max_gap_s:
            self._raw_from, self._raw_until = k - self.delay, k + self.delay
        self._last_k_t = (k, t)
        self._raw.append((k, t, ax, ay, az, gx, gy, gz))
        out = self._denoise(ax, ay, az)
        if out is not None and out.shape[0]:
            for a in out.tolist():
                if self._den_next > first_k:
                    self._den.append((a[0], a[1], a[2]))
                self._den_next += 1

    def ready(self, k: int, t: float) -> bool:
        """Whether the oldest waiting sample may be stepped, the raw stream being at (k, t)."""
        raw = self._raw
        return (bool(raw) and bool(self._den) and raw[0][0] <= k - self.delay
                and t - raw[0][1] >= self.window_s)

    def pop(self) -> tuple[int, float, float, float, float, float, float, float]:
        """The next filter step's sample: k, t, denoised specific force, raw rates."""
        rk, rt, ax, ay, az, gx, gy, gz = self._raw.popleft()
        fx, fy, fz = self._den.popleft()
        if self._raw_from <= rk < self._raw_until:
            return rk, rt, ax, ay, az, gx, gy, gz
        return rk, rt, fx, fy, fz, gx, gy, gz

    def lookahead(self, span_s: float) -> tuple[list[float], int, list[tuple[float, float]]]:
        """What waits beyond the filter over the next ``span_s``: the raw IMU samples' mean
        (t first, ax, ay, az, gx, gy, gz; empty if none), how many they are, and the wheel
        samples (t, mean rate of both wheels). After an outage this levels the attitude again
        (``NavFilter.bridge``)."""
        sums = [0.0] * 7
        n = 0
        t_end = -math.inf
        for _rk, rt, ax, ay, az, gx, gy, gz in self._raw:
            if n == 0:
                t_end = rt + span_s
            elif rt > t_end:
                break
            for i, v in enumerate((rt, ax, ay, az, gx, gy, gz)):
                sums[i] += v
            n += 1
        wheels = [(t, 0.5 * (left + right)) for t, left, right in self._wheel_q if t <= t_end]
        return ([v / n for v in sums] if n else []), n, wheels

    # ---- aiding -----------------------------------------------------------------------------
    def accept_yaw(self, t: float, rate: float, valid: bool) -> bool:
        """Count a KVH sample; False if invalid or not newer than the previous one."""
        c = self.counters
        c.yaw += 1
        if not (valid and finite(t) and finite(rate)):
            c.yaw_invalid += 1
            return False
        if t <= self._yaw_last_t:
            c.yaw_backwards += 1
            return False
        self._yaw_last_t = t
        return True

    def accept_wheels(self, t: float, left: float, right: float, valid: bool) -> bool:
        """Count a wheel sample; False if invalid or not newer than the previous one."""
        c = self.counters
        c.wheels += 1
        if not (valid and finite(t) and finite(left) and finite(right)):
            c.wheels_invalid += 1
            return False
        if t <= self._wheel_last_t:
            c.wheels_backwards += 1
            return False
        self._wheel_last_t = t
        return True

    def queue_yaw(self, t: float, rate: float) -> None:
        if t <= self.filter_t:
            self.counters.yaw_late += 1
            return
        self._yaw_q.append((t, rate))

    def queue_wheels(self, t: float, left: float, right: float) -> None:
        if t <= self.filter_t:
            self.counters.wheels_late += 1
            return
        self._wheel_q.append((t, left, right))

    def start(self, t: float) -> None:
        """The filter starts at ``t``: aiding samples up to it cannot be fused any more."""
        self.filter_t = t
        while self._wheel_q and self._wheel_q[0][0] <= t:
            self._wheel_q.popleft()
            self.counters.wheels_late += 1
        while self._yaw_q and self._yaw_q[0][0] <= t:
            self._yaw_q.popleft()
            self.counters.yaw_late += 1

    def restart(self) -> None:
        """The filter is gone (it failed): what waited for it is dropped."""
        self._raw.clear()
        self._den.clear()
        self._wheel_q.clear()
        self._yaw_q.clear()
        self.filter_t = -math.inf

    def has_aiding(self, t: float) -> bool:
        wq, yq = self._wheel_q, self._yaw_q
        return (bool(wq) and wq[0][0] <= t) or (bool(yq) and yq[0][0] <= t)

    def pop_aiding(self, t: float) -> tuple[int, float, float, float]:
        """The next aiding sample up to ``t`` (call while :meth:`has_aiding`): its kind
        (WHEELS or YAW_GYRO), time and values (left, right; or rate, 0)."""
        wq, yq = self._wheel_q, self._yaw_q
        if wq and wq[0][0] <= t and (not yq or yq[0][0] > t or wq[0][0] <= yq[0][0]):
            wt, left, right = wq.popleft()
            return WHEELS, wt, left, right
        yt, rate = yq.popleft()
        return YAW_GYRO, yt, rate, 0.0
