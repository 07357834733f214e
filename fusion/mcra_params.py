"""MCRA's parameters (the paper's symbols), apart from the engine in ``fusion.mcra``: the
configuration reads them without loading the numerical code."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


@dataclass(slots=True, frozen=True)
class McraParams:
    """MCRA parameters, named by the paper's symbols; defaults are the paper's.

    The frame is a duration, so the latency stays the paper's 3.5 s whatever the IMU rate (the
    paper's N = 700 samples at 200 Hz). The smoothing factors and L are stated for a hop of
    ``reference_hop_s`` seconds (the paper's M = 350 samples at 200 Hz). For any other hop M'
    the filter keeps the time constants: α' = α^(M'/M) and L' = round(L·M/M') (see
    ``effective``).
    """

    frame_s: float = field(default=3.5, metadata={
        "gt": 0.0, "doc": "N: the STFT frame as a duration (s); N = frame_s x the IMU rate, "
                          "rounded to an even count, hop M = N/2 (50 % overlap)."})
    alpha_s: float = field(default=0.8, metadata={
        "gt": 0.0, "max": 0.999999, "doc": "α_s: time smoothing of the local power (eq. 2)."})
    alpha_p: float = field(default=0.1, metadata={
        "gt": 0.0, "max": 0.999999, "doc": "α_p: smoothing of the presence probability (eq. 9)."})
    alpha_d: float = field(default=0.95, metadata={
        "gt": 0.0, "max": 0.999999, "doc": "α_d: noise averaging when no signal (eqs. 10-11)."})
    L: int = field(default=15, metadata={
        "min": 1, "doc": "L: frames between resets of the temporary minimum (eqs. 5-6)."})
    delta: float = field(default=2.9, metadata={
        "gt": 1.0, "doc": "δ: presence threshold on the power ratio S/S_min (eq. 8)."})
    low_cut_hz: float = field(default=1.0, metadata={
        "min": 0.0, "doc": "Below this the gain is one and a causal baseline is kept (0: off)."})
    floor: float = field(default=0.1, metadata={
        "min": 0.0, "max": 1.0, "doc": "Spectral floor: smallest gain of a bin (1: no change)."})
    reference_hop_s: float = field(default=1.75, metadata={
        "gt": 0.0, "doc": "Hop duration at which alpha_* and L are stated (paper: 350/200 Hz)."})

    def __post_init__(self) -> None:
        if not (math.isfinite(self.frame_s) and self.frame_s > 0.0):
            raise ValueError(f"frame_s must be > 0, got {self.frame_s}")
        for name in ("alpha_s", "alpha_p", "alpha_d"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {value}")
        if self.L < 1:
            raise ValueError(f"L must be >= 1, got {self.L}")
        if not self.delta > 1.0:
            raise ValueError(f"delta must be > 1 (a power ratio), got {self.delta}")
        if not (math.isfinite(self.low_cut_hz) and self.low_cut_hz >= 0.0):
            raise ValueError(f"low_cut_hz must be >= 0, got {self.low_cut_hz}")
        if not 0.0 <= self.floor <= 1.0:
            raise ValueError(f"floor must be in [0, 1], got {self.floor}")
        if not self.reference_hop_s > 0.0:
            raise ValueError(f"reference_hop_s must be > 0, got {self.reference_hop_s}")

    @classmethod
    def with_frame(cls, frame_len: int, base: McraParams | None = None,
                   rate_hz: float = 200.0) -> McraParams:
        """``base`` (default: the paper's) with a frame of ``frame_len`` samples at
        ``rate_hz``."""
        return replace(base or cls(), frame_s=frame_len / rate_hz)

    def frame_len(self, rate_hz: float) -> int:
        """N at ``rate_hz``: the frame's duration in samples, the nearest even count."""
        n = 2 * round(self.frame_s * rate_hz / 2.0)
        if n < 4:
            raise ValueError(f"frame_s {self.frame_s:g} s is {self.frame_s * rate_hz:.3g} "
                             f"samples at {rate_hz:g} Hz: a frame needs at least 4")
        return n

    def effective(self, rate_hz: float) -> tuple[float, float, float, int]:
        """Per-frame (α_s, α_p, α_d, L) at ``rate_hz``, rescaled to keep the time constants."""
        ratio = (self.frame_len(rate_hz) / 2 / rate_hz) / self.reference_hop_s
        return (self.alpha_s ** ratio, self.alpha_p ** ratio, self.alpha_d ** ratio,
                max(1, round(self.L / ratio)))
