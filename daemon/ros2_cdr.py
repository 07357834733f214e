"""ROS 2 ``nav_msgs/msg/Odometry`` serialised by hand as CDR (XCDR1, little endian).

zenoh-bridge-ros2dds forwards a zenoh sample whose payload is the CDR of a ROS 2 message to a
DDS topic, so ROS 2 nodes can take the pose without this project depending on ROS. The frames
follow REP-103/105: the parent frame ``odom`` is ENU (x east, y north, z up) about the configured
origin, the child frame ``base_link`` is FLU (x forward, y left, z up). Angular velocity is not
in the estimate: it is sent as zero with covariance -1 (ROS's "unknown").

Layout (offsets after the 4-byte encapsulation header ``00 01 00 00``; CDR aligns every primitive
to its own size, measured from the end of that header)::

    std_msgs/Header  header       int32 sec, uint32 nanosec, string frame_id
    string           child_frame_id
    PoseWithCovariance pose       Point (3 float64), Quaternion x y z w (4 float64), float64[36]
    TwistWithCovariance twist     Vector3 linear, Vector3 angular (6 float64), float64[36]

A string is a uint32 length counting its terminating NUL, the bytes, the NUL.
"""

from __future__ import annotations

import math
import struct

from fusion.measurements import Estimate
from fusion.rotation import quat_mul, quat_to_dcm

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"

# NED -> ENU and FRD -> FLU are both a rotation of pi about the axis halfway between x and y
# (ENU) or about x (FLU); as quaternions (w, x, y, z):
_Q_ENU_FROM_NED = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)
_Q_FRD_FROM_FLU = (0.0, 1.0, 0.0, 0.0)
# Covariance reorder NED/RPY -> ENU/FLU: swap the first two axes of position and velocity.
_POS_ENU = (1, 0, 2)


class _Writer:
    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray()

    def _align(self, n: int) -> None:
        self.buf.extend(b"\0" * (-len(self.buf) % n))

    def i32(self, v: int) -> None:
        self._align(4)
        self.buf.extend(struct.pack("<i", v))

    def u32(self, v: int) -> None:
        self._align(4)
        self.buf.extend(struct.pack("<I", v))

    def f64s(self, values: list[float]) -> None:
        self._align(8)
        self.buf.extend(struct.pack(f"<{len(values)}d", *values))

    def string(self, s: str) -> None:
        data = s.encode() + b"\0"
        self.u32(len(data))
        self.buf.extend(data)


def _diag6(values: tuple[float, ...]) -> list[float]:
    cov = [0.0] * 36
    for i, v in enumerate(values):
        cov[7 * i] = v
    return cov


def odometry_cdr(est: Estimate, stamp_unix_s: float, frame_id: str = "odom",
                 child_frame_id: str = "base_link") -> bytes:
    """The CDR bytes of a ``nav_msgs/Odometry`` for ``est`` stamped at ``stamp_unix_s`` (UTC)."""
    sec = math.floor(stamp_unix_s)
    nanosec = min(round((stamp_unix_s - sec) * 1e9), 999_999_999)
    q = quat_mul(*quat_mul(*_Q_ENU_FROM_NED, est.qw, est.qx, est.qy, est.qz), *_Q_FRD_FROM_FLU)
    if q[0] < 0:  # q and -q are the same rotation; send the one with w >= 0
        q = (-q[0], -q[1], -q[2], -q[3])
    # Body-frame velocity for the twist: FRD from NED, then FLU (negate y and z).
    c = quat_to_dcm(est.qw, est.qx, est.qy, est.qz)
    v_frd = (c[0] * est.vn + c[3] * est.ve + c[6] * est.vd,
             c[1] * est.vn + c[4] * est.ve + c[7] * est.vd,
             c[2] * est.vn + c[5] * est.ve + c[8] * est.vd)
    pos_std = (est.std_north_m, est.std_east_m, est.std_down_m)
    vel_std = (est.std_vn, est.std_ve, est.std_vd)
    # Attitude standard deviations: roll about x, pitch about y, yaw about z, the same axes in
    # FLU up to sign, so the variances carry over.
    att_std = (est.std_roll_rad, est.std_pitch_rad, est.std_yaw_rad)
    pose_var = tuple(pos_std[i] ** 2 for i in _POS_ENU) + tuple(s * s for s in att_std)
    # Body velocity variance: the NED one projected is the honest bound; use the horizontal mean.
    vh = (est.std_vn ** 2 + est.std_ve ** 2) / 2
    twist_var = (vh, vh, vel_std[2] ** 2, -1.0, -1.0, -1.0)

    w = _Writer()
    w.i32(sec)
    w.u32(nanosec)
    w.string(frame_id)
    w.string(child_frame_id)
    w.f64s([est.east_m, est.north_m, -est.down_m,
            float(q[1]), float(q[2]), float(q[3]), float(q[0])])
    w.f64s(_diag6(pose_var))
    w.f64s([float(v_frd[0]), float(-v_frd[1]), float(-v_frd[2]), 0.0, 0.0, 0.0])
    w.f64s(_diag6(twist_var))
    return ENCAPSULATION_CDR_LE + bytes(w.buf)
