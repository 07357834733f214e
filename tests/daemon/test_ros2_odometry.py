"""The ROS 2 forms of the published pose, decoded with rosbags (an independent CDR reader):
frames, the twist's angular velocity (the IMU's bias-corrected rate in FLU), covariances in the
frames ROS defines, and ``odom`` continuous across a ``set_pose`` (the jump goes into
``map`` -> ``odom``, REP-105).

The poses come from the daemon's own fusion-thread logic (NavCore) on a simulated drive with
turns, fed sample by sample as the service feeds it, and :class:`daemon.pose_outputs.PoseOutputs`
makes the messages the service publishes."""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from daemon.bench import Bench, BenchOptions
from daemon.config import config_from_dict
from daemon.messages import SetPose
from daemon.navcore import make_core
from daemon.pose_outputs import PoseOutputs
from daemon.ros2_cdr import ODOMETRY_MSGDEF, ODOMETRY_TYPE, TF_MSGDEF, TF_TYPE
from daemon.ros_frames import FrameKeeper, Transform, map_from_base
from fusion.measurements import Estimate, ImuSample, WheelSample, YawGyroSample

rosbags = pytest.importorskip("rosbags", reason="rosbags decodes the CDR independently")
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TYPES = get_typestore(Stores.ROS2_HUMBLE)
SET_POSE_T = 90.0  # s of simulated time: driving by then (alignment ends near 60 s)
END_T = 100.0


def _samples(ds: Any) -> list[ImuSample | YawGyroSample | WheelSample]:
    """The dataset in time order as the service would take it (aiding before IMU at ties)."""
    events: list[tuple[float, int, Any]] = []
    for row in ds.imu[ds.imu[:, 0] <= END_T]:
        events.append((row[0], 2, ImuSample(*map(float, row[:7]))))
    for row in ds.yaw_gyro[ds.yaw_gyro[:, 0] <= END_T]:
        events.append((row[0], 0, YawGyroSample(float(row[0]), float(row[1]))))
    for row in ds.wheels[ds.wheels[:, 0] <= END_T]:
        events.append((row[0], 1, WheelSample(float(row[0]), float(row[1]), float(row[2]))))
    events.sort(key=lambda e: (e[0], e[1]))
    return [e[2] for e in events]


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    bench = Bench(BenchOptions(scenario="ntu-loop", seed=1, mcra=False, pose_rate_hz=20.0,
                               workdir=tmp_path_factory.mktemp("sim")))
    bench.simulate()
    cfg = config_from_dict(bench.config_dict())
    core = make_core(cfg)
    outputs = PoseOutputs.from_config(cfg)
    from fusion.sim import simulate

    ds = simulate("ntu-loop", 1).dataset
    got: list[tuple[Estimate, Any, Any, int]] = []
    jumped_at = None
    for s in _samples(ds):
        if jumped_at is None and isinstance(s, ImuSample) and s.t >= SET_POSE_T:
            last = core.last_estimate
            assert last is not None
            # 10 m north and 20 degrees of heading: what a fleet operator's correction does.
            core.set_pose(SetPose(latitude_deg=math.degrees(last.latitude_rad) + 10 / 111_000,
                                  heading_deg=math.degrees(last.yaw_rad) + 20.0))
            jumped_at = len(got)
        for est in core.push(s):
            forms = outputs.make(est, len(got), 1.7e9, core.corrections)
            got.append((est, TYPES.deserialize_cdr(forms.odometry, ODOMETRY_TYPE),
                        TYPES.deserialize_cdr(forms.tf, TF_TYPE), core.corrections))
    assert jumped_at is not None and len(got) > jumped_at + 100
    return {"poses": got, "jump": jumped_at, "truth": ds.truth, "outputs": outputs}


def test_frames_and_stamps(drive: dict[str, Any]) -> None:
    est, odom, tf, _ = drive["poses"][-1]
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "base_link"
    stamp = odom.header.stamp.sec + odom.header.stamp.nanosec * 1e-9
    assert stamp == pytest.approx(est.t + 1.7e9, abs=1e-6)
    assert [(t.header.frame_id, t.child_frame_id) for t in tf.transforms] == [
        ("map", "odom"), ("odom", "base_link")]
    assert tf.transforms[1].header.stamp == odom.header.stamp


def test_twist_is_the_measured_body_rate_in_flu(drive: dict[str, Any]) -> None:
    poses = drive["poses"]
    turning = 0
    for est, odom, _, _ in poses:
        w = odom.twist.twist.angular
        # FRD -> FLU: x stays, y and z change sign; the very rate the estimate carries.
        assert (w.x, w.y, w.z) == (est.rate_x_rad_s, -est.rate_y_rad_s, -est.rate_z_rad_s)
        cov = np.asarray(odom.twist.covariance).reshape(6, 6)
        assert cov[3, 3] == cov[4, 4] == cov[5, 5] == est.std_rate_rad_s ** 2 > 0
        turning += abs(w.z) > math.radians(2.0)
    assert turning > 20, "the drive never turned: the test would not see the rate"
    # Against the truth: the yaw rate (about down, NED) is minus the FLU z rate.
    truth = drive["truth"]
    t = np.array([p[0].t for p in poses])
    yaw = np.unwrap(np.radians(np.interp(t, truth[:, 0], truth[:, 9])))
    truth_rate = np.gradient(yaw, t)
    wz = np.array([p[1].twist.twist.angular.z for p in poses])
    moving = np.array([math.hypot(p[0].vn, p[0].ve) > 1.0 for p in poses])
    err = wz[moving] + truth_rate[moving]
    assert np.sqrt(np.mean(err ** 2)) < math.radians(1.0)


