"""The filter against KVH time stamps that wander, per seed: the perturbation of
``tests/fusion/test_kvh_timing.py`` over several seeds and spans.

Each ``ntu-loop`` run's KVH stamps are made late, from outside the pipeline, by an offset that
wanders over 0..SPAN (a 7 s sine) plus 3 ms of uniform jitter, as receipt stamping through a
batching link does; span 0 is the jitter alone. Per seed and span: the RMS horizontal error,
the worst component's time inside 3 sigma, the KVH samples judged implausible and the resets.

Run: ``.venv/bin/python tests/benchmarks/kvh_stamp_jitter.py [--seeds 3] [--spans 0,0.02,0.06]
[--mode extended] [--jobs 2]``. The filter assumes ``yaw_time_std_s`` (10 ms): a 60 ms span is
six of its sigmas, past what it allows for.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def _one(args: tuple[int, float, str]) -> tuple[int, float, float, float, int, int]:
    seed, span_s, mode = args
    logging.getLogger("fusion").setLevel(logging.ERROR)
    from fusion.metrics import compute_metrics, consistency
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay
    from fusion.sim import simulate

    ds = simulate("ntu-loop", seed).dataset
    y = ds.yaw_gyro.copy()
    t = y[:, 0]
    rng = np.random.default_rng(100 + seed)
    late = span_s * (0.5 + 0.5 * np.sin(2.0 * math.pi * t / 7.0)) + rng.uniform(0, 0.003, len(t))
    y[:, 0] = np.maximum.accumulate(t + late + np.arange(len(t)) * 1e-9)
    ds = dataclasses.replace(ds, yaw_gyro=y)
    poses, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, mode))
    m = compute_metrics(poses, ds.truth)
    inside = min(consistency(poses, ds.truth).values())
    c = pipe.counters
    return seed, span_s, m.rms_horizontal_m, 100.0 * inside, c.yaw_implausible, c.resets


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--spans", default="0,0.02,0.06", help="offset spans (s), comma-separated")
    ap.add_argument("--mode", default="extended", choices=("paper", "extended"))
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    spans = [float(s) for s in args.spans.split(",")]
    work = [(seed, span, args.mode) for span in spans for seed in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        rows = list(pool.map(_one, work))
    print(f"ntu-loop, {args.mode} + MCRA, KVH stamps late by 0..span (7 s sine) + 3 ms jitter")
    print(f"{'span ms':>8} {'seed':>5} {'rms m':>8} {'in 3σ %':>8} {'implausible':>12} "
          f"{'resets':>7}")
    for seed, span, rms, inside, implausible, resets in rows:
        print(f"{1e3 * span:8.0f} {seed:5d} {rms:8.3f} {inside:8.2f} {implausible:12d} "
              f"{resets:7d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
