"""``aided-ins fake`` takes the simulator's streams on the daemon side (drivers never import it)."""

from __future__ import annotations

import numpy as np

from daemon.commands.fake import from_simulator


def test_simulator_streams_have_the_fakes_shapes() -> None:
    s = from_simulator("straight", 0)
    assert s.source == "sim:straight"
    assert s.imu.shape[1] == 7 and s.yaw.shape[1] == 2 and s.ticks.shape[1] == 3
    # 200 Hz IMU, 100 Hz aiding sensors, cumulative ticks that grow on a straight drive
    assert abs(np.median(np.diff(s.imu[:, 0])) - 0.005) < 1e-12
    assert abs(np.median(np.diff(s.yaw[:, 0])) - 0.01) < 1e-12
    assert s.ticks[-1, 1] > s.ticks[0, 1] + 1000
