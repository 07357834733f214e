"""Every form of one published pose, made once: the JSON for zenoh, the ROS 2 CDR for
zenoh-bridge-ros2dds, and the Foxglove messages for the recording and the live view. What
only a recording wants is encoded in the recorder's thread (:meth:`PoseOutputs.recorded`),
from the :class:`PoseViews` the fusion thread fixed: its pose goes out sooner, and the
recorder encodes its batch in one go.

The frames (``map`` -> ``odom`` -> ``base_link`` -> ``imu_link``) come from
:class:`daemon.ros_frames.FrameKeeper`, fed with the announced-correction count, so ``odom``
stays continuous across a ``set_pose`` or a filter reset. Every message of one pose carries the
same stamp: the pose's time on the UTC clock the daemon publishes (``t_mono + utc_offset``),
which is also the recording's log time of the pose.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from types import ModuleType
from typing import TYPE_CHECKING

from daemon.channels import FRAMES, LOCATION, ODOMETRY, POSE_IN_FRAME
from daemon.pose_json import PoseFrame, encode_pose
from daemon.ros2_cdr import odometry_cdr, tf_message_cdr
from daemon.ros_frames import FrameKeeper, FrameNames, Transform, imu_mounting, map_from_base
from fusion.measurements import Estimate

if TYPE_CHECKING:
    from daemon.config import Config


@functools.cache
def foxglove_messages() -> ModuleType:
    """The Foxglove SDK's messages, imported when first asked for (a daemon that neither records
    nor shows the truck live never loads the SDK), then one lookup per pose, not an import.
    The service asks at start when it will need them, so no pose waits for the import."""
    import foxglove.messages

    return foxglove.messages


@dataclass(frozen=True, slots=True)
class PoseViews:
    """What the ROS 2 and Foxglove forms of one pose are made of, fixed in the fusion thread
    (the frames keeper and the mounting's period are its state), so that the forms a recording
    alone wants can be encoded later, in the recorder's thread."""

    est: Estimate
    stamp_s: float  # UTC s of the pose
    stamp_ns: int
    pose: Transform  # map <- base_link
    odom_from_base: Transform
    map_from_odom: Transform
    mounting: bool  # the static imu_link transform goes with this pose


@dataclass(slots=True)
class PoseForms:
    json: bytes  # <prefix>/pose
    views: PoseViews
    odometry: bytes = b""  # nav_msgs/msg/Odometry, CDR (made when asked for: ``ros``)
    tf: bytes = b""  # tf2_msgs/msg/TFMessage, CDR: map -> odom, odom -> base_link


@dataclass(slots=True)
class PoseOutputs:
    frame: PoseFrame
    names: FrameNames
    imu: Transform  # base_link <- imu_link
    keeper: FrameKeeper = field(default_factory=FrameKeeper)
    mounting_period_s: float = 1.0  # the static imu_link transform, this often (pose time)
    _next_mounting_t: float = -math.inf

    @classmethod
    def from_config(cls, cfg: Config) -> PoseOutputs:
        p, r = cfg.initial_pose, cfg.zenoh.ros2
        return cls(PoseFrame(p.latitude_deg, p.longitude_deg, p.height_m),
                   FrameNames(r.map_frame, r.odom_frame, r.base_frame, r.imu_frame),
                   imu_mounting(*cfg.devices.imu.mounting_rpy_deg))

    def make(self, est: Estimate, seq: int, utc_offset_s: float, corrections: int,
             ros: bool = True, start: str = "") -> PoseForms:
        """The JSON of one pose and, with ``ros``, its ROS 2 CDR; the rest from
        :meth:`foxglove` and :meth:`recorded`. Call once per pose, in order: the frames are
        kept here either way, so they are right when asked for."""
        stamp_s = est.t + utc_offset_s
        pose = map_from_base(est)  # map <- base_link, made once for every form
        odom_from_base = self.keeper.update(est, corrections, pose)
        mounting = est.t >= self._next_mounting_t
        if mounting:
            self._next_mounting_t = est.t + self.mounting_period_s
        views = PoseViews(est, stamp_s, round(stamp_s * 1e9), pose, odom_from_base,
                          self.keeper.map_from_odom, mounting)
        forms = PoseForms(encode_pose(est, seq, utc_offset_s, self.frame, start), views)
        if ros:
            forms.odometry = self.odometry(views)
            n = self.names
            forms.tf = tf_message_cdr(stamp_s, [(n.map, n.odom, views.map_from_odom),
                                                (n.odom, n.base, odom_from_base)])
        return forms

    def odometry(self, v: PoseViews) -> bytes:
        return odometry_cdr(v.est, v.stamp_s, v.odom_from_base, v.map_from_odom, self.names,
                            v.pose)

    def recorded(self, forms: PoseForms) -> list[tuple[str, bytes]]:
        """The channels a recording has of a pose beside its JSON: the ROS 2 Odometry, then the
        Foxglove messages. Thread-safe: it reads only ``forms`` and this object's constants."""
        odometry = forms.odometry or self.odometry(forms.views)
        return [(ODOMETRY, odometry), *self.foxglove(forms.views)]

    def foxglove(self, v: PoseViews) -> list[tuple[str, bytes]]:
        """(topic, protobuf) of the pose, its frames and, when due, the IMU's mounting."""
        fm = foxglove_messages()
        FrameTransform, Quaternion, Vector3 = fm.FrameTransform, fm.Quaternion, fm.Vector3
        ts = fm.Timestamp(v.stamp_ns // 1_000_000_000, v.stamp_ns % 1_000_000_000)
        n, est, pose = self.names, v.est, v.pose

        def transform(parent: str, child: str, t: Transform) -> bytes:
            return FrameTransform(
                timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                translation=Vector3(x=t.tx, y=t.ty, z=t.tz),
                rotation=Quaternion(x=t.qx, y=t.qy, z=t.qz, w=t.qw)).encode()

        out = [
            (POSE_IN_FRAME, fm.PoseInFrame(
                timestamp=ts, frame_id=n.map,
                pose=fm.Pose(position=Vector3(x=pose.tx, y=pose.ty, z=pose.tz),
                             orientation=Quaternion(x=pose.qx, y=pose.qy, z=pose.qz,
                                                    w=pose.qw))).encode()),
            (LOCATION, fm.LocationFix(
                timestamp=ts, frame_id=n.base,
                latitude=math.degrees(est.latitude_rad),
                longitude=math.degrees(est.longitude_rad), altitude=est.height_m,
                # East, North, Up, row-major, m² (the estimate's sigmas are per axis).
                position_covariance=[est.std_east_m ** 2, 0.0, 0.0, 0.0, est.std_north_m ** 2,
                                     0.0, 0.0, 0.0, est.std_down_m ** 2],
                position_covariance_type=fm.LocationFixPositionCovarianceType.DiagonalKnown,
                heading=est.yaw_rad % (2.0 * math.pi),
                velocity=Vector3(x=est.ve, y=est.vn, z=-est.vd)).encode()),
            (FRAMES, transform(n.map, n.odom, v.map_from_odom)),
            (FRAMES, transform(n.odom, n.base, v.odom_from_base)),
        ]
        if v.mounting:
            out.append((FRAMES, transform(n.base, n.imu, self.imu)))
        return out
