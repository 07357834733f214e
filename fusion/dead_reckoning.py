"""Dead reckoning from the wheels and a yaw rate: where the truck went while the INS could not
follow it (an IMU outage, the window of an in-motion start, the time the daemon was down).

The rear-axle speed along the body's x axis and a heading that turns with the yaw rate (the
KVH's, or the IMU's z gyro's while starting) give the displacement in NED at a given pitch:
``d = Σ V (cos ψ cos β, sin ψ cos β, -sin β) Δt``. Its errors grow with the distance: the
odometer scale (``scale_std`` relative) along track, the heading error across it, the pitch
error vertically; :meth:`DeadReckoning.variance` says how much.

A hole in a stream (a stalled link or host: no sample for longer than ``HOLE_S``) is crossed
at the mean of the values on either side, and what the truck may have done inside it is
counted (:class:`Holes`: the speed's holes' lengths to the fourth, for a bound on the
acceleration to turn into a distance; the yaw rate's to the third, for a random walk of the
rate to turn into an angle; and the two sides' disagreement over each), so the caller can
grow its covariance by that much.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

HOLE_S = 0.05  # an interval between two samples of one stream longer than this is a hole


class Holes:
    """The holes of one stream: Σ length^``power`` (s^power) and Σ (change across the hole ×
    length / 2)² (the two sides' disagreement over it, in the stream's unit × s, squared)."""

    def __init__(self, t0: float, power: int) -> None:
        self.t = t0  # the last sample's time
        self.power = power
        self.length_sum = 0.0
        self.jump_var = 0.0

    def across(self, t: float, before: float, value: float, sampled: bool) -> float:
        """The value to carry over the interval up to a sample ``value`` at ``t``: the mean of
        its two sides across a hole (``sampled``: ``before`` was a sample), else its own."""
        hole = t - self.t
        self.t = t
        if hole <= HOLE_S or not sampled:
            return value
        self.length_sum += hole ** self.power
        self.jump_var += (0.5 * (value - before) * hole) ** 2
        return 0.5 * (before + value)

    def close(self, t: float) -> None:
        """A hole from the last sample to ``t``, the end, counted too."""
        hole = t - self.t
        if hole > HOLE_S:
            self.length_sum += hole ** self.power


class DeadReckoning:
    """Integrates (time, speed) and (time, yaw rate) samples in time order from ``t0``."""

    def __init__(self, t0: float, heading_rad: float, pitch_rad: float,
                 pitch_end: tuple[float, float] | None = None) -> None:
        """``pitch_end``: (time, pitch) the pitch reaches, linearly from ``pitch_rad`` at
        ``t0`` (a road that changes grade), else constant."""
        self.t0 = t0
        self.pitch0_rad = pitch_rad
        self.pitch_end = pitch_end
        self.t = t0
        self.heading0_rad = heading_rad
        self.heading_rad = heading_rad
        self.pitch_rad = pitch_rad
        self.speed_mps = 0.0
        self.yaw_rate_rad_s = 0.0
        self.north_m = self.east_m = self.down_m = 0.0
        self.distance_m = 0.0
        self.speed_samples = 0
        self.rate_samples = 0
        # The holes: the speed's for an acceleration bound (length⁴), the yaw rate's for a
        # random walk (length³).
        self.speed_holes = Holes(t0, 4)
        self.rate_holes = Holes(t0, 3)

    def seed(self, speed_mps: float, yaw_rate_rad_s: float) -> None:
        """The speed and yaw rate at ``t0`` (the INS's), as if sampled then: a first sample
        that comes late is a hole from ``t0``."""
        self.speed_mps, self.yaw_rate_rad_s = speed_mps, yaw_rate_rad_s
        self.speed_samples = self.rate_samples = 1

    @property
    def turned_rad(self) -> float:
        """Heading change since the start."""
        return self.heading_rad - self.heading0_rad

    def _advance(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0.0:
            return
        # Heading and pitch at the middle of the step: exact for a steady turn.
        psi = self.heading_rad + 0.5 * self.yaw_rate_rad_s * dt
        if self.pitch_end is not None:
            t1, p1 = self.pitch_end
            u = min(max((self.t + 0.5 * dt - self.t0) / max(t1 - self.t0, 1e-9), 0.0), 1.0)
            self.pitch_rad = self.pitch0_rad + (p1 - self.pitch0_rad) * u
        step = self.speed_mps * dt
        cb = math.cos(self.pitch_rad)
        self.north_m += step * math.cos(psi) * cb
        self.east_m += step * math.sin(psi) * cb
        self.down_m -= step * math.sin(self.pitch_rad)
        self.distance_m += abs(step)
        self.heading_rad += self.yaw_rate_rad_s * dt
        self.t = t

    def speed(self, t: float, speed_mps: float) -> None:
        """A speed measured over the interval ending at ``t`` (the encoders' mean)."""
        self.speed_mps = self.speed_holes.across(t, self.speed_mps, speed_mps,
                                                 self.speed_samples > 0)
        self._advance(t)
        self.speed_mps = speed_mps
        self.speed_samples += 1

    def yaw_rate(self, t: float, rate_rad_s: float) -> None:
        """A yaw rate measured over the interval ending at ``t``."""
        self.yaw_rate_rad_s = self.rate_holes.across(t, self.yaw_rate_rad_s, rate_rad_s,
                                                     self.rate_samples > 0)
        self._advance(t)
        self.yaw_rate_rad_s = rate_rad_s
        self.rate_samples += 1

    def until(self, t: float) -> None:
        """Carry on to ``t`` at the last speed and rate (a hole at the end counted too)."""
        self.speed_holes.close(t)
        self.rate_holes.close(t)
        self._advance(t)

    def variance(self, scale_std: float, heading_std: float, pitch_std: float
                 ) -> tuple[float, float, float]:
        """North, East, Down variance of the displacement (m²): scale error along track,
        heading error across it, pitch error vertically, each growing with the distance."""
        d = self.distance_m
        along = (scale_std * d) ** 2
        across = (heading_std * d) ** 2
        ch, sh = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return (along * ch * ch + across * sh * sh, along * sh * sh + across * ch * ch,
                (pitch_std * d) ** 2 + (scale_std * d * math.sin(self.pitch_rad)) ** 2)
