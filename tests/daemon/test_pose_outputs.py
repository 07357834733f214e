"""The pose's forms a recording gets from the recorder's thread (``PoseOutputs.recorded``) are
the forms the fusion thread would have made at once: the same Odometry, every Foxglove
message, the IMU's mounting once a second, and unchanged by the poses made after them."""

from __future__ import annotations

from daemon.channels import FRAMES, LOCATION, ODOMETRY, POSE_IN_FRAME
from daemon.config import config_from_dict
from daemon.pose_outputs import PoseOutputs
from tests.daemon.estimates import varied_estimates

POSE_RATE_HZ = 50.0


def _outputs() -> PoseOutputs:
    cfg = config_from_dict({"version": 1, "devices": {"imu": {"mounting_rpy_deg": [0, 0, 90]}}})
    return PoseOutputs.from_config(cfg)


def test_recorded_forms_are_the_fusion_threads_and_stay_so() -> None:
    ests = varied_estimates(int(3 * POSE_RATE_HZ), seed=3, rate_hz=POSE_RATE_HZ)
    corrections = [0 if i < 70 else 1 for i in range(len(ests))]  # a set_pose at pose 70
    eager, later = _outputs(), _outputs()
    made_at_once, kept = [], []
    for i, (est, c) in enumerate(zip(ests, corrections, strict=True)):
        forms = eager.make(est, i, 1.7e9, c, ros=True)
        made_at_once.append([(ODOMETRY, forms.odometry), *eager.foxglove(forms.views)])
        kept.append(later.make(est, i, 1.7e9, c, ros=False))
    # Encoded only now, after every later pose was made (as the writer thread may).
    recorded = [later.recorded(forms) for forms in kept]
    assert recorded == made_at_once
    assert all(forms.odometry == b"" and forms.tf == b"" for forms in kept)
    topics = [[topic for topic, _ in r] for r in recorded]
    assert {tuple(t[:5]) for t in topics} == {(ODOMETRY, POSE_IN_FRAME, LOCATION, FRAMES,
                                               FRAMES)}
    mounting = [i for i, r in enumerate(recorded) if len(r) == 6]
    assert mounting == [0, 50, 100]  # base_link -> imu_link once a second of pose time
    assert all(topics[i][5] == FRAMES and b"imu_link" in recorded[i][5][1] for i in mounting)
    # The set_pose moved map -> odom at pose 70; the views kept before it still say where it was.
    map_odom = [forms.views.map_from_odom for forms in kept]
    assert map_odom[69] == map_odom[0] and map_odom[70] != map_odom[69]
