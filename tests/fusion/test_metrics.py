"""Metrics on hand-computed cases."""

import numpy as np
import pytest

from fusion.metrics import compute_metrics, interpolate_to


def track(t, north, east, yaw_deg, down=None, vn=None):
    n = len(t)
    a = np.zeros((n, 10))
    a[:, 0] = t
    a[:, 1] = north
    a[:, 2] = east
    if down is not None:
        a[:, 3] = down
    if vn is not None:
        a[:, 4] = vn
    a[:, 9] = yaw_deg
    return a


def test_heading_error_wraps_across_180():
    t = np.array([0.0, 1.0, 2.0])
    truth = track(t, [0, 0, 0], [0, 0, 0], [179.0, -179.0, 170.0])
    est = track(t, [0, 0, 0], [0, 0, 0], [-179.0, 179.0, -170.0])
    m = compute_metrics(est, truth)
    # errors: 2, 2, 20 degrees -> mean 8 (not 358-ish)
    assert m.mean_abs_heading_deg == pytest.approx(8.0)


def test_yaw_interpolation_goes_the_short_way_round():
    poses = track([0.0, 1.0], [0, 0], [0, 0], [170.0, -170.0])
    out = interpolate_to(np.array([0.5]), poses)
    assert out[0, 9] == pytest.approx(-180.0)  # 180 wrapped into [-180, 180)


def test_interpolation_between_samples():
    # estimate at 0 and 2 s, truth at 1 s: north error must be the midpoint value
    est = track([0.0, 2.0], [0.0, 4.0], [0.0, 0.0], [0.0, 0.0], down=[1.0, 3.0], vn=[0.0, 1.0])
    truth = track([0.0, 1.0, 2.0], [0.0, 1.0, 4.0], [0, 0, 0], [0, 0, 0])
    m = compute_metrics(est, truth)
    # north errors 0, 1, 0; down errors 1, 2, 3; vn errors 0, 0.5, 1
    assert m.mean_abs_north_m == pytest.approx(1.0 / 3.0)
    assert m.mean_abs_down_m == pytest.approx(2.0)
    assert m.mean_abs_vn_mps == pytest.approx(0.5)


def test_distance_final_and_rms():
    t = np.arange(5.0)
    # truth walks 3-4-5 triangles: each step is 5 m horizontally
    truth = track(t, 3.0 * t, 4.0 * t, np.zeros(5))
    est = track(t, 3.0 * t, 4.0 * t + np.array([0, 0, 0, 0, 2.0]), np.zeros(5))
    m = compute_metrics(est, truth)
    assert m.distance_m == pytest.approx(20.0)
    assert m.final_horizontal_m == pytest.approx(2.0)
    assert m.rms_horizontal_m == pytest.approx(np.sqrt(4.0 / 5.0))
    assert m.final_percent_of_distance == pytest.approx(10.0)
    assert m.mean_abs_east_m == pytest.approx(0.4)


def test_only_the_common_span_counts():
    truth = track(np.arange(0.0, 11.0), np.zeros(11), np.zeros(11), np.zeros(11))
    est = track([4.0, 6.0], [1.0, 1.0], [0.0, 0.0], [0.0, 0.0])
    m = compute_metrics(est, truth)
    assert m.mean_abs_north_m == pytest.approx(1.0)  # truth at 4, 5, 6 only


def test_no_overlap_is_an_error():
    truth = track([0.0, 1.0], [0, 0], [0, 0], [0, 0])
    est = track([5.0, 6.0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match="share fewer than two"):
        compute_metrics(est, truth)
