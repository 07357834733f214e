"""Per-pose and per-sample cost of what the daemon encodes for publishing and recording.

Prints µs per call, the median of several runs, for:
- ``PoseOutputs.make`` (the fusion thread) with the ROS 2 CDR (``[zenoh.ros2]`` on) and with
  the JSON alone (off);
- ``PoseOutputs.recorded``: the Odometry CDR and the Foxglove messages a recording wants (the
  recorder's thread makes them, or the fusion thread when the live Foxglove view is on);
- ``encode_pose`` alone;
- ``sample_json`` per sample kind (each sample goes to the recording as JSON, encoded in the
  recorder's thread).

At 50 poses and about 400 samples a second, 20 µs per pose or 2.5 µs per sample is 0.1 % of
a core.

    .venv/bin/python tests/benchmarks/bench_pose_forms.py [--runs 5] [--calls 2000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from daemon.config import config_from_dict
from daemon.pose_json import encode_pose
from daemon.pose_outputs import PoseOutputs
from daemon.sample_codec import sample_json
from fusion.measurements import ImuSample, WheelSample, YawGyroSample
from tests.daemon.estimates import varied_estimates


def _us_per_call(fn: Callable[[int], object], calls: int, runs: int) -> float:
    fn(0)  # first-use imports and caches out of the timing
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for i in range(calls):
            fn(i)
        times.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--calls", type=int, default=2000)
    args = ap.parse_args()
    ests = varied_estimates(args.calls, seed=5)
    outputs = PoseOutputs.from_config(config_from_dict({"version": 1}))
    frame = outputs.frame
    forms = [outputs.make(e, i, 1.7e9, 0, ros=False) for i, e in enumerate(ests)]
    rows: list[tuple[str, Callable[[int], object]]] = [
        ("PoseOutputs.make, JSON + ROS 2", lambda i: outputs.make(ests[i], i, 1.7e9, 0)),
        ("PoseOutputs.make, JSON only", lambda i: outputs.make(ests[i], i, 1.7e9, 0,
                                                               ros=False)),
        ("PoseOutputs.recorded", lambda i: outputs.recorded(forms[i])),
        ("encode_pose", lambda i: encode_pose(ests[i], i, 1.7e9, frame, "stationary")),
    ]
    samples = {
        "IMU": ImuSample(1.0, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 5),
        "yaw gyro": YawGyroSample(1.0, 0.0123, True),
        "wheels": WheelSample(1.0, 10.5, 10.25, True, 1234, 1250, 16),
    }
    for kind, s in samples.items():
        rows.append((f"sample_json, {kind}", lambda _i, s=s: sample_json(s)))
    print(f"median of {args.runs} runs x {args.calls} calls, µs per call:")
    for name, fn in rows:
        print(f"  {name:<34} {_us_per_call(fn, args.calls, args.runs):7.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
