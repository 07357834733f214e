"""``aided-ins accuracy``: accuracy and honesty over simulated seeds (median and worst).

Three tables, each over seeds 0..N-1:

- configurations: free INS, paper mode with and without MCRA, extended mode, on one scenario
  (the paper's figures: mean absolute error North, East, velocity, heading, final error);
- scenarios, both modes: the ways a run can begin (``ntu-loop`` parked, ``moving-start``,
  ``stop-and-go``, ``late-daemon``: the daemon starting 20 s after the devices, and the
  offline twins of a daemon killed and restarted ``parked-restart`` and ``moving-restart``);
- faults, both modes: ``ntu-loop`` with each fault of :mod:`fusion.sim_faults`.

For the last two: mean, final and largest horizontal error, the fraction of time the true
error lies inside three published sigma (the worst component of position N/E/D, velocity,
attitude), the resets and the share of source tests rejected.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from daemon.cli_types import UsageError, integer

NAME = "accuracy"
HELP = "simulate several seeds and print the accuracy and honesty of the filter"

# (label, mode, mcra, free)
CONFIGS = (
    ("free INS", "paper", False, True),
    ("paper, no MCRA", "paper", False, False),
    ("paper + MCRA", "paper", True, False),
    ("extended + MCRA", "extended", True, False),
)
CONFIG_COLUMNS = (
    ("mean_abs_north_m", "N m"), ("mean_abs_east_m", "E m"),
    ("mean_abs_vn_mps", "vN m/s"), ("mean_abs_ve_mps", "vE m/s"),
    ("mean_abs_heading_deg", "hdg deg"), ("final_percent_of_distance", "final %"),
    ("inside_3sigma", "in 3σ %"),
)
RUN_COLUMNS = (
    ("mean_horizontal_m", "mean m"), ("final_horizontal_m", "final m"),
    ("max_horizontal_m", "max m"), ("inside_3sigma", "in 3σ %"), ("resets", "resets"),
    ("rejected_percent", "rejected %"),
)
SCENARIO_ROWS = ("ntu-loop", "moving-start", "stop-and-go", "late-daemon", "parked-restart",
                 "moving-restart")
LATE_DAEMON_S = 20.0
RESTART_DOWN_S = 3.0
TABLES = ("configs", "scenarios", "faults")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="ntu-loop",
                        help="simulated run of the configurations table (default ntu-loop)")
    parser.add_argument("--seeds", type=integer(1), default=10, metavar="N",
                        help="simulate seeds 0..N-1 (default 10)")
    parser.add_argument("--tables", default=",".join(TABLES), metavar="LIST",
                        help=f"which tables, comma-separated (default {','.join(TABLES)})")
    parser.add_argument("--json", action="store_true", help="print the per-seed figures as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress display")


def run_figures(poses: Any, truth: Any, counters: dict[str, int]) -> dict[str, float]:
    """The scenario and fault tables' figures of one run."""
    import numpy as np

    from fusion.metrics import compute_metrics, consistency, horizontal_errors

    m = compute_metrics(poses, truth)
    h = horizontal_errors(poses, truth)
    tests = max(counters.get("updates", 0), 1)
    return {"mean_horizontal_m": float(np.mean(h)), "final_horizontal_m": m.final_horizontal_m,
            "max_horizontal_m": float(np.max(h)),
            "inside_3sigma": 100.0 * min(consistency(poses, truth).values()),
            "resets": float(counters.get("resets", 0)),
            "rejected_percent": 100.0 * counters.get("updates_gated", 0) / tests}


def run(args: argparse.Namespace) -> int:
    import logging

    from daemon.progress import Progress
    from fusion.sim import SCENARIOS

    # The filter logs each reset and outage, which the tables count: hundreds of runs here.
    logging.getLogger("fusion").setLevel(logging.ERROR)

    if args.scenario not in SCENARIOS:
        raise UsageError(f"--scenario: unknown scenario {args.scenario!r}; choose one of "
                         f"{', '.join(SCENARIOS)}")
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    unknown = sorted(set(tables) - set(TABLES))
    if unknown or not tables:
        raise UsageError(f"--tables: choose from {', '.join(TABLES)}, got {args.tables!r}")
    from fusion.sim_faults import FAULTS

    jobs = {"configs": len(CONFIGS), "scenarios": 2 * len(SCENARIO_ROWS),
            "faults": 2 * len(FAULTS)}
    progress = Progress("accuracy", float(args.seeds * sum(jobs[t] for t in tables)),
                        enabled=not args.quiet)
    results: dict[str, dict[str, list[dict[str, float]]]] = {}
    done = [0]

    def tick() -> None:
        done[0] += 1
        progress.update(float(done[0]))

    for table in tables:
        results[table] = _table(table, args, tick)
    progress.close()
    if args.json:
        print(json.dumps(results))
        return 0
    for table in tables:
        _print(table, results[table], args)
    return 0


