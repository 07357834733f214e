"""Numpy oracles for the tests: rotations and the Earth model written independently of the
filter's scalar helpers (``fusion.rotation``, ``fusion.earth``), over arrays.

Euler angles follow the map: yaw (gamma), pitch (beta), roll (theta), applied Z then Y then X;
C_b^n = Rz(yaw) @ Ry(pitch) @ Rx(roll). Array functions take shape (..., 4) or (..., 3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def euler_to_dcm(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Array:
    """C_b^n from ZYX Euler angles."""
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([
        [cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy],
        [cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy],
        [-sp, sr * cp, cr * cp],
    ])


def euler_to_quat(roll_rad: Array | float, pitch_rad: Array | float, yaw_rad: Array | float
                  ) -> Array:
    """Quaternion(s) (w, x, y, z) from ZYX Euler angles; broadcasts over arrays."""
    hr, hp, hy = np.asarray(roll_rad) / 2, np.asarray(pitch_rad) / 2, np.asarray(yaw_rad) / 2
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], axis=-1)


def quat_multiply(a: Array, b: Array) -> Array:
    """Hamilton product a * b (apply b first, then a, for body -> nav composition)."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_from_rotvec(v: Array) -> Array:
    """Quaternion of a rotation vector (axis times angle, rad), shape (..., 3) -> (..., 4)."""
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = angle / 2
    # sin(x/2)/x by its series near zero, so tiny rotations stay exact.
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), v * k], axis=-1)


def quat_to_dcm(q: Array) -> Array:
    """C_b^n (..., 3, 3) from unit quaternion(s) (..., 4)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def earth_rate_ned(latitude_rad: float) -> Array:
    """Earth's rotation rate seen in the local NED frame, rad/s."""
    from fusion.earth import OMEGA_IE_RAD_S

    return np.array([OMEGA_IE_RAD_S * np.cos(latitude_rad), 0.0,
                     -OMEGA_IE_RAD_S * np.sin(latitude_rad)])
