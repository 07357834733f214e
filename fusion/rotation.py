"""Rotations in scalar float math: quaternions (w, x, y, z), direction cosines, ZYX Euler angles.

The one home of the rotation helpers the filter uses (compiled with mypyc: calls between the
compiled modules are native, and a tuple of floats comes back unboxed). Conventions as the map
gives them: a quaternion or DCM rotates body (FRD) into navigation (NED) axes, ``C_bⁿ`` row by
row; Euler angles yaw γ, pitch β, roll θ applied Z, then Y, then X.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]
Dcm = tuple[float, float, float, float, float, float, float, float, float]


def quat_mul(aw: float, ax: float, ay: float, az: float,
             bw: float, bx: float, by: float, bz: float) -> Quat:
    """The Hamilton product a ⊗ b (apply b first, then a)."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_normalized(w: float, x: float, y: float, z: float) -> Quat:
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * n, x * n, y * n, z * n


def quat_to_dcm(qw: float, qx: float, qy: float, qz: float) -> Dcm:
    """C_bⁿ row by row (c00, c01, ..., c22) from a unit quaternion."""
    return (1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
            2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
            2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))


def turned_offset(c0: Dcm, c1: Dcm, r: Vec3) -> Vec3:
    """(C1 - C0) r: how far a point fixed at ``r`` in the body (a lever arm) moves in the
    navigation frame while the attitude goes from ``c0`` to ``c1``."""
    rx, ry, rz = r
    return ((c1[0] - c0[0]) * rx + (c1[1] - c0[1]) * ry + (c1[2] - c0[2]) * rz,
            (c1[3] - c0[3]) * rx + (c1[4] - c0[4]) * ry + (c1[5] - c0[5]) * rz,
            (c1[6] - c0[6]) * rx + (c1[7] - c0[7]) * ry + (c1[8] - c0[8]) * rz)


def rotvec_quat(x: float, y: float, z: float) -> Quat:
    """Quaternion of a rotation vector; a series below 0.01 rad (exact to rounding there)."""
    a2 = x * x + y * y + z * z
    if a2 < 1e-4:
        c = 1.0 - a2 / 8.0 + a2 * a2 / 384.0
        k = 0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    else:
        a = math.sqrt(a2)
        c = math.cos(0.5 * a)
        k = math.sin(0.5 * a) / a
    return c, x * k, y * k, z * k


def quat_euler(qw: float, qx: float, qy: float, qz: float) -> Vec3:
    """Roll, pitch, yaw (rad, ZYX) of a unit quaternion."""
    roll, pitch = quat_roll_pitch(qw, qx, qy, qz)
    return roll, pitch, quat_yaw(qw, qx, qy, qz)


# The parts of quat_euler on their own: per sample, the callers need only some of the three
# (each an atan2 or asin).
def quat_roll_pitch(qw: float, qx: float, qy: float, qz: float) -> tuple[float, float]:
    """Roll and pitch (rad, ZYX) of a unit quaternion."""
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    return roll, math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)


def quat_yaw(qw: float, qx: float, qy: float, qz: float) -> float:
    """Yaw (rad, ZYX) of a unit quaternion."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def euler_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """Unit quaternion of ZYX Euler angles (rad)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def sculling_dv(dtx: float, dty: float, dtz: float, dvx: float, dvy: float, dvz: float
                ) -> Vec3:
    """A velocity increment with the rotation correction ½ Δθ × Δv (the body turned by Δθ
    while the specific force acted over the interval)."""
    return (dvx + 0.5 * (dty * dvz - dtz * dvy),
            dvy + 0.5 * (dtz * dvx - dtx * dvz),
            dvz + 0.5 * (dtx * dvy - dty * dvx))