def run_row(table: str, row: str, mode: str, seed: int) -> tuple[Any, Any, dict[str, int]]:
    """One row of the scenarios or faults table for one seed and mode: (poses, truth,
    counters). The tests that hold every scenario to its 3 sigma call this too."""
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay
    from fusion.sim import SensorErrors, SlipEpisode, cut, simulate
    from fusion.sim_faults import Fault, apply, fault_time, slip_episodes
    from fusion.sim_restart import RESTARTS, replay_with_restart

    if table == "scenarios" and row in RESTARTS:
        scenario, kill_s = RESTARTS[row]
        sim = simulate(scenario, seed)
        cfg = PipelineConfig.from_meta(sim.dataset.meta, mode)
        poses, _, second = replay_with_restart(sim, cfg, kill_s, RESTART_DOWN_S)
        return poses, sim.dataset.truth, second.counters.as_dict()
    if table == "scenarios":
        sim = simulate("ntu-loop" if row == "late-daemon" else row, seed)
        ds = cut(sim, LATE_DAEMON_S).dataset if row == "late-daemon" else sim.dataset
    else:
        fault = Fault(row, fault_time("ntu-loop", row))
        errors = SensorErrors(slip_episodes=tuple(SlipEpisode(*e)
                                                  for e in slip_episodes(fault)))
        ds = apply(simulate("ntu-loop", seed, errors).dataset, fault)
    poses, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, mode))
    return poses, ds.truth, pipe.counters.as_dict()


def _table(table: str, args: argparse.Namespace, tick: Any
           ) -> dict[str, list[dict[str, float]]]:
    from fusion.metrics import compute_metrics, consistency
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay
    from fusion.sim import simulate
    from fusion.sim_faults import FAULTS

    out: dict[str, list[dict[str, float]]] = {}
    for seed in range(args.seeds):
        if table == "configs":
            ds = simulate(args.scenario, seed).dataset
            assert ds.truth is not None
            for label, mode, mcra, free in CONFIGS:
                poses, _ = replay(ds, PipelineConfig.from_meta(ds.meta, mode, mcra, free))
                figures = compute_metrics(poses, ds.truth).as_dict()
                figures["inside_3sigma"] = 100.0 * min(consistency(poses, ds.truth).values())
                out.setdefault(label, []).append(figures)
                tick()
            continue
        rows = SCENARIO_ROWS if table == "scenarios" else FAULTS
        for row in rows:
            for mode in ("extended", "paper"):
                poses, truth, counters = run_row(table, row, mode, seed)
                assert truth is not None
                out.setdefault(f"{row}, {mode}", []).append(run_figures(poses, truth, counters))
                tick()
    return out


def _print(table: str, results: dict[str, list[dict[str, float]]],
           args: argparse.Namespace) -> None:
    import numpy as np

    columns = CONFIG_COLUMNS if table == "configs" else RUN_COLUMNS
    title = {"configs": f"configurations on {args.scenario}",
             "scenarios": "how a run begins (MCRA on)",
             "faults": "faults on ntu-loop (MCRA on)"}[table]
    print(f"\n{title}, seeds 0..{args.seeds - 1}: median / worst of each figure "
          "(in 3σ: % of time the true error is inside 3 published sigma, worst component)")
    width = max(len(label) for label in results) + 2
    print(f"{'':<{width}}" + "".join(f"{name:>17}" for _, name in columns))
    for label, rows in results.items():
        cells = []
        for key, _ in columns:
            values = np.array([r[key] for r in rows])
            worst = values.min() if key == "inside_3sigma" else values.max()
            cells.append(f"{np.median(values):>8.3g} /{worst:>7.3g}")
        print(f"{label:<{width}}" + "".join(f"{c:>17}" for c in cells))
    sys.stdout.flush()
