"""DESIGN 1: drivers depend on ``fusion.measurements`` only, never on the simulator or daemon."""

from __future__ import annotations

import ast
from pathlib import Path

import drivers

ALLOWED_FUSION = {"fusion.measurements"}


def test_drivers_import_neither_the_simulator_nor_the_daemon() -> None:
    # every import statement, function-local ones included (a lazy import is still a dependency)
    bad = []
    for path in sorted(Path(drivers.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top == "daemon" or (top == "fusion" and name not in ALLOWED_FUSION):
                    bad.append(f"{path.name}:{node.lineno} imports {name}")
    assert bad == []
