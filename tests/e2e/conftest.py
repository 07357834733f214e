"""End-to-end fixtures: a bench (fakes, daemon, subscriber: separate processes) per test."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from daemon.bench import Bench, BenchOptions

# A short scenario at a speed factor: 'straight' aligns for 30 s of simulated time, then drives.
SPEED = 4.0
SCENARIO = "straight"
# Tests of states and plumbing align for a few simulated seconds only (the truck is parked for
# the first 30 s): navigating starts sooner, and a parked truck is navigation all the same.
ALIGN_S = 6.0


@pytest.fixture
def make_bench(tmp_path: Path) -> Iterator[Callable[..., Bench]]:
    benches: list[Bench] = []

    def make(**kw: Any) -> Bench:
        opts = BenchOptions(scenario=SCENARIO, speed=kw.pop("speed", SPEED),
                            mcra=kw.pop("mcra", False), workdir=tmp_path / f"bench{len(benches)}",
                            **kw)
        bench = Bench(opts)
        benches.append(bench)
        bench.start()
        return bench

    yield make
    for b in benches:
        b.stop()


def wait_navigating(bench: Bench, timeout_s: float = 30.0) -> dict[str, Any]:
    """The first status past alignment (navigating, or degraded by a wheel-batch hiccup)."""
    status = bench.wait_state({"navigating", "degraded"}, timeout_s)
    assert status is not None, f"never navigating; daemon log:\n{daemon_log(bench)}"
    return status


def daemon_log(bench: Bench) -> str:
    try:
        return bench.daemon_log.read_text()[-3000:]
    except OSError:
        return "(no log)"
