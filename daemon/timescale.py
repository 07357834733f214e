"""The bench's time scale: one object, handed to whatever needs to know it.

On the hardware-in-loop bench the fake devices may run ``factor`` times faster than real time.
The daemon then takes device time to be host monotonic time times the factor: the readers'
counter clocks run ``factor`` times the device rates, every sample time becomes ``t × factor``
(so the INS integrates with the device's own sample interval), rates the transports formed
over host intervals are divided by the factor, and host delays (the reorder window, the aiding
time-outs) count ``factor`` times more device time. On a truck the factor is 1 and nothing
changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class TimeScale:
    factor: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.factor) and self.factor >= 1.0):
            raise ValueError(f"the bench time scale must be a number >= 1, got {self.factor}")

    @property
    def real_time(self) -> bool:
        return self.factor == 1.0

    def device_time(self, host_t: float) -> float:
        """Host monotonic seconds to device seconds."""
        return host_t * self.factor

    def device_duration(self, host_s: float) -> float:
        """A host-time span (a delay the host adds) in device seconds."""
        return host_s * self.factor

    def device_rate(self, host_rate: float) -> float:
        """A rate formed over host time (per host second) per device second."""
        return host_rate / self.factor
