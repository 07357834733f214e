"""``aided-ins demo``: the hardware-in-loop bench on the built-in default, end to end.

The truck simulator's ``ntu-loop`` feeds three fake devices, each its own process on a
pseudo-terminal (DMARS-I, KVH DSP-5000, the SLCAN wheel node); the daemon runs as its own
process on their ports; this command subscribes over zenoh, shows progress and status live,
and at the end prints the accuracy of the published poses against the simulator's truth and
writes the figures. ``--speed`` runs the devices faster than real time (default 4: the 5-minute
loop takes about 75 s).

The run must meet :data:`daemon.bench.BOUND` (horizontal error against the distance, errors
inside the published 3 sigma); a run that does not exits 1 with the reason, so the demo is a
check, not only a show.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from daemon.cli_types import add_duration, add_mode, add_seed, number
from daemon.exit_codes import EX_DATAERR, EX_SOFTWARE

EX_INACCURATE = 1  # the run did not meet its accuracy bound

NAME = "demo"
HELP = "run the bench: simulated truck -> fake devices -> daemon -> zenoh -> accuracy vs truth"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--speed", type=number(1.0), default=4.0, metavar="X",
                        help="device time per wall-clock second (default 4; 1 = real time)")
    parser.add_argument("--scenario", default="ntu-loop",
                        help="simulator scenario (default ntu-loop; 'straight' is shorter)")
    add_seed(parser, default=1)
    add_duration(parser, "stop after S seconds of simulated time (default: the whole run)")
    add_mode(parser)
    parser.add_argument("--no-mcra", action="store_true", help="fuse the raw accelerometers")
    parser.add_argument("--pose-rate-hz", type=number(0.0, strictly=True), default=20.0,
                        metavar="HZ",
                        help="published poses per second of device time (default 20)")
    parser.add_argument("--out", type=Path, default=Path("aided-ins-demo"),
                        help="results: poses.csv, truth.csv, metrics.json, figures, logs "
                             "(default ./aided-ins-demo)")
    parser.add_argument("--daemon-delay-s", type=number(0.0), default=0.0, metavar="S",
                        help="start the daemon S simulator seconds after the fakes (a daemon "
                             "that comes up late; default 0: before them)")
    parser.add_argument("--quiet", action="store_true", help="no live progress")


def run(args: argparse.Namespace) -> int:
    from daemon.bench import BOUND, Bench, BenchOptions, verdict, write_results
    from daemon.commands.evaluate import LABELS
    from daemon.progress import Progress

    work = args.out / "bench"
    opts = BenchOptions(scenario=args.scenario, seed=args.seed, speed=args.speed,
                        duration_s=args.duration, pose_rate_hz=args.pose_rate_hz, mode=args.mode,
                        mcra=not args.no_mcra, workdir=work,
                        daemon_delay_s=args.daemon_delay_s)
    bench = Bench(opts)
    print(f"aided-ins demo: {args.scenario} seed {args.seed} at x{args.speed:g}; "
          f"working in {work}", file=sys.stderr)
    try:
        bench.start()
    except (RuntimeError, OSError) as exc:
        print(f"aided-ins demo: {exc}", file=sys.stderr)
        return EX_SOFTWARE
    progress = Progress("demo", bench.end_s, unit="s", enabled=not args.quiet)
    wall_limit = time.monotonic() + bench.end_s / args.speed + 60.0
    rc = None
    try:
        while time.monotonic() < wall_limit:
            time.sleep(0.25)
            poses = bench.poses[-1:] if bench.poses else []
            status = bench.latest_status() or {}
            words = status.get("words", "starting")
            t_sim = bench.sim_now()
            extra = words
            if poses:
                import json

                p = json.loads(poses[0].payload)
                truth = bench.truth_at(bench.sim_time(p))
                err = math.hypot(p["ned_m"][0] - truth[1], p["ned_m"][1] - truth[2])
                extra = f"{words}; horizontal error {err:.2f} m"
            progress.update(max(0.0, min(t_sim, bench.end_s)), extra)
            if t_sim >= bench.end_s + 1.0:
                break
            if bench.daemon is not None and bench.daemon.poll() is not None:
                print(f"\naided-ins demo: the daemon exited ({bench.daemon.returncode}); see "
                      f"{bench.daemon_log}", file=sys.stderr)
                break
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
    finally:
        progress.close()
        rc = bench.stop()
    try:
        values = write_results(bench, args.out)
        inside, failures = verdict(bench, values)
    except (RuntimeError, ValueError) as exc:
        print(f"aided-ins demo: no result: {exc}; see {bench.daemon_log}", file=sys.stderr)
        return EX_DATAERR
    n = len(bench.poses)
    wall = bench.end_s / args.speed
    print(f"\n{n} poses received over zenoh ({n / wall:.1f}/s wall); daemon exit status {rc}")
    print(f"accuracy against truth ({args.scenario}, seed {args.seed}, {args.mode}"
          f"{', no MCRA' if args.no_mcra else ', MCRA'}):")
    for key, label in LABELS.items():
        print(f"  {label:<30} {values[key]:12.4f}")
    print(f"  {'time inside 3 sigma (%)':<30} {100 * inside:12.4f}")
    print(f"figures: {args.out / 'trajectory.png'}, {args.out / 'errors.png'}; "
          f"recording: {bench.recordings}")
    if rc != 0:
        print(f"aided-ins demo: the daemon exited with status {rc}; see {bench.daemon_log}",
              file=sys.stderr)
        return EX_SOFTWARE
    if failures:
        print(f"aided-ins demo: FAILED its bound ({BOUND.describe(args.mode)}): "
              f"{'; '.join(failures)}", file=sys.stderr)
        return EX_INACCURATE
    print(f"within the bound: {BOUND.describe(args.mode)}")
    return 0
