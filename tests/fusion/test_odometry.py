"""Rear-wheel kinematics: straight road, turns, and agreement with the paper's eqs. 20-23."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.odometry import axle_speed, imu_velocity, planar_velocity, yaw_rate

R, L, P, Q = 0.36, 1.6, 1.2, 0.1


def test_straight_road_has_no_singularity() -> None:
    vx, vy = planar_velocity(20.0, 20.0, R, L, P, Q)
    assert vx == pytest.approx(20.0 * R)
    assert vy == 0.0
    assert yaw_rate(20.0, 20.0, R, L) == 0.0


def test_right_turn_has_positive_yaw_rate_and_left_wheel_faster() -> None:
    # Turning right about a centre 10 m right of the axle centre at 0.5 rad/s.
    w, radius = 0.5, 10.0
    left = w * (radius + L / 2) / R
    right = w * (radius - L / 2) / R
    assert yaw_rate(left, right, R, L) == pytest.approx(w)
    assert axle_speed(left, right, R) == pytest.approx(w * radius)
    vx, vy = planar_velocity(left, right, R, L, P, Q)
    # Rigid body: v = ω × r from the centre of rotation at (0, radius) in FRD.
    assert vx == pytest.approx(w * (radius - Q))
    assert vy == pytest.approx(w * P)


@settings(max_examples=50, deadline=None)
@given(st.floats(1.0, 60.0), st.floats(-0.5, 0.5))
def test_matches_paper_equations_away_from_the_singularity(left: float, rel: float) -> None:
    right = left * (1.0 + rel)
    if abs(left - right) < 1e-3:
        return
    # Paper eqs. 20-23 with P forward and Q toward the turn centre side as in its Fig. 3.
    w_r = 0.5 * (left + right)
    r_rr = right * L / (left - right)
    vx_paper = w_r * R / (r_rr + L / 2) * (r_rr + L / 2 - Q)
    vy_paper = w_r * P * R / (r_rr + L / 2)
    vx, vy = planar_velocity(left, right, R, L, P, Q)
    assert vx == pytest.approx(vx_paper, rel=1e-9, abs=1e-9)
    assert vy == pytest.approx(vy_paper, rel=1e-9, abs=1e-9)


def test_lever_arm_adds_pitch_and_roll_rates() -> None:
    # Pitching nose-up at 0.1 rad/s with the IMU 1.5 m above the axle and 1.2 m forward.
    vx, vy, vz = imu_velocity(5.0, 0.0, 0.1, 0.0, 1.2, 0.0, -1.5)
    assert vx == pytest.approx(5.0 - 0.15)
    assert vy == 0.0
    assert vz == pytest.approx(-0.12)
    vx, vy, vz = imu_velocity(5.0, 0.0, 0.0, 0.2, 1.2, 0.1, -1.5)
    assert (vx, vy) == pytest.approx(planar_velocity(
        (5.0 + 0.2 * L / 2) / R, (5.0 - 0.2 * L / 2) / R, R, L, 1.2, 0.1))
    assert math.isfinite(vz)
