"""``aided-ins evaluate POSES TRUTH [--json]``: the paper's accuracy figures for one run."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from daemon.exit_codes import EX_DATAERR

NAME = "evaluate"
HELP = "compare estimated poses (poses.csv) with truth (truth.csv) and print the errors"

LABELS = {
    "mean_abs_north_m": "mean |error| North (m)",
    "mean_abs_east_m": "mean |error| East (m)",
    "mean_abs_down_m": "mean |error| Down (m)",
    "mean_abs_vn_mps": "mean |error| v North (m/s)",
    "mean_abs_ve_mps": "mean |error| v East (m/s)",
    "mean_abs_vd_mps": "mean |error| v Down (m/s)",
    "mean_abs_heading_deg": "mean |error| heading (deg)",
    "final_horizontal_m": "final horizontal error (m)",
    "rms_horizontal_m": "RMS horizontal error (m)",
    "distance_m": "distance travelled (m)",
    "final_percent_of_distance": "final error / distance (%)",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("poses", type=Path, help="poses.csv written by `aided-ins replay`")
    parser.add_argument("truth", type=Path, help="truth.csv of the dataset directory")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from daemon.dataset_files import DatasetError, read_csv, read_poses
    from fusion.dataset import TRUTH_COLUMNS
    from fusion.metrics import compute_metrics

    try:
        poses = read_poses(args.poses)
        truth = read_csv(args.truth, TRUTH_COLUMNS)
    except DatasetError as exc:  # names the file and line
        print(f"aided-ins evaluate: {exc}", file=sys.stderr)
        return EX_DATAERR
    try:
        metrics = compute_metrics(poses, truth)
    except ValueError as exc:  # e.g. no time span in common: a property of the pair
        print(f"aided-ins evaluate: {args.poses} against {args.truth}: {exc}", file=sys.stderr)
        return EX_DATAERR
    values = metrics.as_dict()
    if args.json:
        print(json.dumps(values))
    else:
        for key, label in LABELS.items():
            print(f"{label:<30} {values[key]:12.4f}")
    return 0
