"""``aided-ins replay DIR --out OUT`` end to end, and where its time goes.

Run: ``.venv/bin/python tests/benchmarks/bench_replay_command.py [--runs 5] [--mode extended]``.
Simulates ``ntu-loop`` seed 0 into a dataset directory, then, several times (median):

- the whole command in its own process (wall and CPU time of the child), as a user runs it;
- its start-up alone (the interpreter and the command's imports, in their own process);
- reading the CSVs, fusing and writing ``poses.csv``, each timed in this process with the
  functions the command calls.

Real time is the span of the data over the time taken (the aim: 300x).

``--baseline TREE`` (a checkout with its own ``.venv``, e.g. a worktree of the commit before
issue 12) also runs that tree's command, as its own defaults run it, on ntu-loop seed 0 as its
own simulator writes it, alternately with this tree's, and prints the median of the per-pair
CPU ratios: on a shared virtual machine the CPU time of the same work drifts by a quarter
between minutes, the ratio of neighbouring runs much less.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_STARTUP = ("import daemon.cli, daemon.commands.replay, daemon.dataset_files, daemon.progress, "
            "fusion.replay")


def _child(cmd: list[str], cwd: Path | None = None) -> tuple[float, float]:
    """Wall and CPU seconds of ``cmd`` run as a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=cwd)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--mode", choices=("paper", "extended"), default="extended")
    parser.add_argument("--pose-rate-hz", type=float, default=50.0)
    parser.add_argument("--baseline", type=Path, default=None, metavar="TREE",
                        help="another checkout with its own .venv, run alternately")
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
        baseline: list[str] = []
        if args.baseline is not None:
            python = str(args.baseline / ".venv" / "bin" / "python")
            old_data, old_out = Path(tmp) / "ntu-loop-baseline", Path(tmp) / "out-baseline"
            subprocess.run([python, "-m", "daemon", "simulate", "--scenario", "ntu-loop",
                            "--seed", "0", "--out", str(old_data), "--quiet"], check=True,
                           cwd=args.baseline, stdout=subprocess.DEVNULL)
            baseline = [python, "-m", "daemon", "replay", str(old_data), "--out", str(old_out),
                        "--mode", args.mode, "--quiet"]
            parts["baseline CPU"] = []
            ratios: list[float] = []
        for _ in range(args.runs):
            wall, cpu = _child(command)
            parts["command wall"].append(wall)
            parts["command CPU"].append(cpu)
            if baseline:
                old_cpu = _child(baseline, cwd=args.baseline)[1]
                parts["baseline CPU"].append(old_cpu)
                ratios.append(old_cpu / cpu)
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
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        print("PYTHONDONTWRITEBYTECODE is set: start-up compiles the project's uncompiled "
              "modules from source every run (an editable install caches no bytecode then)")
    for name, values in parts.items():
        med = statistics.median(values)
        print(f"{name:<14} {med:7.3f} s  {span / med:7.1f}x real time")
    if args.baseline is not None:
        print(f"baseline CPU / this tree's command CPU, median of {args.runs} neighbouring "
              f"pairs: {statistics.median(ratios):.2f} (each: "
              f"{', '.join(f'{r:.2f}' for r in ratios)}); the baseline replays its own "
              f"simulator's ntu-loop seed 0 at its own pose rate")


if __name__ == "__main__":
    main()
