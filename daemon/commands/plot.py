"""``aided-ins plot FIGURE ...``: PNG figures, one sub-command per kind of figure.

Each kind is a function ``_add_<kind>(subparsers)`` in ``_KINDS`` that declares its arguments and
sets ``plot`` to its runner; the figure code itself lives in its own module
(``daemon/figures_<kind>.py``), imported only when that figure is drawn.

- ``plot mcra DIR --out OUT``: the paper's Figs. 1-2 (stationary spectrum with the MCRA noise
  estimate; raw and reduced acceleration) and the presence probability, from a dataset directory.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from daemon.cli_types import UsageError
from daemon.exit_codes import EX_CANTCREAT, EX_DATAERR

NAME = "plot"
HELP = "draw figures (PNG) from a dataset directory or a run"


def _draw(kind: str, where: Path, out: Path, make: Callable[[], list[Path]]) -> int:
    """Run ``make`` and print the files it wrote; bad data -> 65, unwritable ``out`` -> 73."""
    try:
        paths = make()
    except ValueError as exc:
        print(f"aided-ins plot {kind}: {where}: {exc}", file=sys.stderr)
        return EX_DATAERR
    except OSError as exc:
        print(f"aided-ins plot {kind}: cannot write {out}: {exc}", file=sys.stderr)
        return EX_CANTCREAT
    for path in paths:
        print(path)
    return 0


def _add_mcra(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "mcra", help="MCRA noise reduction figures (paper Figs. 1-2) from a dataset directory",
        description="Write mcra_spectrum.png (stationary spectrum and noise estimate), "
                    "mcra_acceleration.png (raw and reduced) and mcra_presence.png into OUT.")
    p.add_argument("dataset", type=Path, metavar="DIR", help="dataset directory (imu.csv, ...)")
    p.add_argument("--out", type=Path, required=True, metavar="OUT",
                   help="directory for the PNG files (created if missing)")
    p.add_argument("--axis", choices=("x", "y", "z"), default="x",
                   help="accelerometer axis to draw (default x, as in the paper)")
    p.add_argument("--frame-s", type=float, default=None, metavar="S",
                   help="frame duration in seconds (N = S x the IMU rate, hop N/2, time "
                        "constants rescaled); default 3.5")
    p.add_argument("--delta", type=float, default=None, help="presence threshold δ")
    p.add_argument("--low-cut-hz", type=float, default=None,
                   help="low-band protection cut-off in Hz (0 turns it off)")
    p.add_argument("--floor", type=float, default=None, help="spectral floor (gain >= floor)")
    p.set_defaults(plot=_run_mcra)


def _run_mcra(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from daemon.dataset_files import DatasetError, read_dataset
    from daemon.figures_mcra import make_figures
    from fusion.mcra_params import McraParams

    try:
        params = McraParams()
        options = (("frame_s", args.frame_s), ("delta", args.delta),
                   ("low_cut_hz", args.low_cut_hz), ("floor", args.floor))
        changes = {k: v for k, v in options if v is not None}
        params = replace(params, **changes)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        dataset = read_dataset(args.dataset)
    except DatasetError as exc:
        print(f"aided-ins plot mcra: {exc}", file=sys.stderr)
        return EX_DATAERR
    return _draw("mcra", args.dataset, args.out,
                 lambda: make_figures(dataset, args.out, params, args.axis))


def _add_run(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "run", help="a replayed run against truth (paper Figs. 6-10)",
        description="Write run_path.png, run_velocity.png, run_down.png, run_heading.png and "
                    "run_errors.png into FIGS from OUT/poses.csv and DIR/truth.csv.")
    p.add_argument("run_out", type=Path, metavar="OUT", help="output directory of a replay")
    p.add_argument("dataset", type=Path, metavar="DIR", help="dataset directory (truth.csv)")
    p.add_argument("--out", type=Path, required=True, metavar="FIGS",
                   help="directory for the PNG files (created if missing)")
    p.add_argument("--free", type=Path, default=None, metavar="OUT_FREE",
                   help="output directory of a `replay --free` run to draw as well")
    p.set_defaults(plot=_run_run)


def _run_run(args: argparse.Namespace) -> int:
    from daemon.dataset_files import DatasetError, read_csv
    from daemon.figures_run import make_figures
    from fusion.dataset import POSES_COLUMNS, TRUTH_COLUMNS

    try:
        poses = read_csv(args.run_out / "poses.csv", POSES_COLUMNS)
        truth = read_csv(args.dataset / "truth.csv", TRUTH_COLUMNS)
        free = (read_csv(args.free / "poses.csv", POSES_COLUMNS)
                if args.free is not None else None)
    except DatasetError as exc:
        print(f"aided-ins plot run: {exc}", file=sys.stderr)
        return EX_DATAERR
    return _draw("run", args.run_out, args.out,
                 lambda: make_figures(poses, truth, args.out, free))


# One entry per kind of figure.
_KINDS: tuple[Callable[[argparse._SubParsersAction[argparse.ArgumentParser]], None], ...] = (
    _add_mcra,
    _add_run,
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="figure", metavar="FIGURE", required=True)
    for add in _KINDS:
        add(sub)


def run(args: argparse.Namespace) -> int:
    handler: Callable[[argparse.Namespace], int] = args.plot
    return handler(args)
