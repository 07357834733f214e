"""What the pipeline counts, per sensor and for the filter (the status message shows them).

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(slots=True)
class Counters:
    """Samples taken, and every sample dropped or rejected, by reason."""

    imu: int = 0
    imu_nonfinite: int = 0
    imu_backwards: int = 0
    imu_gaps: int = 0
    imu_out_of_range: int = 0
    yaw: int = 0
    yaw_invalid: int = 0
    yaw_late: int = 0
    yaw_backwards: int = 0
    yaw_out_of_range: int = 0
    yaw_implausible: int = 0
    wheels: int = 0
    wheels_invalid: int = 0
    wheels_late: int = 0
    wheels_backwards: int = 0
    wheels_implausible: int = 0
    filter_steps: int = 0
    updates: int = 0
    updates_gated: int = 0
    zupts: int = 0
    resets: int = 0
    full_resets: int = 0
    gaps_bridged: int = 0
    scale_bounded: int = 0
    restarts: int = 0
    published: int = 0
    nonfinite_estimates: int = 0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)
