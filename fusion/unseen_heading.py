"""A heading error no aiding source can see, kept beside the filter (DESIGN.md 4.4a).

An IMU outage crossed without the KVH's samples (or across holes in them) leaves the heading
off by what the dead reckoning guessed the truck turned meanwhile, and afterwards the KVH's
integral is started again from that heading. From then on nothing measures it: the wheels
and the vertical constraint measure the velocity in the body frame, the KVH a heading change,
and a heading offset ψ turns the velocity by ψ × v and the track by ψ × (p − p₀) about where
it began without changing either. Put into the filter's heading variance, one wheel update
"learns" it all the same: the linearisation at a heading tens of degrees off is what the
update believes (an outage across a bend, seed 0: 26° to 0.5° in one update while the heading
was 12° off, and every component outside 3σ after it).

So it is kept here, as a consider parameter: a variance the filter never updates, added to
the published standard deviations — the heading's, the velocity's ψ × v and the position's
ψ × (p − p₀), with p₀ where each outage ended. Several outages add up (independent offsets):
to first order the sums below are exact for any number of them; the large-angle factors are
taken from their total. A ``set_pose`` heading ends it.
"""

from __future__ import annotations

import math

from fusion.earth import LocalFrame


class UnseenHeading:
    """Σ of the unseen heading offsets' variances (rad²), with their anchors as sums over the
    tangent plane (m) at the first anchor."""

    def __init__(self) -> None:
        self.var_rad2 = 0.0
        self._frame = LocalFrame(0.0, 0.0, 0.0)  # replaced by the first anchor's
        # Σ vᵢ·Nᵢ, Σ vᵢ·Nᵢ², Σ vᵢ·Eᵢ, Σ vᵢ·Eᵢ² of the anchors.
        self._sn = self._snn = self._se = self._see = 0.0

    def _plane(self, lat: float, lon: float, h: float) -> tuple[float, float]:
        n, e, _ = self._frame.ned(lat, lon, h)
        return n, e

    def add(self, var_rad2: float, lat: float, lon: float, h: float) -> None:
        """A new offset of variance ``var_rad2`` from here."""
        if var_rad2 <= 0.0:
            return
        if self.var_rad2 == 0.0:
            self._frame = LocalFrame(lat, lon, h)
            self._sn = self._snn = self._se = self._see = 0.0
        n, e = self._plane(lat, lon, h)
        self.var_rad2 += var_rad2
        self._sn += var_rad2 * n
        self._snn += var_rad2 * n * n
        self._se += var_rad2 * e
        self._see += var_rad2 * e * e

    def variances(self, lat: float, lon: float, h: float, vn: float, ve: float
                  ) -> tuple[float, float, float, float]:
        """North, East (m²) and vN, vE ((m/s)²) variances the offsets add here. A turn by ψ
        moves north by (cos ψ - 1)·ΔN - sin ψ·ΔE and east by sin ψ·ΔN + (cos ψ - 1)·ΔE: with ψ
        normal of variance σ², E[sin² ψ] = (1 - e^(-2σ²))/2 and E[(1 - cos ψ)²] =
        (3 - 4e^(-σ²/2) + e^(-2σ²))/2 (tens of degrees are no small angle: at 38°, ψ·v alone
        missed a fifth of the speed along the track). Several offsets as one of their total
        variance, each along its own ΔN, ΔE."""
        v = self.var_rad2
        if v == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        n, e = self._plane(lat, lon, h)
        across = 0.5 * (1.0 - math.exp(-2.0 * v))
        along = 0.5 * (3.0 - 4.0 * math.exp(-0.5 * v) + math.exp(-2.0 * v))
        sum_dn2 = max(v * n * n - 2.0 * n * self._sn + self._snn, 0.0)  # Σ vᵢ ΔNᵢ²
        sum_de2 = max(v * e * e - 2.0 * e * self._se + self._see, 0.0)
        ka, kc = along / v, across / v
        return (ka * sum_dn2 + kc * sum_de2, kc * sum_dn2 + ka * sum_de2,
                along * vn * vn + across * ve * ve, across * vn * vn + along * ve * ve)

    def reanchor(self, lat: float, lon: float, h: float) -> None:
        """The position is known afresh here (a ``set_pose`` position): the offsets turn the
        track from here on."""
        n, e = self._plane(lat, lon, h)
        v = self.var_rad2
        self._sn, self._snn, self._se, self._see = v * n, v * n * n, v * e, v * e * e

    def clear(self) -> None:
        """The heading is known afresh (a ``set_pose`` heading)."""
        self.var_rad2 = 0.0
        self._sn = self._snn = self._se = self._see = 0.0
