"""Aiding by the single-axis gyro (the KVH): its integrated heading (paper eqs. 27-28).

The KVH measures the rate about the vehicle's z axis; integrated (eq. 27, ``γ̇ = Γ̇``, here with
the Earth and transport rates taken out and the body's roll and pitch taken into account) it is
a heading reference whose error grows only with the KVH's bias and noise. The observation is the
INS yaw minus that heading (eq. 28). In the extended mode the KVH's bias and the integrated
heading's error are states, so the heading reference is not treated as white.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

import numpy as np

from fusion.ekf import A0, EK, FilterParams
from fusion.strapdown import Strapdown

FloatArray = np.ndarray


class KvhHeading:
    """The heading integrated from the KVH, its bias estimate, and the window's rate sum."""

    yaw_rad: float
    t: float
    rate: float
    seen: bool
    bias_rad_s: float
    rate_sum: float
    samples: float

    def __init__(self) -> None:
        self.yaw_rad = self.t = self.rate = self.bias_rad_s = 0.0
        self.seen = False
        self.rate_sum = self.samples = 0.0

    def start(self, yaw_rad: float, t: float) -> None:
        self.yaw_rad = yaw_rad
        self.t = t
        self.seen = False

    def add(self, t: float, rate: float, nav: Strapdown, wy: float) -> None:
        """One KVH sample (the mean rate since the previous one, rate or incremental mode);
        ``wy``: the corrected y gyro rate of the last filter step."""
        roll, pitch, _ = nav.euler()
        c = nav.dcm()
        win = nav.nav_rate()
        # Body rates relative to NED: remove C_bⁿᵀ ω_in; then the ZYX yaw rate (eq. 27).
        ry = wy - (c[1] * win[0] + c[4] * win[1] + c[7] * win[2])
        rz = rate - self.bias_rad_s - (c[2] * win[0] + c[5] * win[1] + c[8] * win[2])
        yaw_rate = (math.sin(roll) * ry + math.cos(roll) * rz) / math.cos(pitch)
        self.yaw_rad += yaw_rate * (t - self.t)
        self.seen = True
        self.t = t
        self.rate = yaw_rate
        self.rate_sum += rate - self.bias_rad_s
        self.samples += 1.0

    def reset_window(self) -> None:
        self.rate_sum = self.samples = 0.0

    def fresh(self, t: float, stale_s: float) -> bool:
        return self.seen and t - self.t <= stale_s

    def measurement(self, nav: Strapdown, t: float, fp: FilterParams, states: int
                    ) -> tuple[float, FloatArray, float]:
        """(z, H row, R) at the INS state's time ``t``: INS yaw minus the KVH heading carried
        to ``t`` (eq. 28), H on the heading error (-φ_D, and the tilt's share of it)."""
        _roll, pitch, yaw = nav.euler()
        yaw_k = self.yaw_rad + self.rate * (t - self.t)
        z = math.remainder(yaw - yaw_k, 2.0 * math.pi)
        h = np.zeros((1, states))
        if fp.extended:
            tp = math.tan(pitch)
            h[0, A0] = -tp * math.cos(yaw)
            h[0, A0 + 1] = -tp * math.sin(yaw)
            h[0, A0 + 2] = -1.0
            h[0, EK] = -1.0
            return z, h, fp.kvh_yaw_std ** 2
        h[0, A0 + 2] = -1.0
        return z, h, fp.yaw_std ** 2
