"""Replay throughput of the fusion pipeline as a multiple of real time, per configuration.

Wall time and the process's CPU time are both printed: on a shared machine the CPU figure is
the steadier one.

Run: ``.venv/bin/python tests/benchmarks/bench_replay.py [--runs 3] [--seed 0]``. Simulates one
``ntu-loop`` run, then replays it several times per configuration and prints the median.

``--baseline DIR`` compares with another checkout (e.g. ``git worktree add DIR <commit>`` and
its own ``.venv``, installed): the two builds run alternately, one replay each in turn, each in
its own process, and the ratio of the medians is printed (> 1: this tree is faster).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

CONFIGS = (
    ("free INS", "paper", False, True),
    ("paper, no MCRA", "paper", False, False),
    ("paper + MCRA", "paper", True, False),
    ("extended, no MCRA", "extended", False, False),
    ("extended + MCRA", "extended", True, False),
)

# One timed replay per configuration, in whichever checkout runs it (the replay moved from
# fusion.pipeline to fusion.replay), printed as JSON.
_TIMED = """
import json, sys, time
import fusion
from fusion.pipeline import PipelineConfig
try:
    from fusion.replay import replay
except ImportError:
    from fusion.pipeline import replay
from fusion.sim import simulate
ds = simulate("ntu-loop", int(sys.argv[1])).dataset
out = {"compiled": fusion.compiled_modules(), "span": float(ds.imu[-1, 0] - ds.imu[0, 0]),
       "samples": len(ds.imu), "wall": {}, "cpu": {}}
for label, mode, mcra, free in json.loads(sys.argv[2]):
    cfg = PipelineConfig.from_meta(ds.meta, mode, mcra, free)
    t0, c0 = time.perf_counter(), time.process_time()
    replay(ds, cfg)
    out["wall"][label] = time.perf_counter() - t0
    out["cpu"][label] = time.process_time() - c0
print(json.dumps(out))
"""


def _timed(root: Path, seed: int) -> dict[str, object]:
    python = root / ".venv" / "bin" / "python"
    done = subprocess.run([str(python), "-c", _TIMED, str(seed), json.dumps(CONFIGS)],
                          capture_output=True, text=True, cwd=root, check=True)
    result: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def compare(baseline: Path, runs: int, seed: int) -> None:
    here = Path(__file__).resolve().parents[2]
    results: dict[str, list[dict[str, object]]] = {"this tree": [], "baseline": []}
    for i in range(runs):
        for name, root in (("this tree", here), ("baseline", baseline)):
            results[name].append(_timed(root, seed))
        print(f"run {i + 1}/{runs} done", file=sys.stderr)
    first = results["this tree"][0]
    print(f"ntu-loop seed {seed}: {first['span']:.1f} s of data, {first['samples']} IMU "
          f"samples; {runs} alternating runs, medians; baseline {baseline}")
    for name in results:
        print(f"{name}: compiled {', '.join(results[name][0]['compiled']) or 'nothing'}")  # type: ignore[arg-type]
    span = float(first["span"])  # type: ignore[arg-type]
    print(f"{'configuration':<20}{'this tree':>22}{'baseline':>22}{'ratio (CPU)':>14}")
    for label, *_ in CONFIGS:
        cells = []
        cpu = {}
        for name in results:
            walls = [float(r["wall"][label]) for r in results[name]]  # type: ignore[index]
            cpus = [float(r["cpu"][label]) for r in results[name]]  # type: ignore[index]
            cpu[name] = statistics.median(cpus)
            cells.append(f"{span / statistics.median(walls):7.1f}x wall {span / cpu[name]:6.1f}x")
        print(f"{label:<20}{cells[0]:>22}{cells[1]:>22}"
              f"{cpu['baseline'] / cpu['this tree']:>14.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", type=Path, default=None,
                        help="another checkout with its own installed .venv to compare with")
    args = parser.parse_args()
    if args.baseline is not None:
        compare(args.baseline.resolve(), args.runs, args.seed)
        return

    import fusion
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay
    from fusion.sim import simulate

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
