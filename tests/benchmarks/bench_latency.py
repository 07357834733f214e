"""Bench latency at real time: a fake DMARS writing a frame -> the subscriber receiving the pose.

Runs the hardware-in-loop bench (three fake device processes, the daemon, this process as the
zenoh subscriber) at speed 1 on the looping ``ntu-loop`` and prints, per run and as the median
over runs: latency p50 / p99 / max (ms) from the due time of the IMU sample a pose belongs to
until the pose arrives; the daemon's CPU share of one core (user+system over the run); its
resident memory at the start, the end and the peak (sampled every 5 s).

    .venv/bin/python tests/benchmarks/bench_latency.py [--minutes 10] [--runs 1]

The fake writes a frame when a real DMARS-I's would be complete on its 115200 baud line, its
due time plus 1.65 ms (``drivers.fake_base``): latency counts from then, so the fake's own
wake-up lateness (~0.1 ms) is inside the figure, the line time of the frame is not.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from daemon.bench import Bench, BenchOptions
from drivers.fake_dmars import FakeDmars

TICKS = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def _thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds per thread name (the daemon names its threads; zenoh's are many of one)."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / TICKS
    return out


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def one_run(minutes: float, pose_rate_hz: float, mcra: bool, record: bool,
            daemon_args: list[str]) -> dict[str, float]:
    bench = Bench(BenchOptions(scenario="ntu-loop", speed=1.0, loop=True, mcra=mcra,
                               pose_rate_hz=pose_rate_hz, record=record,
                               daemon_args=daemon_args))
    bench.start()
    try:
        assert bench.daemon is not None
        pid = bench.daemon.pid
        # Measure over navigation only (after the 60 s alignment), up to ``minutes``.
        end = time.monotonic() + minutes * 60
        if not bench.wait_for(lambda: bool(bench.poses), 120.0):
            raise RuntimeError("no poses")
        t0 = time.monotonic()
        cpu0 = _cpu_s(pid)
        threads0 = _thread_cpu_s(pid)
        rss = [_rss_mb(pid)]
        while time.monotonic() < end:
            time.sleep(min(5.0, max(0.0, end - time.monotonic())))
            rss.append(_rss_mb(pid))
            elapsed = time.monotonic() - t0
            print(f"  {elapsed:6.0f} s  {len(bench.poses)} poses  rss {rss[-1]:.1f} MB",
                  file=sys.stderr, flush=True)
        span = time.monotonic() - t0
        cpu = (_cpu_s(pid) - cpu0) / span
        threads = {k: 100.0 * (v - threads0.get(k, 0.0)) / span
                   for k, v in _thread_cpu_s(pid).items()}
        received = [r for r in bench.poses if r.t_recv >= t0]
    finally:
        bench.stop()
        bench.cleanup()
    wire_s = FakeDmars(np.zeros((1, 7))).wire_s
    lat = []
    for r in received:
        p = json.loads(r.payload)
        i = round((p["t_mono"] - bench.epoch) * 200.0)
        lat.append(r.t_recv - (bench.epoch + i / 200.0 + wire_s))
    ms = np.asarray(lat) * 1e3
    print("  CPU % of a core by thread: " + ", ".join(
        f"{k} {v:.1f}" for k, v in sorted(threads.items(), key=lambda kv: -kv[1]) if v >= 0.05))
    return {"poses": float(ms.size), "p50_ms": float(np.percentile(ms, 50)),
            "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max()),
            "cpu_percent": 100.0 * cpu, "rss_start_mb": rss[0], "rss_end_mb": rss[-1],
            "rss_max_mb": max(rss)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0,
                    help="wall minutes per run, alignment included (default 10)")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--pose-rate", type=float, default=50.0)
    ap.add_argument("--no-mcra", action="store_true")
    ap.add_argument("--no-record", action="store_true", help="daemon recording off")
    ap.add_argument("--switch-interval", type=float, default=None,
                    help="the daemon's sys.setswitchinterval (s); default the daemon's 0.001")
    args = ap.parse_args()
    extra = ["--switch-interval-s", repr(args.switch_interval)] if args.switch_interval else []
    results = []
    for k in range(args.runs):
        print(f"run {k + 1}/{args.runs}: {args.minutes:g} min at real time", file=sys.stderr)
        r = one_run(args.minutes, args.pose_rate, not args.no_mcra, not args.no_record, extra)
        results.append(r)
        print("  " + "  ".join(f"{key} {v:.2f}" for key, v in r.items()))
    print(f"median of {len(results)} run(s), {args.minutes:g} min each, pose rate "
          f"{args.pose_rate:g} Hz, MCRA {'off' if args.no_mcra else 'on'}, recording "
          f"{'off' if args.no_record else 'on'}, switch interval "
          f"{args.switch_interval or 0.001:g} s:")
    for key in results[0]:
        print(f"  {key:<13} {statistics.median(r[key] for r in results):10.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
