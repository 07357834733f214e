"""Faults applied to a simulated run from outside the pipeline: its output arrays edited, as a
failing device or a damaged recording would leave them.

Each fault is a named edit of a :class:`fusion.dataset.Dataset` (the truth is kept whole):

- ``imu-gap-3s``, ``imu-gap-10s``: the IMU silent for that long at speed (its rows deleted);
- ``kvh-spike``: one KVH sample reads 500 °/s (a corrupted line that still parsed);
- ``kvh-dead``, ``wheels-dead``: the KVH, or the wheel node, silent from ``at_s`` on;
- ``wheel-slip``: the left wheel turns 20 % faster than it rolls for 2 s (the simulator's slip
  model, so the encoder counts it as a real wheel would);
- ``kvh-bias-step``: the KVH's bias steps by +20 °/h at ``at_s``.

The moment is the fault's ``at_s`` (simulator time); :func:`fault_time` picks a default for
each scenario where the truck is driving.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fusion.dataset import Dataset

FAULTS = ("imu-gap-3s", "imu-gap-10s", "kvh-spike", "kvh-dead", "wheels-dead", "wheel-slip",
          "kvh-bias-step")

_DEG = math.pi / 180.0

# Default moments (simulator s) per scenario: driving, away from the start and the end.
_AT = {"ntu-loop": {"imu-gap-3s": 100.0, "imu-gap-10s": 100.0, "kvh-spike": 150.0,
                    "kvh-dead": 120.0, "wheels-dead": 120.0, "wheel-slip": 130.0,
                    "kvh-bias-step": 150.0},
       "straight": {"imu-gap-3s": 60.0, "imu-gap-10s": 60.0, "kvh-spike": 80.0,
                    "kvh-dead": 60.0, "wheels-dead": 60.0, "wheel-slip": 70.0,
                    "kvh-bias-step": 60.0}}


@dataclass(frozen=True, slots=True)
class Fault:
    name: str
    at_s: float


def fault_time(scenario: str, name: str) -> float:
    if name not in FAULTS:
        raise ValueError(f"unknown fault {name!r}; choose one of {', '.join(FAULTS)}")
    return _AT.get(scenario, _AT["ntu-loop"])[name]


def slip_episodes(fault: Fault) -> tuple[tuple[float, float, float, str], ...]:
    """The simulator's slip episodes a fault needs (start, duration, ratio, wheel)."""
    if fault.name == "wheel-slip":
        return ((fault.at_s, 2.0, 0.2, "left"),)
    return ()


def apply(dataset: Dataset, fault: Fault) -> Dataset:
    """The run with ``fault`` (``wheel-slip`` is made by the simulator: unchanged here)."""
    at = fault.at_s
    if fault.name.startswith("imu-gap"):
        length = float(fault.name.removeprefix("imu-gap-").removesuffix("s"))
        t = dataset.imu[:, 0]
        return replace(dataset, imu=dataset.imu[(t < at) | (t >= at + length)])
    if fault.name == "kvh-spike":
        yaw = dataset.yaw_gyro.copy()
        i = int(np.searchsorted(yaw[:, 0], at))
        yaw[i, 1] = 500.0 * _DEG
        return replace(dataset, yaw_gyro=yaw)
    if fault.name == "kvh-dead":
        return replace(dataset, yaw_gyro=dataset.yaw_gyro[dataset.yaw_gyro[:, 0] < at])
    if fault.name == "wheels-dead":
        return replace(dataset, wheels=dataset.wheels[dataset.wheels[:, 0] < at])
    if fault.name == "kvh-bias-step":
        yaw = dataset.yaw_gyro.copy()
        yaw[yaw[:, 0] >= at, 1] += 20.0 * _DEG / 3600.0
        return replace(dataset, yaw_gyro=yaw)
    if fault.name == "wheel-slip":
        return dataset
    raise ValueError(f"unknown fault {fault.name!r}; choose one of {', '.join(FAULTS)}")
