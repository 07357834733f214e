"""Simulator speed: generating each scenario, and writing ntu-loop's dataset directory.

Run: ``.venv/bin/python tests/benchmarks/bench_sim.py`` (median of several runs).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from daemon.dataset_files import write_dataset
from fusion.sim import SensorErrors, simulate

RUNS = 5


def _median_s(work: Callable[[], object]) -> float:
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    print(f"median of {RUNS} runs")
    for scenario in ("ntu-loop", "straight", "stationary"):
        run = simulate(scenario)
        n = run.dataset.imu.shape[0]
        seconds = _median_s(lambda s=scenario: simulate(s, seed=1))  # type: ignore[misc]
        print(f"simulate {scenario:<10} {n:7d} IMU samples ({run.dataset.imu[-1, 0]:6.1f} s): "
              f"{seconds:6.3f} s  ({n / seconds / 1e3:6.0f} k samples/s)")
    clean = _median_s(lambda: simulate("ntu-loop", errors=SensorErrors.none()))
    print(f"simulate ntu-loop, no errors: {clean:6.3f} s")
    run = simulate("ntu-loop")
    with tempfile.TemporaryDirectory() as tmp:
        write = _median_s(lambda: write_dataset(Path(tmp) / "ntu", run.dataset))
    print(f"write_dataset ntu-loop (CSV, 17 digits): {write:6.3f} s")


if __name__ == "__main__":
    main()
