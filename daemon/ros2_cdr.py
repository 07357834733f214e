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

import math
import struct
from collections.abc import Sequence

from daemon.ros_frames import (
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

    def f64s(self, values: Sequence[float]) -> None:
        self._align(8)
        self.buf.extend(struct.pack(f"<{len(values)}d", *values))

    def string(self, s: str) -> None:
        data = s.encode() + b"\0"
        self.u32(len(data))
        self.buf.extend(data)

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        self.i32(sec)
        self.u32(nanosec)
        self.string(frame_id)

    def done(self) -> bytes:
        return ENCAPSULATION_CDR_LE + bytes(self.buf)


def stamp(unix_s: float) -> tuple[int, int]:
    """``builtin_interfaces/Time`` (sec, nanosec) of a UTC time in s."""
    sec = math.floor(unix_s)
    return sec, min(round((unix_s - sec) * 1e9), 999_999_999)


def _cov6(a: Mat3, b: Mat3) -> list[float]:
    """The 6x6 row-major covariance with blocks ``a`` (first three) and ``b``, no cross terms."""
    cov = [0.0] * 36
    for i in range(3):
        for j in range(3):
            cov[6 * i + j] = a[i][j]
            cov[6 * (i + 3) + j + 3] = b[i][j]
    return cov


def odometry_cdr(est: Estimate, stamp_unix_s: float, odom_from_base: Transform | None = None,
                 map_from_odom: Transform | None = None,
                 frames: FrameNames | None = None) -> bytes:
    """The CDR of a ``nav_msgs/msg/Odometry`` for ``est`` stamped at ``stamp_unix_s`` (UTC).

    The pose is ``odom_from_base`` (:class:`daemon.ros_frames.FrameKeeper`; default: the
    published pose, ``odom`` = ``map``), its covariance in ``odom``'s axes; the twist is in
    ``base_link``: the body velocity and the measured body rate (bias-corrected), with their
    covariances.
    """
    names = frames or FrameNames()
    pose = odom_from_base if odom_from_base is not None else map_from_base(est)
    odom_from_map = (map_from_odom.inverse().rotation if map_from_odom is not None
                     else ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
    pose_cov = _cov6(similar(odom_from_map, position_cov_enu(est)),
                     similar(odom_from_map, rotation_cov_enu(est)))
    # Body-frame velocity for the twist: the rotation base_link <- map is C's transpose.
    c = map_from_base(est).rotation
    v = (est.ve, est.vn, -est.vd)
    v_flu = tuple(c[0][i] * v[0] + c[1][i] * v[1] + c[2][i] * v[2] for i in range(3))
    rate_var = est.std_rate_rad_s ** 2
    twist_cov = _cov6(twist_linear_cov_flu(est),
                      ((rate_var, 0.0, 0.0), (0.0, rate_var, 0.0), (0.0, 0.0, rate_var)))

    w = _Writer()
    w.header(*stamp(stamp_unix_s), names.odom)
    w.string(names.base)
    w.f64s([pose.tx, pose.ty, pose.tz, pose.qx, pose.qy, pose.qz, pose.qw])
    w.f64s(pose_cov)
    w.f64s([*v_flu, *rate_flu(est)])
    w.f64s(twist_cov)
    return w.done()


def tf_message_cdr(stamp_unix_s: float,
                   transforms: Sequence[tuple[str, str, Transform]]) -> bytes:
    """The CDR of a ``tf2_msgs/msg/TFMessage``: (parent, child, parent <- child) each."""
    sec, nanosec = stamp(stamp_unix_s)
    w = _Writer()
    w.u32(len(transforms))
    for parent, child, t in transforms:
        w.header(sec, nanosec, parent)
        w.string(child)
        w.f64s([t.tx, t.ty, t.tz, t.qx, t.qy, t.qz, t.qw])
    return w.done()
