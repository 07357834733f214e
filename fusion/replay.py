"""The batch replay of a dataset through the pipeline's public streaming calls.

The same calls in the same order as a streaming run fed in time order (aiding samples before an
IMU sample of the same time, the KVH before the wheels at equal times), so the output is
bit-identical to it. Compiled with mypyc: the calls into the pipeline are native.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math
import struct
from array import array
from collections.abc import Callable

import numpy as np

from fusion.dataset import Dataset, FloatArray
from fusion.pipeline import Pipeline, PipelineConfig

POSE_WIDTH = 19  # the poses.csv columns (POSES_COLUMNS)
_DEG = math.pi / 180.0


def replay(dataset: Dataset, config: PipelineConfig,
           progress: Callable[[float], None] | None = None,
           states: list[tuple[float, str, str]] | None = None) -> tuple[FloatArray, Pipeline]:
    """(n, 19) published poses (POSES_COLUMNS, degrees) and the pipeline (for counters).
    ``progress`` is called now and then with the number of samples fed so far; ``states``, if
    given, gets each change of the poses' state and degraded reason: (time of the first pose
    in it, state, reason)."""
    pipe = Pipeline(config)
    # The last change's state and reason: enum members and the pipeline's constant strings,
    # compared by identity (a pose costs a pointer comparison, not a string comparison).
    last_state: object = None
    last_reason: object = None
    imu, yg, wh = dataset.imu, dataset.yaw_gyro, dataset.wheels
    # Aiding events merged by time (KVH before wheels at equal times), then, for each IMU
    # sample, the aiding events up to its time.
    a_times = np.concatenate([yg[:, 0], wh[:, 0]])
    order = np.argsort(a_times, kind="stable")
    # Columns as lists (a few big lists, not one small list per row: cheaper to build), typed
    # as lists of floats: the compiled loop then reads them natively.
    yt: list[float] = yg[:, 0].tolist()
    yr: list[float] = yg[:, 1].tolist()
    wt: list[float] = wh[:, 0].tolist()
    wl: list[float] = wh[:, 1].tolist()
    wr: list[float] = wh[:, 2].tolist()
    cols: list[list[float]] = imu[:, :7].T.tolist()
    it, iax, iay, iaz, igx, igy, igz = cols
    ny = len(yt)
    events: list[int] = order.tolist()  # < ny: a KVH sample, else wheel sample (index - ny)
    upto: list[int] = np.searchsorted(a_times[order], imu[:, 0], side="right").tolist()
    upto.append(len(events))  # after the last IMU sample: the rest
    # The poses' columns as raw doubles: no Python object per value for the garbage
    # collector to walk. A pose goes in packed (struct): array.extend converts item by item,
    # at three times the cost.
    out = array("d")
    pack = struct.Struct(f"{POSE_WIDTH}d").pack
    step = max(len(it) // 50, 1)
    a = 0
    for i in range(len(it) + 1):
        end = upto[i]
        while a < end:
            j = events[a]
            if j >= ny:
                j -= ny
                pipe.wheels(wt[j], wl[j], wr[j], True)
            else:
                pipe.yaw_gyro(yt[j], yr[j], True)
            a += 1
        if i == len(it):
            break
        p = pipe.imu(it[i], iax[i], iay[i], iaz[i], igx[i], igy[i], igz[i])
        if p is not None:
            if states is not None and (pipe.state is not last_state
                                       or pipe.degraded_reason is not last_reason):
                last_state, last_reason = pipe.state, pipe.degraded_reason
                states.append((p.t, str(pipe.state), pipe.degraded_reason))
            out.frombytes(pack(p.t, p.north_m, p.east_m, p.down_m, p.vn, p.ve, p.vd,
                               p.roll_rad / _DEG, p.pitch_rad / _DEG, p.yaw_rad / _DEG,
                               p.std_north_m, p.std_east_m, p.std_down_m, p.std_vn, p.std_ve,
                               p.std_vd, p.std_roll_rad / _DEG, p.std_pitch_rad / _DEG,
                               p.std_yaw_rad / _DEG))
        if progress is not None and i % step == 0:
            progress(float(i + a))
    if not out:
        return np.empty((0, POSE_WIDTH)), pipe
    return np.frombuffer(out, dtype=np.float64).reshape(-1, POSE_WIDTH).copy(), pipe


def on_grid(poses: FloatArray, rate_hz: float) -> FloatArray:
    """The poses the daemon would publish at ``rate_hz``: the first at or after each tick of a
    fixed grid (0: all of them)."""
    if rate_hz <= 0.0 or poses.shape[0] == 0:
        return poses
    tick = np.floor(poses[:, 0] * rate_hz + 1e-6)
    keep = np.ones(poses.shape[0], dtype=bool)
    keep[1:] = tick[1:] != tick[:-1]
    return poses[keep]
