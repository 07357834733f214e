"""The two yaw gyros watched against each other (DESIGN.md 4.4a).

The KVH and the IMU's z gyro measure the same rotation. A bias step in either (beyond its
datasheet stability) shows in no single innovation: the filter's bias states absorb it, and the
heading then follows whichever gyro is wrong while its sigma stays small. Over a sliding
window both rates, less the bias estimates at a reference moment (the start, the last time the
truck stood still, the last detection), must integrate to the same angle within the white
noise over the window and the bias uncertainty at the reference, grown by the datasheet drift
since. A difference beyond five sigma is a step of ``difference / window`` in one of them: the
filter cannot tell which, so it makes its heading and both biases that much less certain.

The KVH's stamps are off by up to a few ``time_std_s`` (it has no counter): a sample then
pairs with the IMU's rate a little earlier or later, and over the window the two integrals
differ by up to the yaw rate's total variation over it times that offset (a turn makes that
far larger than the noise). The threshold allows for it, the variation taken over 0.1 s means
so that the gyro's noise does not add up in it.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math
from collections import deque

from fusion.ekf import FilterParams
from fusion.rate_blocks import RateBlocks


class YawGyroMonitor:
    def __init__(self, fp: FilterParams, time_std_s: float, window_s: float = 10.0) -> None:
        self.fp = fp
        self.window_s = window_s
        self.time_std_s = time_std_s
        # (t, rate difference × dt, the yaw rate's total variation up to t)
        self._samples: deque[tuple[float, float, float]] = deque()
        self._variation = 0.0  # Σ |change| of the IMU's 0.1 s mean z rates
        self._blocks = RateBlocks()
        self._sum = 0.0
        self._last_t = math.nan
        self._ref_bg = 0.0
        self._ref_bk = 0.0
        self._ref_var = 0.0
        self._ref_t = 0.0

    def reference(self, t: float, gyro_bias_z: float, kvh_bias: float, var: float) -> None:
        """Bias estimates to measure against from ``t`` on (``var``: their combined variance)."""
        self._ref_bg, self._ref_bk, self._ref_var, self._ref_t = (gyro_bias_z, kvh_bias, var, t)
        self._samples.clear()
        self._sum = 0.0
        self._last_t = math.nan

    def shift_reference(self, kvh_step: float, var: float) -> None:
        """Take a detected step as part of the reference (so it is not detected again)."""
        self._ref_bk += kvh_step
        self._ref_var += var

    def add(self, t: float, kvh_rate: float, imu_rate_z: float) -> None:
        """One KVH sample and the IMU's raw z rate over the same interval."""
        if not math.isnan(self._last_t):
            dt = t - self._last_t
            d = ((kvh_rate - self._ref_bk) - (imu_rate_z - self._ref_bg)) * dt
            self._variation += abs(self._blocks.add(imu_rate_z, dt))
            self._samples.append((t, d, self._variation))
            self._sum += d
            while self._samples and self._samples[0][0] <= t - self.window_s:
                self._sum -= self._samples.popleft()[1]
        self._last_t = t

    def check(self, t: float) -> float | None:
        """The rate step (rad/s) the window shows, or None while they agree."""
        if not self._samples or t - self._samples[0][0] < 0.9 * self.window_s:
            return None
        fp = self.fp
        w = t - self._samples[0][0]
        since = t - self._ref_t
        # How far the true biases may have wandered since: the IMU's Gauss-Markov drift (at
        # most twice its variance), the KVH's random walk.
        drift = (2.0 * fp.gyro_drift ** 2 * min(since / fp.gyro_drift_tau_s, 1.0)
                 + fp.kvh_bias ** 2 * since / fp.kvh_bias_time_s)
        # The datasheets' white noise (vibration is zero-mean and the window averages it).
        sigma = math.sqrt((fp.kvh_arw ** 2 + fp.gyro_arw ** 2) * w
                          + (self._ref_var + drift) * w * w)
        # A stamp error of three sigma, over the yaw rate's variation in the window.
        timing = (self._samples[-1][2] - self._samples[0][2]) * 3.0 * self.time_std_s
        if abs(self._sum) <= 5.0 * sigma + timing:
            return None
        return self._sum / w
