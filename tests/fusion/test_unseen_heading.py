"""The unseen heading's variances against a Monte Carlo of the turn they stand for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.unseen_heading import UnseenHeading

R_M = 6_378_000.0  # radius of curvature plus height, both ways (m)
LAT0, LON0 = math.radians(1.34), math.radians(103.68)


def _latlon(north_m: float, east_m: float) -> tuple[float, float]:
    return LAT0 + north_m / R_M, LON0 + east_m / (R_M * math.cos(LAT0))


@pytest.mark.parametrize("sigma_deg", [0.5, 12.0, 40.0])
def test_one_offset_matches_the_turn_of_the_track_and_the_velocity(sigma_deg: float) -> None:
    u = UnseenHeading()
    var = math.radians(sigma_deg) ** 2
    u.add(var, *_latlon(100.0, -50.0), R_M, R_M)
    dn, de = 300.0 - 100.0, 20.0 + 50.0  # from the anchor to here
    vn, ve = 3.0, -7.0
    var_n, var_e, var_vn, var_ve = u.variances(*_latlon(300.0, 20.0), vn, ve)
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
    u.add(small, *_latlon(0.0, 0.0), R_M, R_M)
    u.add(2.0 * small, *_latlon(0.0, 400.0), R_M, R_M)
    var_n, var_e, _, _ = u.variances(*_latlon(300.0, 400.0), 0.0, 0.0)
    # North: ψ₁·400 m east of the first anchor, none from the second.
    assert var_n == pytest.approx(small * 400.0 ** 2, rel=1e-3)
    # East: ψ₁·300 m and ψ₂·300 m north of each.
    assert var_e == pytest.approx(3.0 * small * 300.0 ** 2, rel=1e-3)
    assert u.var_rad2 == pytest.approx(3.0 * small)


def test_a_new_position_anchors_the_offsets_there_and_a_heading_clears_them() -> None:
    u = UnseenHeading()
    u.add(0.01, *_latlon(0.0, 0.0), R_M, R_M)
    here = _latlon(500.0, 0.0)
    assert u.variances(*here, 0.0, 0.0)[1] > 2000.0
    u.reanchor(*here)
    assert u.variances(*here, 0.0, 0.0) == pytest.approx((0.0, 0.0, 0.0, 0.0), abs=1e-6)
    assert u.variances(*_latlon(500.0, 100.0), 0.0, 0.0)[0] > 90.0
    u.clear()
    assert u.var_rad2 == 0.0
    assert u.variances(*_latlon(900.0, 100.0), 5.0, 5.0) == (0.0, 0.0, 0.0, 0.0)
