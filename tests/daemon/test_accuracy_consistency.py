"""The published sigma is a promise: in every scenario of ``aided-ins accuracy``, clean and with
each fault, the true error stays inside 3 sigma at least 99 % of the time in extended mode and
95 % in paper mode (every component: position N/E/D, velocity N/E/D, heading). And the faults
are survived as the issue asks: no lockout after an IMU gap, a KVH spike and a slipping wheel
cost little, a dead aid still navigates to the end.

One seed per row (a different one for each, so the rows together cover several); the 10-seed
figures are the accuracy command's (``aided-ins accuracy --seeds 10``)."""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pytest

from daemon.commands.accuracy import SCENARIO_ROWS, run_figures, run_row
from fusion.metrics import consistency
from fusion.sim_faults import FAULTS

NEEDED = {"extended": 0.99, "paper": 0.95}
ROWS = ([("scenarios", r) for r in (*SCENARIO_ROWS, "straight", "figure-eight")]
        + [("faults", f) for f in FAULTS])


def _seed(row: str) -> int:
    return sum(row.encode()) % 7


@cache
def _run(table: str, row: str, mode: str, seed: int) -> tuple[Any, Any, dict[str, int]]:
    return run_row(table, row, mode, seed)


@pytest.mark.parametrize("mode", ["extended", "paper"])
@pytest.mark.parametrize("table, row", ROWS, ids=[r for _, r in ROWS])
def test_errors_stay_inside_three_sigma(table: str, row: str, mode: str) -> None:
    poses, truth, _ = _run(table, row, mode, _seed(row))
    inside = consistency(poses, truth)
    worst = min(inside, key=lambda k: inside[k])
    assert inside[worst] >= NEEDED[mode], (f"{row}, {mode}, seed {_seed(row)}: {worst} inside "
                                           f"3 sigma {100 * inside[worst]:.2f} % of the time")


def test_a_start_in_motion_does_not_learn_the_scale_from_its_own_wheels() -> None:
    # Seed 5 draws a tyre 0.9 % larger than nominal (1.8 sigma of the datasheet's 0.5 %). The
    # start velocity and the start window's distance come from those wheels; taken as
    # independent of the scale, the first updates drew its sigma down by a third and the
    # east error left 3 sigma (98.6 % inside).
    poses, truth, _ = _run("scenarios", "moving-start", "extended", 5)
    inside = consistency(poses, truth)
    worst = min(inside, key=lambda k: inside[k])
    assert inside[worst] >= NEEDED["extended"], f"{worst} {100 * inside[worst]:.2f} %"


def _figures(row: str, table: str = "faults", seed: int | None = None) -> dict[str, float]:
    s = _seed(row) if seed is None else seed
    poses, truth, counters = _run(table, row, "extended", s)
    return run_figures(poses, truth, counters)


def test_an_imu_gap_of_3_s_ends_within_3_m_and_locks_nothing_out() -> None:
    f = _figures("imu-gap-3s")
    assert f["final_horizontal_m"] <= 3.0
    assert f["rejected_percent"] < 1.0


def test_a_kvh_spike_and_a_slipping_wheel_cost_little() -> None:
    for fault, within_m in (("kvh-spike", 0.5), ("wheel-slip", 1.0)):
        seed = _seed(fault)
        clean = _figures("ntu-loop", "scenarios", seed)
        hit = _figures(fault, seed=seed)
        assert abs(hit["final_horizontal_m"] - clean["final_horizontal_m"]) <= within_m, fault
        assert hit["max_horizontal_m"] <= clean["max_horizontal_m"] + within_m, fault


@pytest.mark.parametrize("fault", ["kvh-dead", "wheels-dead"])
def test_a_dead_aid_still_navigates_to_the_end(fault: str) -> None:
    poses, truth, _ = _run("faults", fault, "extended", _seed(fault))
    assert poses[-1, 0] >= truth[-1, 0] - 1.0
    assert np.all(np.isfinite(poses))
