"""Issue 13's criterion: ``moving-start`` against ``ntu-loop``, extended mode with MCRA, per seed.

For each seed: the mean horizontal error of the ``ntu-loop`` row and of the ``moving-start``
row of the scenarios table (``daemon.commands.accuracy.run_row`` / ``run_figures``, the same
runs ``aided-ins accuracy --tables scenarios`` makes), their ratio (the criterion: at most 2),
and moving-start's time inside 3 sigma (at least 99 %); then the median and worst of each
column.

Run: ``.venv/bin/python tests/benchmarks/moving_start_ratio.py [--seeds 10] [--jobs 2]
[--mode extended]``.
"""

from __future__ import annotations

import argparse
import logging
import statistics
from concurrent.futures import ProcessPoolExecutor


def _one(args: tuple[str, str, int]) -> tuple[str, int, dict[str, float]]:
    row, mode, seed = args
    logging.getLogger("fusion").setLevel(logging.ERROR)
    from daemon.commands.accuracy import run_figures, run_row

    poses, truth, counters = run_row("scenarios", row, mode, seed)
    return row, seed, run_figures(poses, truth, counters)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    parser.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--mode", default="extended", choices=("extended", "paper"))
    args = parser.parse_args()
    work = [(row, args.mode, seed) for seed in range(args.seeds)
            for row in ("ntu-loop", "moving-start")]
    figures: dict[tuple[str, int], dict[str, float]] = {}
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            for row, seed, f in pool.map(_one, work):
                figures[row, seed] = f
    else:
        for w in work:
            row, seed, f = _one(w)
            figures[row, seed] = f
    cols = ("ntu mean m", "ms mean m", "ratio", "ms 3σ %", "ntu 3σ %", "ms max m")
    print(f"{args.mode} + MCRA, seeds 0..{args.seeds - 1}")
    print(f"{'seed':>4}" + "".join(f"{c:>12}" for c in cols))
    table = []
    for seed in range(args.seeds):
        ntu, ms = figures["ntu-loop", seed], figures["moving-start", seed]
        r = (ntu["mean_horizontal_m"], ms["mean_horizontal_m"],
             ms["mean_horizontal_m"] / ntu["mean_horizontal_m"], ms["inside_3sigma"],
             ntu["inside_3sigma"], ms["max_horizontal_m"])
        table.append(r)
        print(f"{seed:>4}" + "".join(f"{v:>12.3f}" for v in r))
    worst = [max(c) for c in zip(*table, strict=True)]
    for i in (3, 4):
        worst[i] = min(r[i] for r in table)
    print(f"{'med':>4}" + "".join(f"{statistics.median(c):>12.3f}"
                                  for c in zip(*table, strict=True)))
    print(f"{'wst':>4}" + "".join(f"{v:>12.3f}" for v in worst))
    over = sum(r[2] > 2.0 for r in table)
    print(f"seeds with ratio > 2: {over}; moving-start 3σ below 99 %: "
          f"{sum(r[3] < 99.0 for r in table)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
