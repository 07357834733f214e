"""The channels of a recording and of the live Foxglove view: topic -> encoding and schema.

One table, so the MCAP file and the WebSocket server describe every channel alike:

- ``/pose`` ``foxglove.PoseInFrame``, ``/location`` ``foxglove.LocationFix`` (with its ENU
  covariance), ``/tf`` ``foxglove.FrameTransform`` (``map`` -> ``odom`` -> ``base_link`` ->
  ``imu_link``): protobuf, messages and schemas from foxglove-sdk, so Foxglove draws the pose,
  the frames and the track on a map without a layout;
- ``/odom`` ``nav_msgs/msg/Odometry``: ROS 2 CDR with its ``ros2msg`` definition, the very
  bytes the daemon publishes for zenoh-bridge-ros2dds;
- ``<prefix>/pose`` ``aided_ins.Pose``: JSON with the shipped JSON Schema (the zenoh payload);
  ``<prefix>/status``, ``/set_pose``, ``/clock``: JSON objects;
- ``/samples/imu``, ``/samples/yaw_gyro``, ``/samples/wheels``: the decoded samples in the
  order the fusion thread took them, JSON with a JSON Schema each (:mod:`daemon.sample_codec`);
  replay feeds them to the pipeline;
- ``/raw/<device>`` (``aided-ins.raw``: the bytes one serial read returned) and ``/raw/can``
  (``aided-ins.can``: ``<I`` arbitration id, ``<B`` flags 1 extended, 2 remote, 4 error, ``<B``
  length, the data): the device's own bytes, kept for decoding again with another codec; no
  schema language describes a byte stream, so these two encodings are this project's own,
  documented here and in the README.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache

RAW_ENCODING = "aided-ins.raw"
CAN_ENCODING = "aided-ins.can"

POSE_IN_FRAME = "/pose"
LOCATION = "/location"
FRAMES = "/tf"
ODOMETRY = "/odom"
FOXGLOVE_TOPICS = (POSE_IN_FRAME, LOCATION, FRAMES)


@dataclass(frozen=True, slots=True)
class ChannelSpec:
    message_encoding: str
    schema_name: str = ""
    schema_encoding: str = ""  # "" with no schema
    schema_data: bytes = b""


def _json(name: str, schema: dict[str, object]) -> ChannelSpec:
    return ChannelSpec("json", name, "jsonschema", json.dumps(schema).encode())


@cache
def _foxglove(topic: str) -> ChannelSpec:
    from foxglove.messages import FrameTransform, LocationFix, PoseInFrame

    get_schema = {POSE_IN_FRAME: PoseInFrame.get_schema, LOCATION: LocationFix.get_schema,
                  FRAMES: FrameTransform.get_schema}[topic]
    s = get_schema()
    return ChannelSpec(s.encoding, s.name, s.encoding, bytes(s.data))


def spec_for(topic: str, prefix: str) -> ChannelSpec:
    """How ``topic`` is encoded; ``prefix`` is the zenoh prefix (``truck/nav``)."""
    from daemon.pose_json import POSE_SCHEMA_NAME, pose_schema_text
    from daemon.ros2_cdr import ODOMETRY_MSGDEF, ODOMETRY_TYPE
    from daemon.sample_codec import SAMPLE_SCHEMAS

    if topic == "/raw/can":
        return ChannelSpec(CAN_ENCODING)
    if topic.startswith("/raw/"):
        return ChannelSpec(RAW_ENCODING)
    if topic in SAMPLE_SCHEMAS:
        schema = SAMPLE_SCHEMAS[topic]
        return _json(str(schema["title"]), schema)
    if topic in FOXGLOVE_TOPICS:
        return _foxglove(topic)
    if topic == ODOMETRY:
        return ChannelSpec("cdr", ODOMETRY_TYPE, "ros2msg", ODOMETRY_MSGDEF.encode())
    if topic == f"{prefix}/pose":
        return ChannelSpec("json", POSE_SCHEMA_NAME, "jsonschema",
                           pose_schema_text().encode())
    name = {f"{prefix}/status": "aided_ins.Status", "/set_pose": "aided_ins.SetPose",
            "/clock": "aided_ins.Clock", "/samples": ""}.get(topic, "aided_ins.Object")
    if topic == "/samples":  # recordings before the JSON sample channels (replay reads them)
        return ChannelSpec("aided-ins.samples")
    return _json(name, {"type": "object", "title": name})
