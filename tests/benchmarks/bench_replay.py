"""Replay throughput of the fusion pipeline as a multiple of real time, per configuration.

Wall time and the process's CPU time are both printed: on a shared machine the CPU figure is
the steadier one.

Run: ``.venv/bin/python tests/benchmarks/bench_replay.py [--runs 3] [--seed 0]``. Simulates one
``ntu-loop`` run, then replays it several times per configuration and prints the median.
"""

from __future__ import annotations

import argparse
import statistics
import time

import fusion
from fusion.pipeline import PipelineConfig, replay
from fusion.sim import simulate

CONFIGS = (
    ("free INS", "paper", False, True),
    ("paper, no MCRA", "paper", False, False),
    ("paper + MCRA", "paper", True, False),
    ("extended, no MCRA", "extended", False, False),
    ("extended + MCRA", "extended", True, False),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    ds = simulate("ntu-loop", args.seed).dataset
    span = float(ds.imu[-1, 0] - ds.imu[0, 0])
    print(f"ntu-loop seed {args.seed}: {span:.1f} s of data, {len(ds.imu)} IMU samples, "
          f"median of {args.runs} runs")
    print("compiled (mypyc):", ", ".join(fusion.compiled_modules()) or "nothing")
    for label, mode, mcra, free in CONFIGS:
        times, cpu = [], []
        for _ in range(args.runs):
            cfg = PipelineConfig.from_meta(ds.meta, mode, mcra, free)
            t0, c0 = time.perf_counter(), time.process_time()
            replay(ds, cfg)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        med, med_cpu = statistics.median(times), statistics.median(cpu)
        print(f"{label:<20} {med:7.3f} s wall  {span / med:7.1f}x real time  "
              f"(CPU {med_cpu:6.3f} s, {span / med_cpu:6.1f}x)  "
              f"{1e6 * med / len(ds.imu):6.1f} us per IMU sample")


if __name__ == "__main__":
    main()
