"""Rear-wheel kinematics: velocity of the IMU point in the vehicle frame from two encoders.

The paper's eqs. 20-23 go through the turn radius ``R_rr = ω_rr L / (ω_rl - ω_rr)`` and divide
by the wheel-speed difference, which blows up on a straight road. The same rigid-body relation
without the singularity: rear-axle-centre speed ``V = R (ω_l + ω_r) / 2`` and yaw rate
``ω = R (ω_l - ω_r) / L`` (FRD: positive yaw rate turns right, so the outer left wheel is the
faster one), and at a point ``p`` forward and ``q`` right of the axle centre
``v_x = V - ω q``, ``v_y = ω p``. (Expanding eqs. 22-23 gives exactly these.) The paper calls
``L`` the wheelbase; in eq. 21 it is the rear track.

:func:`imu_velocity` adds the full lever arm ``ω_b × r`` (roll and pitch rates from the gyros,
height of the IMU above the axle): the rear-axle centre of a vehicle that does not slip or
leave the road moves only along the vehicle's x axis.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations


def axle_speed(left_rad_s: float, right_rad_s: float, wheel_radius_m: float) -> float:
    """Forward speed of the rear-axle centre (m/s)."""
    return 0.5 * wheel_radius_m * (left_rad_s + right_rad_s)


def yaw_rate(left_rad_s: float, right_rad_s: float, wheel_radius_m: float,
             rear_track_m: float) -> float:
    """Yaw rate (rad/s, positive turning right) from the rear-wheel speed difference."""
    return wheel_radius_m * (left_rad_s - right_rad_s) / rear_track_m


def planar_velocity(left_rad_s: float, right_rad_s: float, wheel_radius_m: float,
                    rear_track_m: float, forward_m: float, right_m: float
                    ) -> tuple[float, float]:
    """``(v_x, v_y)`` of the point ``forward_m`` ahead and ``right_m`` right of the axle centre
    (the paper's eqs. 22-23 without the division by ω_rl - ω_rr)."""
    v = axle_speed(left_rad_s, right_rad_s, wheel_radius_m)
    w = yaw_rate(left_rad_s, right_rad_s, wheel_radius_m, rear_track_m)
    return v - w * right_m, w * forward_m


def imu_velocity(speed_mps: float, wx: float, wy: float, wz: float,
                 forward_m: float, right_m: float, down_m: float
                 ) -> tuple[float, float, float]:
    """Body-frame velocity of the IMU at offset ``r = (forward, right, down)`` from the axle
    centre moving at ``speed_mps`` along x, with body rates ``ω`` (rad/s): ``V x̂ + ω × r``."""
    return (speed_mps + wy * down_m - wz * right_m,
            wz * forward_m - wx * down_m,
            wx * right_m - wy * forward_m)
