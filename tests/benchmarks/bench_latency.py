"""Bench latency at real time: a fake DMARS writing a frame -> the subscriber receiving the pose.

Runs the hardware-in-loop bench (three fake device processes, the daemon, this process as the
zenoh subscriber) at speed 1 on the looping ``ntu-loop`` and prints, per run and as the median
over runs: latency p50 / p99 / max (ms) from the due time of the IMU sample a pose belongs to
until the pose arrives; the daemon's CPU share of one core (user+system over the run); its
resident memory at the start, the end and the peak (sampled every 5 s).

    .venv/bin/python tests/benchmarks/bench_latency.py [--minutes 10] [--runs 1] [--baseline DIR]

``--baseline DIR`` runs another checkout's bench (``DIR/tests/benchmarks/bench_latency.py`` with
``DIR/.venv``, e.g. a ``git worktree`` of an older commit) at the same time as each run here, on
its own ptys, ports and zenoh endpoints, and prints the ratio of the two daemons' CPU. Run one
after the other, the same build's CPU share moved by ±2 points (of about 14) on this 2-core
machine as its load came and went; run side by side, both daemons see the same load, so the
ratio is the figure to compare builds by.

The fake writes a frame when a real DMARS-I's would be complete on its 115200 baud line, its
due time plus 1.65 ms (``drivers.fake_base``): latency counts from then, so the fake's own
wake-up lateness (~0.1 ms) is inside the figure, the line time of the frame is not.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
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


def _start_baseline(root: Path, args: argparse.Namespace) -> subprocess.Popen[str]:
    """The other checkout's bench, one run with the same options, started now in a session of
    its own (a Ctrl-C here reaches it once, from :func:`_stop_baseline`); its stderr (a line
    every 5 s) is kept and shown when it fails."""
    cmd = [str(root / ".venv/bin/python"), str(root / "tests/benchmarks/bench_latency.py"),
           "--minutes", repr(args.minutes), "--pose-rate", repr(args.pose_rate)]
    cmd += ["--no-mcra"] * args.no_mcra + ["--no-record"] * args.no_record
    if args.switch_interval:
        cmd += ["--switch-interval", repr(args.switch_interval)]
    return subprocess.Popen(cmd, cwd=root, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _stop_baseline(proc: subprocess.Popen[str]) -> None:
    """SIGINT: its ``finally`` stops its daemon and fakes; what is left after 30 s is killed."""
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(30.0)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _baseline_cpu_percent(proc: subprocess.Popen[str], minutes: float) -> float:
    """The other bench's daemon CPU (its median block's line); its per-thread line is printed."""
    try:
        out, err = proc.communicate(timeout=minutes * 60 + 300)
    except subprocess.TimeoutExpired:
        _stop_baseline(proc)
        raise RuntimeError(
            "the other checkout's bench did not finish 5 min after this one") from None
    if proc.returncode != 0:
        tail = "".join(err.splitlines(keepends=True)[-20:])
        raise RuntimeError(f"the other checkout's bench exited {proc.returncode}:\n{out}{tail}")
    lines = [line.strip() for line in out.splitlines()]
    medians = [line.split() for line in lines if line.startswith("cpu_percent")]
    if not medians:
        raise RuntimeError(f"the other checkout's bench printed no cpu_percent:\n{out}")
    for line in lines:
        if line.startswith("CPU % of a core by thread"):
            print("  baseline's " + line)
    return float(medians[-1][-1])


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
    ap.add_argument("--baseline", type=Path, default=None, metavar="DIR",
                    help="another checkout (with its own .venv) whose bench runs beside each "
                         "run here; prints the CPU ratio, this one's over the other's")
    args = ap.parse_args()
    if args.baseline is not None and not (args.baseline / ".venv/bin/python").exists():
        ap.error(f"--baseline {args.baseline}: no .venv/bin/python there (make one with "
                 "'python3 -m venv .venv && .venv/bin/pip install -e .[test]' in it)")
    extra = ["--switch-interval-s", repr(args.switch_interval)] if args.switch_interval else []
    results = []
    for k in range(args.runs):
        print(f"run {k + 1}/{args.runs}: {args.minutes:g} min at real time", file=sys.stderr)
        other = None if args.baseline is None else _start_baseline(args.baseline, args)
        try:
            r = one_run(args.minutes, args.pose_rate, not args.no_mcra, not args.no_record,
                        extra)
        except BaseException:
            if other is not None:
                _stop_baseline(other)
            raise
        if other is not None:
            r["baseline_cpu_percent"] = _baseline_cpu_percent(other, args.minutes)
            r["cpu_ratio"] = r["cpu_percent"] / r["baseline_cpu_percent"]
        results.append(r)
        print("  " + "  ".join(f"{key} {v:.3f}" if key == "cpu_ratio" else f"{key} {v:.2f}"
                               for key, v in r.items()))
    print(f"median of {len(results)} run(s), {args.minutes:g} min each, pose rate "
          f"{args.pose_rate:g} Hz, MCRA {'off' if args.no_mcra else 'on'}, recording "
          f"{'off' if args.no_record else 'on'}, switch interval "
          f"{args.switch_interval or 0.001:g} s:")
    for key in results[0]:
        digits = 3 if key == "cpu_ratio" else 2
        print(f"  {key:<20} {statistics.median(r[key] for r in results):10.{digits}f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
