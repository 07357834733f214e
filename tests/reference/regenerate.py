"""Regenerate the committed reference poses, deliberately.

Run: ``.venv/bin/python tests/reference/regenerate.py`` (about half a minute). Commit the
changed files with the reason the numbers changed; a refactor must not change them (the test
``tests/fusion/test_reference_poses.py`` holds it to that).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from fusion.sim import simulate
from tests.reference.cases import CASES, replay_case, write


def main() -> int:
    runs = {}
    for case in CASES:
        key = (case.scenario, case.seed)
        if key not in runs:
            runs[key] = simulate(case.scenario, case.seed).dataset
        poses = replay_case(case, runs[key])
        write(case.path, poses)
        print(f"{case.path}: {len(poses)} poses")
    return 0


if __name__ == "__main__":
    sys.exit(main())
