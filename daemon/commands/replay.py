"""``aided-ins replay DIR --out OUT``: run the fusion pipeline over a dataset directory."""

from __future__ import annotations

import argparse
import gc
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from daemon.cli_types import add_mode, number
from daemon.exit_codes import EX_CANTCREAT, EX_DATAERR, EX_USAGE

if TYPE_CHECKING:
    from fusion.dataset import FloatArray

NAME = "replay"
HELP = "replay a dataset directory through the fusion pipeline and write OUT/poses.csv"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, metavar="DIR",
                        help="dataset directory, or a daemon recording (FILE.mcap or a "
                             "directory of them)")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT",
                        help="output directory (poses.csv, counters.json and status.json: "
                             "how navigation started, each aiding source's tests, biases)")
    add_mode(parser)
    parser.add_argument("--no-mcra", action="store_true", help="fuse the raw accelerometers")
    parser.add_argument("--free", action="store_true",
                        help="free-running INS after alignment (no aiding)")
    parser.add_argument("--pose-rate-hz", type=number(0.0), default=50.0, metavar="HZ",
                        help="poses written per second, on the grid the daemon publishes on "
                             "(default 50, the daemon's default zenoh.pose_rate_hz; 0: every "
                             "IMU sample)")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


# A recording replays with the configuration it recorded: these options, changed from their
# defaults, are refused for one rather than dropped.
_FILTER_OPTIONS = (("mode", "--mode"), ("no_mcra", "--no-mcra"), ("free", "--free"),
                   ("pose_rate_hz", "--pose-rate-hz"))


def state_summary(states: list[tuple[float, str, str]], poses: FloatArray) -> str:
    """The share of the published time in each state, from the state changes."""
    end = float(poses[-1, 0]) if poses.shape[0] else 0.0
    total = end - states[0][0] if states else 0.0
    if total <= 0.0:
        return "states: none"
    spent: dict[str, float] = {}
    for (t, state, _), nxt in zip(states, [*(s[0] for s in states[1:]), end], strict=True):
        spent[state] = spent.get(state, 0.0) + nxt - t
    shares = ", ".join(f"{state} {100.0 * d / total:.1f} %" for state, d in spent.items())
    return f"states: {shares} (changes in states.csv)"


def _changed_filter_options(args: argparse.Namespace) -> list[str]:
    parser = argparse.ArgumentParser(add_help=False)
    add_arguments(parser)  # the defaults, from where they are defined
    return [flag for name, flag in _FILTER_OPTIONS
            if getattr(args, name) != parser.get_default(name)]


def run(args: argparse.Namespace) -> int:
    if args.dataset.suffix == ".mcap" or (args.dataset.is_dir()
                                          and any(args.dataset.glob("*.mcap"))):
        # A daemon recording (MCAP): daemon/mcap_replay.py replays and checks it.
        from daemon.mcap_replay import run_replay_command

        given = _changed_filter_options(args)
        if given:
            print(f"aided-ins replay: {', '.join(given)}: only for a dataset directory; a "
                  f"recording replays with the configuration it was recorded with "
                  f"({args.dataset})", file=sys.stderr)
            return EX_USAGE
        return run_replay_command([args.dataset], args.out, args.quiet)
    from daemon.dataset_files import (
        DatasetError,
        check_navigable,
        read_dataset,
        write_csv,
        write_states,
    )
    from daemon.progress import Progress
    from fusion.dataset import POSES_COLUMNS
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay

    try:
        dataset = read_dataset(args.dataset, truth=False)
        notes = check_navigable(args.dataset, dataset)
    except DatasetError as exc:
        print(f"aided-ins replay: {exc}", file=sys.stderr)
        return EX_DATAERR
    for note in notes:
        print(f"aided-ins replay: warning: {note}", file=sys.stderr)
    try:
        config = PipelineConfig.from_meta(dataset.meta, args.mode, mcra=not args.no_mcra,
                                          free=args.free)
        config.pose_rate_hz = args.pose_rate_hz  # only the poses written are made
    except ValueError as exc:  # a rule of the pipeline's that meta.toml's checks do not have
        print(f"aided-ins replay: {args.dataset / 'meta.toml'}: {exc}", file=sys.stderr)
        return EX_DATAERR
    events = len(dataset.imu) + len(dataset.wheels) + len(dataset.yaw_gyro)
    progress = Progress(f"replay {args.mode}", float(events), enabled=not args.quiet)
    # What start-up and reading made lives to the end: frozen, the collector's full passes
    # (a few during a replay, set off by the pipeline's short-lived objects) skip it.
    gc.freeze()
    states: list[tuple[float, str, str]] = []
    try:
        poses, pipe = replay(dataset, config, progress.update, states)
    except ValueError as exc:
        print(f"aided-ins replay: {args.dataset}: {exc}", file=sys.stderr)
        return EX_DATAERR
    progress.update(float(events))
    progress.close()
    nonfinite = pipe.counters.nonfinite_estimates
    if poses.shape[0] == 0:
        print(f"aided-ins replay: {args.dataset}: no pose published (alignment never ended)",
              file=sys.stderr)
        return EX_DATAERR
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        write_csv(args.out / "poses.csv", POSES_COLUMNS, poses)
        (args.out / "counters.json").write_text(
            json.dumps(pipe.counters.as_dict(), indent=1) + "\n", encoding="utf-8")
        (args.out / "status.json").write_text(
            json.dumps(pipe.status(), indent=1, default=str) + "\n", encoding="utf-8")
        write_states(args.out / "states.csv", states)
    except OSError as exc:
        print(f"aided-ins replay: cannot write {args.out}: {exc}", file=sys.stderr)
        return EX_CANTCREAT
    info = pipe.start_info
    print(f"navigation started at t={info.t:.2f} s: {info.words()}")
    print(f"{args.out / 'poses.csv'}: {poses.shape[0]} poses; {state_summary(states, poses)}")
    if nonfinite:
        # The poses are written (the gap shows where), but the run is no result.
        print(f"aided-ins replay: {args.dataset / 'imu.csv'}: the navigation state stopped "
              f"being a number at t={pipe.nonfinite_t:.3f} s ({nonfinite} time"
              f"{'s' if nonfinite > 1 else ''}; navigation started again)", file=sys.stderr)
        return EX_DATAERR
    return 0
