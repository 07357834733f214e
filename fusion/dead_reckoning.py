"""Dead reckoning from the wheels and a yaw rate: where the truck went while the INS could not
follow it (an IMU outage, the window of an in-motion start, the time the daemon was down).

The rear-axle speed along the body's x axis and a heading that turns with the yaw rate (the
KVH's, or the IMU's z gyro's while starting) give the displacement in NED at a given pitch:
``d = Σ V (cos ψ cos β, sin ψ cos β, -sin β) Δt``. Its errors grow with the distance: the
odometer scale (``scale_std`` relative) along track, the heading error across it, the pitch
error vertically; :meth:`DeadReckoning.variance` says how much.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math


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
        self.speed_mps = speed_mps
        self._advance(t)
        self.speed_samples += 1

    def yaw_rate(self, t: float, rate_rad_s: float) -> None:
        """A yaw rate measured over the interval ending at ``t``."""
        self.yaw_rate_rad_s = rate_rad_s
        self._advance(t)
        self.rate_samples += 1

    def until(self, t: float) -> None:
        """Carry on to ``t`` at the last speed and rate."""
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
