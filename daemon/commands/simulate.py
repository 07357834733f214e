"""``aided-ins simulate --scenario NAME --seed N --out DIR``: write a simulated dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from daemon.cli_types import UsageError, add_duration, add_seed
from daemon.exit_codes import EX_CANTCREAT

if TYPE_CHECKING:
    from fusion.dataset import Dataset, FloatArray

NAME = "simulate"
HELP = "simulate a truck run (ground truth and sensor data with errors) into a dataset directory"

# fusion.sim.SCENARIOS, repeated so that `--help` need not import numpy (a test compares).
_SCENARIOS = ("ntu-loop", "stationary", "straight", "figure-eight", "moving-start",
              "stop-and-go")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Checked in run() rather than by argparse's choices, so that --help needs no numpy.
    parser.add_argument("--scenario", default="ntu-loop", metavar="NAME",
                        help=f"run to simulate: {', '.join(_SCENARIOS)} (default: ntu-loop)")
    add_seed(parser)
    parser.add_argument("--out", type=Path, required=True, help="dataset directory to write")
    add_duration(parser, "simulate S seconds: the length of the stationary scenario (default "
                         "600), the first S seconds of the others, more than their stationary "
                         "span (default: all of it)")
    parser.add_argument("--clean", action="store_true",
                        help="no sensor errors at all (wheels stay tick-quantised)")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def run(args: argparse.Namespace) -> int:
    from daemon.dataset_files import write_dataset
    from daemon.progress import Progress
    from fusion.sim import SCENARIOS, SensorErrors, simulate

    if args.scenario not in SCENARIOS:
        raise UsageError(f"--scenario: unknown scenario {args.scenario!r}; choose one of "
                         f"{', '.join(SCENARIOS)}")
    stationary = args.scenario == "stationary"
    progress = Progress(f"simulate {args.scenario}", 100.0, unit="%", enabled=not args.quiet)
    errors = SensorErrors.none() if args.clean else None
    sim = simulate(args.scenario, seed=args.seed, errors=errors,
                   duration_s=args.duration if stationary else None,
                   progress=lambda fraction: progress.update(90.0 * fraction, "generating"))
    ds = sim.dataset
    if args.duration is not None and not stationary:
        align = ds.meta.alignment_end_s - float(ds.imu[0, 0])
        if args.duration <= align:
            progress.close()
            raise UsageError(f"--duration {args.duration:g}: {args.scenario} stands still for "
                             f"its first {align:g} s (its alignment), so that run would never "
                             f"navigate; give more than {align:g}")
        ds = _first_seconds(ds, args.duration)
    try:
        write_dataset(args.out, ds)
    except OSError as exc:
        progress.close()
        print(f"aided-ins simulate: cannot write {args.out}: {exc.strerror}", file=sys.stderr)
        return EX_CANTCREAT
    progress.update(100.0, "written")
    progress.close()
    print(f"{args.out}: {ds.imu.shape[0]} IMU, {ds.yaw_gyro.shape[0]} yaw-gyro, "
          f"{ds.wheels.shape[0]} wheel samples over {ds.imu[-1, 0]:.1f} s "
          f"(scenario {args.scenario}, seed {args.seed})")
    return 0


def _first_seconds(ds: Dataset, duration_s: float) -> Dataset:
    """The dataset cut at ``duration_s`` s after its first IMU sample (every file alike)."""
    from dataclasses import replace

    end = float(ds.imu[0, 0]) + duration_s

    def keep(a: FloatArray) -> FloatArray:
        return a[a[:, 0] <= end]

    return replace(ds, imu=keep(ds.imu), yaw_gyro=keep(ds.yaw_gyro), wheels=keep(ds.wheels),
                   truth=None if ds.truth is None else keep(ds.truth))
