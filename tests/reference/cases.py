"""The reference-pose cases: which simulated runs are pinned, and how a run is replayed.

Each case is replayed from the simulator through the batch replay and its published poses are
kept at 1 Hz (the first pose at or after each whole second). ``regenerate.py`` writes them;
``tests/fusion/test_reference_poses.py`` compares a fresh replay with the committed files.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fusion.dataset import POSES_COLUMNS, Dataset, FloatArray

DIRECTORY = Path(__file__).parent / "poses"
SCENARIOS = ("ntu-loop", "straight")
SEEDS = (0, 1)
MODES = ("paper", "extended")
MCRA = (True, False)


@dataclass(frozen=True, slots=True)
class Case:
    scenario: str
    seed: int
    mode: str
    mcra: bool

    @property
    def name(self) -> str:
        return f"{self.scenario}-seed{self.seed}-{self.mode}-{'mcra' if self.mcra else 'raw'}"

    @property
    def path(self) -> Path:
        return DIRECTORY / f"{self.name}.csv"


CASES = tuple(Case(*c) for c in itertools.product(SCENARIOS, SEEDS, MODES, MCRA))


def one_hz(poses: FloatArray) -> FloatArray:
    """The first pose at or after each whole second of the run."""
    t = poses[:, 0]
    grid = np.arange(np.ceil(t[0]), t[-1] + 1e-9, 1.0)
    index = np.unique(np.searchsorted(t, grid - 1e-9, side="left"))
    return poses[index[index < len(t)]]


def replay_case(case: Case, dataset: Dataset) -> FloatArray:
    """The case's poses (POSES_COLUMNS, degrees) at 1 Hz."""
    from fusion.pipeline import PipelineConfig
    from fusion.replay import replay

    poses, _ = replay(dataset, PipelineConfig.from_meta(dataset.meta, case.mode, case.mcra))
    return one_hz(poses)


def read(path: Path) -> FloatArray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def write(path: Path, poses: FloatArray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, poses, fmt="%.17g", delimiter=",", header=",".join(POSES_COLUMNS),
               comments="")
