"""Integrity (DESIGN.md 4.4a): what each aiding source said, and when the filter must reset.

Each aiding source — ``wheels`` (the rear-axle velocity, eqs. 20-23), ``nhc`` (the vertical
"virtual sensor", eq. 24), ``heading`` (the KVH, eqs. 27-28) and ``zupt`` (standing still) —
is tested against the filter on its own normalised innovation squared (NIS) and fused only if
it passes. :class:`AidSource` keeps its last innovation, innovation variance and NIS, and its
counts, for the status.

Recovery, documented here and counted in ``Counters.resets``:

- **source reset**: a source rejected for ``source_reset_s`` on end while another source was
  accepted meanwhile is the one at fault; it is re-anchored to the filter (the KVH: its
  integrated heading set to the INS heading and its bias moved by the drift its rejected
  innovations showed, with the bias uncertainty inflated to match; the wheels: the odometer
  scale moved by the ratio their rejected innovations showed, its uncertainty inflated); the
  vertical constraint and the zero-velocity test have no state to re-anchor;
- **full reset**: every source tested and rejected for ``full_reset_s``: the INS is at fault;
  its velocity is taken from the wheels, its heading from the KVH, and the covariance inflated
  by the rejected innovations, so the next updates are accepted;
- an **IMU gap** longer than ``max_gap_s`` is bridged by dead reckoning with the wheels and the
  KVH (``fusion.navfilter``), with the covariance grown by what that cannot know.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fusion.ekf import Fused

SOURCES = ("zupt", "wheels", "nhc", "heading")


@dataclass(slots=True)
class ResetPolicy:
    """When the filter gives up on a source, or on itself (filter time, s)."""

    source_reset_s: float = 3.0
    full_reset_s: float = 1.0


class AidSource:
    """One aiding source as the filter saw it."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.tests = 0
        self.accepted = 0
        self.rejected = 0
        self.resets = 0
        self.last_t = -math.inf
        self.last_accept_t = -math.inf
        # Start of the current run of rejections (inf: the last test passed).
        self.rejected_since = math.inf
        self.innovation: list[float] = []
        self.innovation_var: list[float] = []
        self.nis = math.nan

    def record(self, t: float, fused: Fused, period_s: float) -> None:
        """One test at ``t``; tests more than two update periods apart do not make one run of
        rejections (a source not tested meanwhile did not disagree meanwhile)."""
        if t - self.last_t > 2.0 * period_s:
            self.rejected_since = math.inf
        self.tests += 1
        self.last_t = t
        self.innovation = fused.innovation
        self.innovation_var = fused.innovation_var
        self.nis = fused.nis
        if fused.accepted:
            self.accepted += 1
            self.last_accept_t = t
            self.rejected_since = math.inf
        else:
            self.rejected += 1
            self.rejected_since = min(self.rejected_since, t)

    def rejected_for(self, t: float) -> float:
        """How long the current run of rejections has lasted (0 if the last test passed)."""
        return t - self.rejected_since if self.rejected_since <= t else 0.0

    def cleared(self) -> None:
        """After a reset: the run of rejections is over."""
        self.rejected_since = math.inf
        self.resets += 1

    def as_dict(self) -> dict[str, object]:
        return {"tests": self.tests, "accepted": self.accepted, "rejected": self.rejected,
                "resets": self.resets,
                "innovation": [round(v, 9) for v in self.innovation],
                "innovation_std": [round(math.sqrt(max(v, 0.0)), 9)
                                   for v in self.innovation_var],
                "nis": None if math.isnan(self.nis) else round(self.nis, 4),
                "last_accept_t": None if self.last_accept_t == -math.inf
                else self.last_accept_t}
