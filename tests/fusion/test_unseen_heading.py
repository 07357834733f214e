"""The unseen heading's variances against a Monte Carlo of the turn they stand for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.earth import LocalFrame
from fusion.unseen_heading import UnseenHeading

H_M = 12.0
FRAME = LocalFrame(math.radians(1.34), math.radians(103.68), H_M)


def _here(north_m: float, east_m: float) -> tuple[float, float, float]:
    """Latitude, longitude, height of a point of the test's tangent plane."""
    return FRAME.geodetic(north_m, east_m, 0.0)


@pytest.mark.parametrize("sigma_deg", [0.5, 12.0, 40.0])
def test_one_offset_matches_the_turn_of_the_track_and_the_velocity(sigma_deg: float) -> None:
    u = UnseenHeading()
    var = math.radians(sigma_deg) ** 2
    u.add(var, *_here(100.0, -50.0))
    dn, de = 300.0 - 100.0, 20.0 + 50.0  # from the anchor to here
    vn, ve = 3.0, -7.0
    var_n, var_e, var_vn, var_ve = u.variances(*_here(300.0, 20.0), vn, ve)
    psi = np.random.default_rng(0).normal(0.0, math.sqrt(var), 400_000)
    c, s = np.cos(psi) - 1.0, np.sin(psi)
    # The mean square, not the variance: (cos ψ - 1) has a mean, and the published sigma
    # must cover the error, not its spread.
    expected = [np.mean((c * dn - s * de) ** 2), np.mean((s * dn + c * de) ** 2),
                np.mean((c * vn - s * ve) ** 2), np.mean((s * vn + c * ve) ** 2)]
    assert [var_n, var_e, var_vn, var_ve] == pytest.approx(expected, rel=0.02)


def test_offsets_add_each_from_its_own_anchor() -> None:
    u = UnseenHeading()
    small = math.radians(0.2) ** 2  # small angles: the track turns by ψ × Δp
    u.add(small, *_here(0.0, 0.0))
    u.add(2.0 * small, *_here(0.0, 400.0))
    var_n, var_e, _, _ = u.variances(*_here(300.0, 400.0), 0.0, 0.0)
    # North: ψ₁·400 m east of the first anchor, none from the second.
    assert var_n == pytest.approx(small * 400.0 ** 2, rel=1e-3)
    # East: ψ₁·300 m and ψ₂·300 m north of each.
    assert var_e == pytest.approx(3.0 * small * 300.0 ** 2, rel=1e-3)
    assert u.var_rad2 == pytest.approx(3.0 * small)


def test_a_new_position_anchors_the_offsets_there_and_a_heading_clears_them() -> None:
    u = UnseenHeading()
    u.add(0.01, *_here(0.0, 0.0))
    here = _here(500.0, 0.0)
    assert u.variances(*here, 0.0, 0.0)[1] > 2000.0
    u.reanchor(*here)
    assert u.variances(*here, 0.0, 0.0) == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-6)
    assert u.variances(*_here(500.0, 100.0), 0.0, 0.0)[0] > 90.0
    u.clear()
    assert u.var_rad2 == 0.0
    assert u.variances(*_here(900.0, 100.0), 5.0, 5.0) == (0.0, 0.0, 0.0, 0.0)
