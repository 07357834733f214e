"""``aided-ins simulate --scenario NAME --seed N --out DIR``: write a simulated dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from daemon.exit_codes import EX_CANTCREAT, EX_USAGE

NAME = "simulate"
HELP = "simulate a truck run (ground truth and sensor data with errors) into a dataset directory"

# fusion.sim.SCENARIOS, repeated so that `--help` need not import numpy (a test compares).
_SCENARIOS = ("ntu-loop", "stationary", "straight", "figure-eight")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Checked in run() rather than by argparse, so a bad name exits 64 (EX_USAGE).
    parser.add_argument("--scenario", default="ntu-loop", metavar="NAME",
                        help=f"run to simulate: {', '.join(_SCENARIOS)} (default: ntu-loop)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--out", type=Path, required=True, help="dataset directory to write")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="length of the stationary scenario in seconds (default 600)")
    parser.add_argument("--clean", action="store_true",
                        help="no sensor errors at all (wheels stay tick-quantised)")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def run(args: argparse.Namespace) -> int:
    from daemon.dataset_files import write_dataset
    from daemon.progress import Progress
    from fusion.sim import SCENARIOS, SensorErrors, simulate

    if args.scenario not in SCENARIOS:
        print(f"aided-ins simulate: unknown scenario {args.scenario!r}; choose one of "
              f"{', '.join(SCENARIOS)}", file=sys.stderr)
        return EX_USAGE
    if args.duration is not None and (args.scenario != "stationary" or args.duration <= 0):
        print("aided-ins simulate: --duration needs --scenario stationary and a positive value",
              file=sys.stderr)
        return EX_USAGE
    progress = Progress(f"simulate {args.scenario}", 100.0, unit="%", enabled=not args.quiet)
    errors = SensorErrors.none() if args.clean else None
    sim = simulate(args.scenario, seed=args.seed, errors=errors, duration_s=args.duration,
                   progress=lambda fraction: progress.update(90.0 * fraction, "generating"))
    try:
        write_dataset(args.out, sim.dataset)
    except OSError as exc:
        progress.close()
        print(f"aided-ins simulate: cannot write {args.out}: {exc.strerror}", file=sys.stderr)
        return EX_CANTCREAT
    progress.update(100.0, "written")
    progress.close()
    ds = sim.dataset
    print(f"{args.out}: {ds.imu.shape[0]} IMU, {ds.yaw_gyro.shape[0]} yaw-gyro, "
          f"{ds.wheels.shape[0]} wheel samples over {ds.imu[-1, 0]:.1f} s "
          f"(scenario {args.scenario}, seed {args.seed})")
    return 0