def test_odom_is_continuous_across_set_pose_and_map_takes_the_jump(
        drive: dict[str, Any]) -> None:
    poses, k = drive["poses"], drive["jump"]
    (e0, o0, tf0, c0), (e1, o1, tf1, c1) = poses[k - 1], poses[k]
    assert c1 == c0 + 1  # the correction was announced
    # The published (map) pose jumped by about 10 m and 20 degrees...
    jump_m = math.hypot(e1.north_m - e0.north_m, e1.east_m - e0.east_m)
    dt = e1.t - e0.t
    assert jump_m > 8.0
    assert abs(math.degrees(math.remainder(e1.yaw_rad - e0.yaw_rad, math.tau))) > 15.0
    # ...odom moved only as far as the truck drove in that step.
    p0, p1 = o0.pose.pose.position, o1.pose.pose.position
    step = math.dist((p0.x, p0.y, p0.z), (p1.x, p1.y, p1.z))
    speed = math.hypot(e0.vn, e0.ve)
    assert step == pytest.approx(speed * dt, abs=0.05)
    q0, q1 = o0.pose.pose.orientation, o1.pose.pose.orientation
    turn = 2 * math.acos(min(1.0, abs(q0.w * q1.w + q0.x * q1.x + q0.y * q1.y + q0.z * q1.z)))
    assert turn < math.radians(1.0)
    # map -> odom took it: map <- odom <- base_link is the published pose again.
    m = tf1.transforms[0].transform
    map_odom = Transform(m.translation.x, m.translation.y, m.translation.z,
                         m.rotation.w, m.rotation.x, m.rotation.y, m.rotation.z)
    b = o1.pose.pose
    odom_base = Transform(b.position.x, b.position.y, b.position.z, b.orientation.w,
                          b.orientation.x, b.orientation.y, b.orientation.z)
    composed, published = map_odom.then(odom_base), map_from_base(e1)
    assert math.dist(composed.translation, published.translation) < 1e-6
    assert abs(composed.qw * published.qw + composed.qx * published.qx
               + composed.qy * published.qy + composed.qz * published.qz) > 1 - 1e-12
    before = tf0.transforms[0].transform.translation
    assert math.hypot(m.translation.x - before.x, m.translation.y - before.y) > 8.0
    # And everywhere else odom moves smoothly (no other jump over the whole drive).
    for (ea, oa, _, _), (eb, ob, _, _) in itertools.pairwise(poses):
        pa, pb = oa.pose.pose.position, ob.pose.pose.position
        limit = max(math.hypot(ea.vn, ea.ve), math.hypot(eb.vn, eb.ve)) * (eb.t - ea.t) + 0.05
        assert math.dist((pa.x, pa.y), (pb.x, pb.y)) <= limit


def test_covariances_in_the_frames_ros_defines(drive: dict[str, Any]) -> None:
    est, odom, _, _ = drive["poses"][drive["jump"] + 50]
    keeper: FrameKeeper = drive["outputs"].keeper
    cov = np.asarray(odom.pose.covariance).reshape(6, 6)
    # Position: ENU variances turned into odom's axes (odom is map turned by the correction).
    r = np.asarray(keeper.map_from_odom.inverse().rotation)
    enu = np.diag([est.std_east_m ** 2, est.std_north_m ** 2, est.std_down_m ** 2])
    np.testing.assert_allclose(cov[:3, :3], r @ enu @ r.T, rtol=1e-9, atol=1e-15)
    # Rotation about odom's fixed axes: the yaw sigma sits on z, not on a body axis, and the
    # trace is the sum of the three Euler variances (a rotation keeps it).
    rot = cov[3:, 3:]
    assert np.trace(rot) == pytest.approx(est.std_roll_rad ** 2 + est.std_pitch_rad ** 2
                                          + est.std_yaw_rad ** 2, rel=1e-9)
    np.testing.assert_allclose(rot, rot.T, atol=1e-18)
    assert np.all(np.linalg.eigvalsh(rot) > -1e-18)
    assert cov[0, 3] == cov[2, 5] == 0.0
    # Twist in base_link: the lateral velocity's variance includes the heading's at speed.
    tw = np.asarray(odom.twist.covariance).reshape(6, 6)
    speed = math.hypot(est.vn, est.ve)
    assert speed > 1.0
    assert tw[1, 1] >= (speed * est.std_yaw_rad) ** 2 * 0.9


def test_schema_texts_parse_as_the_ros_definitions() -> None:
    from rosbags.typesys import get_types_from_msg

    for text, name in ((ODOMETRY_MSGDEF, ODOMETRY_TYPE), (TF_MSGDEF, TF_TYPE)):
        top = text.split("\n" + "=" * 80)[0]
        types = get_types_from_msg(top, name)
        assert name in types
        fields = [f[0] for f in types[name][1]]
        assert fields == [f[0] for f in TYPES.fielddefs[name][1]]


def test_keys_for_zenoh_bridge_ros2dds(tmp_path: Path) -> None:
    from daemon.zenoh_config import ros2_keys

    cfg = config_from_dict({"version": 1, "zenoh": {"ros2": {"enabled": True}}})
    assert ros2_keys(cfg.zenoh) == ["odom", "tf"]
    cfg = config_from_dict({"version": 1, "zenoh": {"ros2": {
        "enabled": True, "namespace": "/fleet/truck7", "odom_topic": "/nav/odom"}}})
    assert ros2_keys(cfg.zenoh) == ["fleet/truck7/nav/odom", "fleet/truck7/tf"]
    assert ros2_keys(config_from_dict({"version": 1}).zenoh) == []
