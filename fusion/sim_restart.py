"""A daemon restart, offline: the saved state, the time the daemon is down, the restart.

The twin of the bench's ``parked-restart`` and ``moving-restart`` (where the daemon is really
killed with SIGKILL and started again): a pipeline fed a simulated run saves its state once a
second of data (as the daemon does, ``daemon.state_store``), is dropped at ``kill_s``, and a
new pipeline takes the last saved state as its prior and the data from ``kill_s + down_s`` on.
The encoders' raw counters come from the simulator (``SimRun.wheel_ticks``), as the CAN frames
would carry them.
"""

from __future__ import annotations

import math

import numpy as np

from fusion.dataset import FloatArray
from fusion.navstate import Prior, SavedState
from fusion.pipeline import Pipeline, PipelineConfig
from fusion.pose import Pose
from fusion.sim import SimRun

TICK_MODULUS = 1 << 16  # the default DBC's 16-bit counters

RESTARTS = {"parked-restart": ("stop-and-go", 186.0), "moving-restart": ("ntu-loop", 150.0)}


def _feed(pipe: Pipeline, run: SimRun, t0: float, t1: float, out: list[list[float]],
          save_every_s: float | None) -> SavedState | None:
    """Feed the run's samples with ``t0 <= t < t1`` in time order; collect the poses; the last
    state saved (every ``save_every_s`` of data) before ``t1``."""
    ds = run.dataset
    events: list[tuple[float, int, list[float]]] = []
    for kind, arr in ((0, ds.yaw_gyro), (1, ds.wheels), (2, ds.imu)):
        sel = arr[(arr[:, 0] >= t0) & (arr[:, 0] < t1)]
        events.extend((r[0], kind, r) for r in sel.tolist())
    events.sort(key=lambda e: (e[0], e[1]))
    ticks = run.wheel_ticks
    saved: SavedState | None = None
    next_save = -math.inf
    for t, kind, r in events:
        if kind == 0:
            pipe.yaw_gyro(r[0], r[1], True)
        elif kind == 1:
            i = int(np.searchsorted(ticks[:, 0], t))
            lt, rt = (int(v) % TICK_MODULUS for v in ticks[min(i, len(ticks) - 1), 1:3])
            pipe.wheels(r[0], r[1], r[2], True, lt, rt, TICK_MODULUS)
        else:
            pose = pipe.imu(r[0], r[1], r[2], r[3], r[4], r[5], r[6])
            if pose is not None:
                out.append(_row(pose))
                if save_every_s is not None and t >= next_save:
                    saved = pipe.snapshot(t) or saved
                    next_save = t + save_every_s
    return saved


def _row(p: Pose) -> list[float]:
    return p.row()


def replay_with_restart(run: SimRun, config: PipelineConfig, kill_s: float, down_s: float,
                        save_every_s: float = 1.0) -> tuple[FloatArray, Pipeline, Pipeline]:
    """(poses of both lives, POSES_COLUMNS; the pipeline before the kill; the one after)."""
    rows: list[list[float]] = []
    first = Pipeline(config)
    saved = _feed(first, run, -math.inf, kill_s, rows, save_every_s)
    back = kill_s + down_s
    prior = None
    if saved is not None:
        t_next = float(run.dataset.imu[np.searchsorted(run.dataset.imu[:, 0], back), 0])
        prior = Prior(saved, t_next - saved.t)
    second = Pipeline(config, prior=prior)
    _feed(second, run, back, math.inf, rows, None)
    return np.array(rows).reshape(-1, 19), first, second
