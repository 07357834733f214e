"""Committed reference poses: a refactor of the fusion core must not move the numbers.

The references (``tests/reference/poses/``) are the replayed poses at 1 Hz of two scenarios,
two seeds, both filter modes, MCRA on and off. Compared within a tolerance, not bit for bit
(libm differs between platforms): position 1e-6 m, velocity 1e-6 m/s, angles 1e-9 rad, sigmas
1e-9 relative. Regenerate deliberately with ``tests/reference/regenerate.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.dataset import Dataset
from fusion.sim import simulate
from tests.reference.cases import CASES, Case, read, replay_case

_RUNS: dict[tuple[str, int], Dataset] = {}


def _dataset(case: Case) -> Dataset:
    key = (case.scenario, case.seed)
    if key not in _RUNS:
        _RUNS[key] = simulate(case.scenario, case.seed).dataset
    return _RUNS[key]


def compare(got: np.ndarray, ref: np.ndarray) -> list[str]:
    """Human-readable differences beyond the tolerance (empty: equal)."""
    if got.shape != ref.shape:
        return [f"shape {got.shape} != reference {ref.shape}"]
    problems = []
    checks = (("time", slice(0, 1), 1e-9, False), ("position", slice(1, 4), 1e-6, False),
              ("velocity", slice(4, 7), 1e-6, False),
              ("attitude", slice(7, 10), math.degrees(1e-9), False),
              ("sigma", slice(10, 19), 1e-9, True))
    for name, cols, tol, relative in checks:
        diff = np.abs(got[:, cols] - ref[:, cols])
        if name == "attitude":
            diff = np.minimum(diff, 360.0 - diff)
        bound = tol * np.maximum(np.abs(ref[:, cols]), 1e-300) if relative else tol
        bad = diff > bound
        if bad.any():
            row, col = np.argwhere(bad)[0]
            problems.append(f"{name}: {int(bad.sum())} values off, first at t={ref[row, 0]:.3f} "
                            f"column {cols.start + col}: {got[row, cols.start + col]!r} vs "
                            f"{ref[row, cols.start + col]!r}")
    return problems


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_replay_matches_the_committed_reference(case: Case) -> None:
    ref = read(case.path)
    got = replay_case(case, _dataset(case))
    assert compare(got, ref) == []


def test_the_comparison_fails_beyond_the_tolerance() -> None:
    ref = read(CASES[0].path)
    moved = ref.copy()
    moved[5, 1] += 2e-6  # north
    assert compare(moved, ref) and compare(ref, ref) == []
    tilted = ref.copy()
    tilted[7, 9] += math.degrees(2e-9)  # yaw
    assert compare(tilted, ref)
    sigma = ref.copy()
    sigma[9, 12] *= 1.0 + 2e-9
    assert compare(sigma, ref)
