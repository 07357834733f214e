"""``aided-ins replay DIR --out OUT`` end to end, and where its time goes.

Run: ``.venv/bin/python tests/benchmarks/bench_replay_command.py [--runs 5] [--mode extended]``.
Simulates ``ntu-loop`` seed 0 into a dataset directory, then, several times (median):

- the whole command in its own process (wall and CPU time of the child), as a user runs it;
- its start-up alone (the interpreter and the command's imports, in their own process);
- reading the CSVs, fusing and writing ``poses.csv``, each timed in this process with the
  functions the command calls.

Real time is the span of the data over the time taken (the aim: 300x).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_STARTUP = ("import daemon.cli, daemon.commands.replay, daemon.dataset_files, daemon.progress, "
            "fusion.replay")


def _child(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds of ``cmd`` run as a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--mode", choices=("paper", "extended"), default="extended")
    parser.add_argument("--pose-rate-hz", type=float, default=50.0)
    args = parser.parse_args()

    from daemon.dataset_files import read_dataset, write_csv, write_dataset
    from fusion.dataset import POSES_COLUMNS
    from fusion.pipeline import PipelineConfig
    from fusion.replay import on_grid, replay
    from fusion.sim import simulate

    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp:
        data, out = Path(tmp) / "ntu-loop", Path(tmp) / "out"
        out.mkdir()
        write_dataset(data, simulate("ntu-loop", 0).dataset)
        span = float(read_dataset(data).imu[-1, 0])
        command = [sys.executable, "-m", "daemon", "replay", str(data), "--out", str(out),
                   "--mode", args.mode, "--pose-rate-hz", repr(args.pose_rate_hz), "--quiet"]
        parts: dict[str, list[float]] = {k: [] for k in (
            "command wall", "command CPU", "start-up", "read", "fuse", "write")}
        for _ in range(args.runs):
            wall, cpu = _child(command)
            parts["command wall"].append(wall)
            parts["command CPU"].append(cpu)
            parts["start-up"].append(_child([sys.executable, "-c", _STARTUP])[1])
            c0 = time.process_time()
            ds = read_dataset(data, truth=False)
            c1 = time.process_time()
            poses, _ = replay(ds, PipelineConfig.from_meta(ds.meta, args.mode))
            c2 = time.process_time()
            write_csv(out / "poses.csv", POSES_COLUMNS, on_grid(poses, args.pose_rate_hz))
            c3 = time.process_time()
            parts["read"].append(c1 - c0)
            parts["fuse"].append(c2 - c1)
            parts["write"].append(c3 - c2)
    print(f"ntu-loop seed 0, {span:.1f} s of data, mode {args.mode}, poses.csv at "
          f"{args.pose_rate_hz:g} Hz; median of {args.runs} runs (CPU s unless wall)")
    for name, values in parts.items():
        med = statistics.median(values)
        print(f"{name:<14} {med:7.3f} s  {span / med:7.1f}x real time")


if __name__ == "__main__":
    main()
