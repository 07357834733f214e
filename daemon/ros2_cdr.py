"""ROS 2 messages serialised by hand as CDR (XCDR1, little endian): ``nav_msgs/msg/Odometry``
and ``tf2_msgs/msg/TFMessage``, and their ``ros2msg`` definitions for MCAP schemas.

zenoh-bridge-ros2dds forwards a zenoh sample whose payload is the CDR of a ROS 2 message to a
DDS topic, so ROS 2 nodes can take the pose without this project depending on ROS. Frames and
covariances as :mod:`daemon.ros_frames` makes them (REP-103/105).

Layout (offsets after the 4-byte encapsulation header ``00 01 00 00``; CDR aligns every primitive
to its own size, measured from the end of that header)::

    Odometry:  std_msgs/Header header      int32 sec, uint32 nanosec, string frame_id
               string child_frame_id
               PoseWithCovariance pose     Point (3 float64), Quaternion x y z w, float64[36]
               TwistWithCovariance twist   Vector3 linear, Vector3 angular, float64[36]
    TFMessage: uint32 n, then n TransformStamped: Header, string child_frame_id,
               Vector3 translation, Quaternion rotation

A string is a uint32 length counting its terminating NUL, the bytes, the NUL.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Sequence
from typing import Any

from daemon.ros_frames import (
    IDENTITY,
    FrameNames,
    Mat3,
    Transform,
    map_from_base,
    position_cov_enu,
    rate_flu,
    rotation_cov_enu,
    similar,
    twist_linear_cov_flu,
)
from fusion.measurements import Estimate

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"

ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
TF_TYPE = "tf2_msgs/msg/TFMessage"

# The message definitions (ROS 2 .msg syntax) as MCAP's ros2msg schema encoding wants them: the
# top-level type, then each type it uses after a line of '=' and "MSG: <type>".
_DEFS = {
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/TransformStamped": ("std_msgs/Header header\nstring child_frame_id\n"
                                       "geometry_msgs/Transform transform"),
    "geometry_msgs/Transform": ("geometry_msgs/Vector3 translation\n"
                                "geometry_msgs/Quaternion rotation"),
}


def _msgdef(top: str, uses: Sequence[str]) -> str:
    sep = "=" * 80
    return top + "".join(f"\n{sep}\nMSG: {name}\n{_DEFS[name]}" for name in uses) + "\n"


ODOMETRY_MSGDEF = _msgdef(
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
    "geometry_msgs/TwistWithCovariance twist",
    ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
     "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
     "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"])
TF_MSGDEF = _msgdef(
    "geometry_msgs/TransformStamped[] transforms",
    ["geometry_msgs/TransformStamped", "std_msgs/Header", "builtin_interfaces/Time",
     "geometry_msgs/Transform", "geometry_msgs/Vector3", "geometry_msgs/Quaternion"])


class _Layout:
    """One message's CDR layout as a :class:`struct.Struct`: the alignment padding is fixed once
    the frame names are, so a message is one ``pack`` (a pose is published 50 times a second)."""

    __slots__ = ("_fmt", "_size")

    def __init__(self) -> None:
        self._fmt = ["<"]
        self._size = 0

    def _field(self, align: int, code: str, size: int) -> None:
        pad = -self._size % align
        if pad:
            self._fmt.append(f"{pad}x")
        self._fmt.append(code)
        self._size += pad + size

    def i32(self) -> None:
        self._field(4, "i", 4)

    def u32(self) -> None:
        self._field(4, "I", 4)

    def f64s(self, n: int) -> None:
        self._field(8, f"{n}d", 8 * n)

    def string(self, s: str) -> tuple[int, bytes]:
        """A string field; returns its values (the length counts the terminating NUL)."""
        data = s.encode() + b"\0"
        self.u32()
        self._field(1, f"{len(data)}s", len(data))
        return len(data), data

    def done(self) -> struct.Struct:
        return struct.Struct("".join(self._fmt))


@functools.lru_cache(maxsize=16)
def _odometry_layout(frame_id: str, child_frame_id: str) -> tuple[struct.Struct, tuple[Any, ...]]:
    lay = _Layout()
    lay.i32()
    lay.u32()
    strings = (*lay.string(frame_id), *lay.string(child_frame_id))
    lay.f64s(7 + 36 + 6 + 36)  # pose, its covariance, twist, its covariance
    return lay.done(), strings


@functools.lru_cache(maxsize=16)
def _tf_layout(frames: tuple[tuple[str, str], ...]
               ) -> tuple[struct.Struct, tuple[tuple[Any, ...], ...]]:
    lay = _Layout()
    lay.u32()
    strings = []
    for parent, child in frames:
        lay.i32()
        lay.u32()
        strings.append((*lay.string(parent), *lay.string(child)))
        lay.f64s(7)
    return lay.done(), tuple(strings)  # cached: shared by every caller, so immutable


def stamp(unix_s: float) -> tuple[int, int]:
    """``builtin_interfaces/Time`` (sec, nanosec) of a UTC time in s."""
    sec = math.floor(unix_s)
    return sec, min(round((unix_s - sec) * 1e9), 999_999_999)


def _cov6(a: Mat3, b: Mat3) -> tuple[float, ...]:
    """The 6x6 row-major covariance with blocks ``a`` (first three) and ``b``, no cross terms."""
    (a0, a1, a2), (a3, a4, a5), (a6, a7, a8) = a
    (b0, b1, b2), (b3, b4, b5), (b6, b7, b8) = b
    return (a0, a1, a2, 0.0, 0.0, 0.0, a3, a4, a5, 0.0, 0.0, 0.0, a6, a7, a8, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, b0, b1, b2, 0.0, 0.0, 0.0, b3, b4, b5, 0.0, 0.0, 0.0, b6, b7, b8)


_DEFAULT_FRAMES = FrameNames()


def odometry_cdr(est: Estimate, stamp_unix_s: float, odom_from_base: Transform | None = None,
                 map_from_odom: Transform | None = None,
                 frames: FrameNames | None = None,
                 map_pose: Transform | None = None) -> bytes:
    """The CDR of a ``nav_msgs/msg/Odometry`` for ``est`` stamped at ``stamp_unix_s`` (UTC).

    The pose is ``odom_from_base`` (:class:`daemon.ros_frames.FrameKeeper`; default: the
    published pose, ``odom`` = ``map``), its covariance in ``odom``'s axes; the twist is in
    ``base_link``: the body velocity and the measured body rate (bias-corrected), with their
    covariances. ``map_pose``: ``map_from_base(est)`` when the caller has it already.
    """
    names = frames or _DEFAULT_FRAMES
    base = map_pose if map_pose is not None else map_from_base(est)
    pose = odom_from_base if odom_from_base is not None else base
    rot_cov = rotation_cov_enu(est)
    pos_cov, rot_cov_odom = position_cov_enu(est), rot_cov
    if map_from_odom is not None and map_from_odom is not IDENTITY:
        odom_from_map = map_from_odom.inverse().rotation
        pos_cov = similar(odom_from_map, pos_cov)
        rot_cov_odom = similar(odom_from_map, rot_cov)
    # Body-frame velocity for the twist: the rotation base_link <- map is C's transpose.
    c = base.rotation
    ve, vn, vu = est.ve, est.vn, -est.vd
    rate_var = est.std_rate_rad_s ** 2
    layout, strings = _odometry_layout(names.odom, names.base)
    return ENCAPSULATION_CDR_LE + layout.pack(
        *stamp(stamp_unix_s), *strings,
        pose.tx, pose.ty, pose.tz, pose.qx, pose.qy, pose.qz, pose.qw,
        *_cov6(pos_cov, rot_cov_odom),
        c[0][0] * ve + c[1][0] * vn + c[2][0] * vu,
        c[0][1] * ve + c[1][1] * vn + c[2][1] * vu,
        c[0][2] * ve + c[1][2] * vn + c[2][2] * vu,
        *rate_flu(est),
        *_cov6(twist_linear_cov_flu(est, c, rot_cov),
               ((rate_var, 0.0, 0.0), (0.0, rate_var, 0.0), (0.0, 0.0, rate_var))))


def tf_message_cdr(stamp_unix_s: float,
                   transforms: Sequence[tuple[str, str, Transform]]) -> bytes:
    """The CDR of a ``tf2_msgs/msg/TFMessage``: (parent, child, parent <- child) each."""
    sec, nanosec = stamp(stamp_unix_s)
    layout, strings = _tf_layout(tuple((parent, child) for parent, child, _ in transforms))
    values: list[Any] = [len(transforms)]
    for (_, _, t), names in zip(transforms, strings, strict=True):
        values += (sec, nanosec, *names, t.tx, t.ty, t.tz, t.qx, t.qy, t.qz, t.qw)
    return ENCAPSULATION_CDR_LE + layout.pack(*values)
