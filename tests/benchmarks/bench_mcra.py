"""MCRA throughput in channel-samples per second: batch, and pushed one sample at a time.

Run: ``.venv/bin/python tests/benchmarks/bench_mcra.py`` (median of several runs).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from fusion.mcra import Mcra, McraParams

RUNS = 5
CHANNELS = 3


def _median_rate(work: Callable[[], None], channel_samples: int) -> float:
    times = []
    for _ in range(RUNS):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return channel_samples / statistics.median(times)


def main() -> None:
    rng = np.random.default_rng(0)
    n_batch = 200 * 600  # ten minutes at 200 Hz
    n_single = 200 * 120
    x = rng.standard_normal((n_batch, CHANNELS)) * 0.02 + np.array([0.0, 0.0, -9.81])
    rows = [tuple(r) for r in x[:n_single]]
    print(f"{'configuration':<28}{'batch':>14}{'push(1 row)':>14}{'push_sample':>14}"
          "   (channel-samples/s, median of 5)")
    for label, params in (("paper N=700", McraParams()), ("short N=64", McraParams.with_frame(64))):

        def batch(params: McraParams = params) -> None:
            Mcra(params, CHANNELS).batch(x)

        def single_rows(params: McraParams = params) -> None:
            mcra = Mcra(params, CHANNELS)
            for k in range(n_single):
                mcra.push(x[k:k + 1])

        def single_samples(params: McraParams = params) -> None:
            mcra = Mcra(params, CHANNELS)
            push = mcra.push_sample
            for row in rows:
                push(row)

        rb = _median_rate(batch, n_batch * CHANNELS)
        rr = _median_rate(single_rows, n_single * CHANNELS)
        rs = _median_rate(single_samples, n_single * CHANNELS)
        print(f"{label:<28}{rb:>14,.0f}{rr:>14,.0f}{rs:>14,.0f}")
    print("targets: batch >= 2,000,000/s, one at a time >= 300,000/s")


if __name__ == "__main__":
    main()
