"""The README's table of the paper's equations names code that exists: every file, and every
function or ``Class.method`` in it, and every equation from 1 to 30 has a row."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _table() -> list[tuple[str, str]]:
    text = (ROOT / "README.md").read_text()
    section = text.split("## The paper's equations in the code", 1)[1].split("\n## ", 1)[0]
    return [(cells[0], cells[2]) for line in section.splitlines()
            if line.startswith("| eq") and len(cells := [c.strip() for c in
                                                          line.strip("|").split("|")]) == 3]


def _names(path: Path) -> set[str]:
    names = set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.FunctionDef):
            names.add(node.name)
        elif isinstance(node, ast.ClassDef):
            names.add(node.name)
            names.update(f"{node.name}.{n.name}" for n in node.body
                         if isinstance(n, ast.FunctionDef))
    return names


def test_every_named_function_exists() -> None:
    rows = _table()
    assert len(rows) >= 15
    for eq, where in rows:
        for part in where.split(";"):
            file, _, funcs = part.strip().partition(": ")
            path = ROOT / file.strip("` ")
            assert path.is_file(), (eq, file)
            for f in re.findall(r"`([^`]+)`", funcs):
                assert f in _names(path), (eq, file, f)


def test_every_equation_has_a_row() -> None:
    covered: set[int] = set()
    for eq, _ in _table():
        for a, b in re.findall(r"(\d+)(?:-(\d+))?", eq):
            covered.update(range(int(a), int(b or a) + 1))
    assert covered >= set(range(1, 31)), sorted(set(range(1, 31)) - covered)
