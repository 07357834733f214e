"""Mounting rotations: device axes -> vehicle FRD, from the configuration's roll/pitch/yaw.

The angles describe the device's orientation in the vehicle frame, ZYX (yaw about z, then pitch
about the new y, then roll about the new x), in degrees: ``v_vehicle = C @ v_device`` with
``C = Rz(yaw) Ry(pitch) Rx(roll)``. A device mounted upside down about its x axis is roll 180.

For the single-axis KVH gyro only the projection of its sensitive (device z) axis onto vehicle
z matters: it measures ``C[2, 2] * yaw_rate`` (cross-axis rates neglected), so the rate about
vehicle z is the reading divided by ``C[2, 2]`` — the axis sign, ±1 for a level mount.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


def _dcm(roll_rad: float, pitch_rad: float, yaw_rad: float) -> NDArray[np.float64]:
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([
        [cp * cy, -cr * sy + sr * sp * cy, sr * sy + cr * sp * cy],
        [cp * sy, cr * cy + sr * sp * sy, -sr * cy + cr * sp * sy],
        [-sp, sr * cp, cr * cp],
    ])


@dataclass(slots=True, frozen=True)
class Mounting:
    """Device -> vehicle rotation. ``matrix`` is C (3, 3); ``identity`` skips the multiply."""

    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    matrix: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    identity: bool = field(init=False, repr=False, compare=False)
    _rows: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = _dcm(math.radians(self.roll_deg), math.radians(self.pitch_deg),
                 math.radians(self.yaw_deg))
        c[np.abs(c) < 1e-15] = 0.0
        object.__setattr__(self, "matrix", c)
        object.__setattr__(self, "identity", bool(np.array_equal(c, np.eye(3))))
        object.__setattr__(self, "_rows", tuple(c.ravel().tolist()))

    def to_vehicle(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows of ``v`` (..., 3) from device to vehicle axes."""
        if self.identity:
            return np.asarray(v, dtype=np.float64)
        return np.asarray(v, dtype=np.float64) @ self.matrix.T

    def xyz_to_vehicle(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """One vector from device to vehicle axes, in plain floats (a reader's one sample)."""
        if self.identity:
            return x, y, z
        c = self._rows
        return (c[0] * x + c[1] * y + c[2] * z, c[3] * x + c[4] * y + c[5] * z,
                c[6] * x + c[7] * y + c[8] * z)

    def to_device(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        """Rows of ``v`` (..., 3) from vehicle to device axes (for the fakes)."""
        if self.identity:
            return np.asarray(v, dtype=np.float64)
        return np.asarray(v, dtype=np.float64) @ self.matrix

    @property
    def yaw_axis_factor(self) -> float:
        """Vehicle-z component of the device z axis: KVH reading = factor * yaw rate."""
        return float(self.matrix[2, 2])

    def check_single_axis(self) -> None:
        """A single-axis gyro must point roughly along vehicle z to measure yaw rate."""
        if abs(self.yaw_axis_factor) < 0.5:
            raise ValueError("yaw-gyro mounting tilts its sensitive axis more than 60° "
                             "from vehicle z")
