"""Aiding by the single-axis gyro (the KVH): its integrated heading (paper eqs. 27-28).

The KVH measures the rate about the vehicle's z axis; integrated (eq. 27, ``γ̇ = Γ̇``, here with
the Earth and transport rates taken out and the body's roll and pitch taken into account) it is
a heading reference whose error grows only with the KVH's bias and noise. The observation is the
INS yaw minus that heading (eq. 28). In the extended mode the KVH's bias and the integrated
heading's error are states, so the heading reference is not treated as white; the paper mode
has neither, so the reference's variance grows with the time since it was anchored (its angle
random walk and its datasheet bias), and that is its R.

A KVH sample that disagrees with the IMU's z gyro over the same interval by more than their
noise and biases allow is no measurement (a corrupted line that still parsed): it is rejected
before it reaches the integral (:meth:`KvhHeading.plausible`), whose interval the IMU's rate
then bridges.

The KVH has no time stamp of its own: the host stamps its lines at receipt and the counter
clock (``drivers/timing.py``) takes out what jitter it can, leaving an error of
``yaw_time_std_s``. Over that much time the truck's yaw rate changes in a turn by more than
both gyros' noise, so the plausibility test allows for the IMU's rate over the time the sample
may belong to, and the heading's R for the yaw rate times the stamp error. The integral
itself sums rate × stamp interval, so a stamp error that changes while the yaw rate changes
leaves an angle error behind (Σ δ Δω): each 0.1 s change of the yaw rate grows the integrated
heading's variance by (``time_std_s`` × the change)² (:meth:`take_timing_var`).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

import numpy as np

from fusion.ekf import A0, EK, FilterParams
from fusion.rate_blocks import RateBlocks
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
    anchor_t: float
    anchor_var: float
    extra_drift: float
    _tol_params: FilterParams | None
    _tol_fixed: float
    time_std_s: float
    _blocks: RateBlocks
    _timing_var: float

    def __init__(self) -> None:
        self.yaw_rad = self.t = self.rate = self.bias_rad_s = 0.0
        self.seen = False
        self.rate_sum = self.samples = 0.0
        self.anchor_t = 0.0
        self.anchor_var = 0.0
        # A bias step seen by the yaw-gyro monitor (rad/s): the reference drifts this fast.
        self.extra_drift = 0.0
        # plausible()'s tolerance without the per-sample terms, and the parameters it is for.
        self._tol_params = None
        self._tol_fixed = 0.0
        # The stamps' error (s) and what it left in the integral since the last take.
        self.time_std_s = 0.0
        self._blocks = RateBlocks()
        self._timing_var = 0.0

    def start(self, yaw_rad: float, t: float, var: float) -> None:
        """Anchor the integral at ``yaw_rad`` (known to ``var``) at ``t``."""
        self.yaw_rad = yaw_rad
        self.t = t
        self.seen = False
        self.anchor_t = t
        self.anchor_var = var

    def plausible(self, rate: float, imu_rate_z: float, imu_spread: float, fp: FilterParams
                  ) -> bool:
        """Whether a KVH rate can be the same rotation the IMU's z gyro measured over its
        interval (``imu_rate_z``, bias-corrected; ``imu_spread``: how much the IMU's rate
        changed over the time the sample may belong to, its stamp error included). The
        tolerance: six sigma of both gyros' white noise over one KVH
        interval, both biases at their datasheet figures, the rate change, and 1 % of the rate
        for their scale factors."""
        if fp is not self._tol_params:  # the fixed part, once per set of parameters
            dt = 1.0 / fp.kvh_rate_hz
            noise = math.sqrt(fp.gyro_arw ** 2 / dt + fp.kvh_arw ** 2 / dt)
            self._tol_fixed = 6.0 * noise + 3.0 * (fp.gyro_bias + fp.kvh_bias)
            self._tol_params = fp
        tol = self._tol_fixed + imu_spread + 0.01 * abs(imu_rate_z)
        return abs(rate - self.bias_rad_s - imu_rate_z) <= tol

    def add(self, t: float, rate: float, nav: Strapdown, wy: float, counted: bool = True
            ) -> None:
        """One KVH sample (the mean rate since the previous one, rate or incremental mode);
        ``wy``: the corrected y gyro rate of the last filter step. ``counted``: False for a
        stand-in (the IMU's rate over a rejected sample's interval), which carries the
        integral but is not the KVH's own reading for the standstill bias window."""
        roll, pitch = nav.roll_pitch()
        c = nav.dcm()
        win = nav.nav_rate()
        # Body rates relative to NED: remove C_bⁿᵀ ω_in; then the ZYX yaw rate (eq. 27).
        ry = wy - (c[1] * win[0] + c[4] * win[1] + c[7] * win[2])
        rz = rate - self.bias_rad_s - (c[2] * win[0] + c[5] * win[1] + c[8] * win[2])
        yaw_rate = (math.sin(roll) * ry + math.cos(roll) * rz) / math.cos(pitch)
        self._integrate(t, yaw_rate, rate, counted)

    def add_steady(self, t: float, rate: float, nav: Strapdown, roll: float, pitch: float
                   ) -> None:
        """One KVH sample with no IMU beside it (an outage): at ``roll`` and ``pitch``, the
        body's y rate unknown, taken as a steady turn's (ω_y = ψ̇ sin φ cos θ, no roll or
        pitch rate), so ψ̇ = ω_z / (cos φ cos θ). With ω_y taken for zero, ψ̇ comes out
        cos²φ short: 0.27 % at 3° of bank, 0.25° over a 90° bend."""
        c = nav.dcm()
        win = nav.nav_rate()
        rz = rate - self.bias_rad_s - (c[2] * win[0] + c[5] * win[1] + c[8] * win[2])
        self._integrate(t, rz / (math.cos(roll) * math.cos(pitch)), rate, True)

    def _integrate(self, t: float, yaw_rate: float, rate: float, counted: bool) -> None:
        dt = t - self.t
        self.yaw_rad += yaw_rate * dt
        self._timing_var += (self.time_std_s * self._blocks.add(yaw_rate, dt)) ** 2
        self.seen = True
        self.t = t
        self.rate = yaw_rate
        if counted:
            self.rate_sum += rate - self.bias_rad_s
            self.samples += 1.0

    def take_timing_var(self) -> float:
        """The integral's variance from the stamps' error since the last call (rad²)."""
        v, self._timing_var = self._timing_var, 0.0
        return v

    def reset_window(self) -> None:
        self.rate_sum = self.samples = 0.0

    def fresh(self, t: float, stale_s: float) -> bool:
        return self.seen and t - self.t <= stale_s

    def heading_at(self, t: float) -> float:
        """The integrated heading carried to ``t`` at the last rate."""
        return self.yaw_rad + self.rate * (t - self.t)

    def measurement(self, nav: Strapdown, t: float, fp: FilterParams, states: int
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(z, H, R) at the INS state's time ``t``: INS yaw minus the KVH heading carried
        to ``t`` (eq. 28), H on the heading error (-φ_D, and the tilt's share of it). The
        stamps' error (``time_std_s``) puts its heading that far from ``t``."""
        _roll, pitch, yaw = nav.euler()
        z = np.array([math.remainder(yaw - self.heading_at(t), 2.0 * math.pi)])
        h = np.zeros((1, states))
        # One KVH interval of its white noise (the interpolation to t), and the heading the
        # truck turns through in the stamps' error.
        r = fp.kvh_arw ** 2 / fp.kvh_rate_hz + (self.rate * self.time_std_s) ** 2
        if fp.extended:
            tp = math.tan(pitch)
            h[0, A0] = -tp * math.cos(yaw)
            h[0, A0 + 1] = -tp * math.sin(yaw)
            h[0, A0 + 2] = -1.0
            h[0, EK] = -1.0
            return z, h, np.array([[r]])
        h[0, A0 + 2] = -1.0
        return z, h, np.array([[r + self.drift_var(t, fp)]])

    def drift_var(self, t: float, fp: FilterParams) -> float:
        """The variance of the integrated heading's own error since its anchor: the anchor's,
        the angle random walk and the datasheet bias over the time since."""
        dt = max(t - self.anchor_t, 0.0)
        drift = max(fp.kvh_bias, self.extra_drift)
        return self.anchor_var + fp.kvh_arw ** 2 * dt + (drift * dt) ** 2
