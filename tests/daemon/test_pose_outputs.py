"""The pose's forms a recording gets from the recorder's thread (``PoseOutputs.recorded``) are
the forms the fusion thread would have made at once: the same Odometry, every Foxglove
message, the IMU's mounting once a second, and unchanged by the poses made after them."""

from __future__ import annotations

import dataclasses
import random

from daemon.channels import FRAMES, LOCATION, ODOMETRY, POSE_IN_FRAME
from daemon.config import config_from_dict
from daemon.pose_outputs import PoseOutputs
from fusion.measurements import Estimate, NavState
from fusion.rotation import euler_quat

POSE_RATE_HZ = 50.0


def _estimates(n: int, seed: int = 3) -> list[Estimate]:
    rng = random.Random(seed)
    names = [f.name for f in dataclasses.fields(Estimate) if f.name not in ("t", "state")]
    out = []
    for i in range(n):
        kw = {k: rng.uniform(-3.0, 3.0) for k in names}
        kw.update({k: abs(v) * 0.1 for k, v in kw.items() if k.startswith("std")})
        kw["qw"], kw["qx"], kw["qy"], kw["qz"] = euler_quat(
            rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-3.0, 3.0))
        out.append(Estimate(t=100.0 + i / POSE_RATE_HZ, state=NavState.NAVIGATING, **kw))
    return out


def _outputs() -> PoseOutputs:
    cfg = config_from_dict({"version": 1, "devices": {"imu": {"mounting_rpy_deg": [0, 0, 90]}}})
    return PoseOutputs.from_config(cfg)


def test_recorded_forms_are_the_fusion_threads_and_stay_so() -> None:
    ests = _estimates(int(3 * POSE_RATE_HZ))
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
