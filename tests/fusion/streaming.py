"""Feed a dataset to a pipeline sample by sample, as a streaming run does (the tests that stop
it part way and look at its state)."""

from __future__ import annotations

from collections.abc import Iterator

from fusion.dataset import Dataset
from fusion.pipeline import Pipeline


def feed(pipe: Pipeline, ds: Dataset) -> Iterator[float]:
    """Each IMU sample in turn, after the aiding samples up to its time (KVH before wheels at
    equal times); yields that IMU sample's time once the pipeline has taken it."""
    events = sorted([(t, 0, i) for i, t in enumerate(ds.yaw_gyro[:, 0])]
                    + [(t, 1, i) for i, t in enumerate(ds.wheels[:, 0])])
    a = 0
    for row in ds.imu:
        while a < len(events) and events[a][0] <= row[0]:
            _, kind, j = events[a]
            if kind:
                pipe.wheels(*ds.wheels[j, :3], True)
            else:
                pipe.yaw_gyro(*ds.yaw_gyro[j, :2], True)
            a += 1
        pipe.imu(*row[:7])
        yield float(row[0])
