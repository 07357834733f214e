"""``aided-ins accuracy``: the accuracy table over simulated seeds (median and worst)."""

from __future__ import annotations

import argparse
import json

from daemon.cli_types import UsageError, integer

NAME = "accuracy"
HELP = "simulate several seeds and print the accuracy of each filter configuration"

# (label, mode, mcra, free)
CONFIGS = (
    ("free INS", "paper", False, True),
    ("paper, no MCRA", "paper", False, False),
    ("paper + MCRA", "paper", True, False),
    ("extended + MCRA", "extended", True, False),
)
COLUMNS = (
    ("mean_abs_north_m", "N m"), ("mean_abs_east_m", "E m"),
    ("mean_abs_vn_mps", "vN m/s"), ("mean_abs_ve_mps", "vE m/s"),
    ("mean_abs_heading_deg", "hdg deg"), ("final_percent_of_distance", "final %"),
    ("inside_3sigma", "in 3σ"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="ntu-loop", help="simulated run (default ntu-loop)")
    parser.add_argument("--seeds", type=integer(1), default=10, metavar="N",
                        help="simulate seeds 0..N-1 (default 10)")
    parser.add_argument("--json", action="store_true", help="print the per-seed figures as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from daemon.progress import Progress
    from fusion.metrics import compute_metrics, consistency
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay
    from fusion.sim import SCENARIOS, simulate

    if args.scenario not in SCENARIOS:
        raise UsageError(f"--scenario: unknown scenario {args.scenario!r}; choose one of "
                         f"{', '.join(SCENARIOS)}")
    results: dict[str, list[dict[str, float]]] = {label: [] for label, *_ in CONFIGS}
    progress = Progress("accuracy", float(args.seeds * len(CONFIGS)), enabled=not args.quiet)
    done = 0
    for seed in range(args.seeds):
        ds = simulate(args.scenario, seed).dataset
        assert ds.truth is not None
        for label, mode, mcra, free in CONFIGS:
            poses, _ = replay(ds, PipelineConfig.from_meta(ds.meta, mode, mcra, free))
            figures = compute_metrics(poses, ds.truth).as_dict()
            figures["inside_3sigma"] = 100.0 * min(consistency(poses, ds.truth).values())
            results[label].append(figures)
            done += 1
            progress.update(float(done))
    progress.close()
    if args.json:
        print(json.dumps(results))
        return 0
    print(f"{args.scenario}, seeds 0..{args.seeds - 1}: median / worst of each figure "
          "(in 3σ: % of time the true error is inside 3 reported sigma, worst component)")
    header = f"{'configuration':<18}" + "".join(f"{name:>18}" for _, name in COLUMNS)
    print(header)
    for label, *_ in CONFIGS:
        cells = []
        for key, _ in COLUMNS:
            values = np.array([r[key] for r in results[label]])
            worst = values.min() if key == "inside_3sigma" else values.max()
            cells.append(f"{np.median(values):>9.3g} /{worst:>7.3g}")
        print(f"{label:<18}" + "".join(f"{c:>18}" for c in cells))
    return 0
