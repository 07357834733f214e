"""The mypyc build of the fusion hot path: present, current, bit-identical to the source, and
never in the way of an edit (a stale compiled module makes the sources run instead)."""

from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.machinery
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import fusion
from fusion.pipeline import PipelineConfig
from fusion.replay import replay
from fusion.sim import simulate

FUSION_DIR = Path(fusion.__file__).parent
ROOT = FUSION_DIR.parent
SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]
needs_build = pytest.mark.skipif(
    os.environ.get("AIDED_INS_NO_COMPILE") == "1",
    reason="installed with AIDED_INS_NO_COMPILE=1: nothing compiled to check")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _setup_list() -> list[str]:
    """setup.py's HOT_PATH, the modules it compiles."""
    for node in ast.parse((ROOT / "setup.py").read_text()).body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "HOT_PATH":
            return sorted(ast.literal_eval(node.value))
    raise AssertionError("setup.py has no HOT_PATH")


def test_a_changed_source_makes_its_compiled_module_stale(tmp_path: Path) -> None:
    source = tmp_path / "pipeline.py"
    source.write_text("x = 1\n")
    (tmp_path / f"pipeline{SUFFIX}").write_bytes(b"")
    record = {"fusion/pipeline.py": _digest(source)}
    assert fusion.stale_modules(tmp_path, record) == []  # as built
    source.write_text("x = 2\n")
    assert fusion.stale_modules(tmp_path, record) == ["pipeline"]
    assert fusion.stale_modules(tmp_path, {}) == ["pipeline"]  # compiled by no recorded build
    (tmp_path / f"pipeline{SUFFIX}").unlink()
    assert fusion.stale_modules(tmp_path, {}) == []  # plain source: nothing to check
    (tmp_path / "pipeline.cpython-312-x86_64-linux-gnu.so").write_bytes(b"")
    assert fusion.built_modules(tmp_path) == []  # another Python's build is not loaded
    (tmp_path / f"strapdown{SUFFIX}").write_bytes(b"")
    with pytest.raises(ImportError, match="without its source"):
        fusion.stale_modules(tmp_path, {"fusion/strapdown.py": _digest(source)})


@needs_build
def test_the_hot_path_is_compiled() -> None:
    if not fusion.compiled_modules():
        pytest.skip("this run loads the fusion sources (--interpreted)")
    record = fusion._record()
    assert record, "fusion is not built: install with `.venv/bin/pip install -e .`"
    assert sorted(Path(path).stem for path in record) == _setup_list()
    assert fusion.compiled_modules() == _setup_list()
    for name in _setup_list():
        module = importlib.import_module(f"fusion.{name}")
        assert module.__file__ is not None and module.__file__.endswith(SUFFIX), module


_EDITED = textwrap.dedent("""
    import hashlib, sys
    import fusion
    from fusion.pipeline import PipelineConfig
    import fusion.pipeline, fusion.replay
    from fusion.sim import simulate
    assert fusion.compiled_modules() == [], fusion.compiled_modules()
    assert fusion.pipeline.__file__.endswith(".py"), fusion.pipeline.__file__
    assert fusion.__file__.startswith(sys.argv[1]), fusion.__file__
    ds = simulate("ntu-loop", 2).dataset
    for mode in ("paper", "extended"):
        poses, _ = fusion.replay.replay(ds, PipelineConfig.from_meta(ds.meta, mode, True))
        print(mode, hashlib.sha256(poses.tobytes()).hexdigest())
""")


def _edited_copy(tmp_path: Path) -> Path:
    """The package as built (sources, compiled modules, the build's record and mypyc's shared
    library beside it) with a comment appended to every compiled source."""
    copy = tmp_path / "fusion"
    shutil.copytree(FUSION_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
    for lib in ROOT.glob(f"fusion_native__mypyc*{SUFFIX}"):
        shutil.copy2(lib, tmp_path / lib.name)
    for name in fusion.built_modules(copy):
        with (copy / f"{name}.py").open("a") as f:
            f.write("# an edit after the build\n")
    return tmp_path


@needs_build
def test_after_an_edit_the_sources_run_and_give_the_compiled_poses(tmp_path: Path) -> None:
    """mypyc does the same IEEE operations in the same order and calls the same math
    functions: the edited (so interpreted) sources must give exactly the compiled poses."""
    if not fusion.compiled_modules():
        pytest.skip("this run loads the fusion sources (--interpreted): nothing to compare")
    root = _edited_copy(tmp_path)
    assert fusion.built_modules(root / "fusion")  # the compiled files are there to be skipped
    env = {**os.environ, "PYTHONPATH": str(root)}
    done = subprocess.run([sys.executable, "-c", _EDITED, str(root)], capture_output=True,
                          text=True, timeout=240, check=False, env=env, cwd=root)
    assert done.returncode == 0, done.stderr
    assert "fusion runs interpreted" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr  # one warning line
    ds = simulate("ntu-loop", 2).dataset
    compiled = []
    for mode in ("paper", "extended"):
        poses, _ = replay(ds, PipelineConfig.from_meta(ds.meta, mode, True))
        compiled.append(f"{mode} {hashlib.sha256(poses.tobytes()).hexdigest()}")
    assert done.stdout.split("\n")[:2] == compiled


@needs_build
def test_the_replay_command_works_after_an_edit_and_says_it_runs_interpreted(
        tmp_path: Path) -> None:
    root = _edited_copy(tmp_path / "tree")
    env = {**os.environ, "PYTHONPATH": str(root)}
    data, out = tmp_path / "run", tmp_path / "out"
    for cmd in (["simulate", "--scenario", "straight", "--seed", "0", "--out", str(data)],
                ["replay", str(data), "--out", str(out), "--quiet"]):
        done = subprocess.run([sys.executable, "-m", "daemon", *cmd], capture_output=True,
                              text=True, timeout=240, check=False, env=env, cwd=root)
        assert done.returncode == 0, done.stderr
        assert "fusion runs interpreted" in done.stderr, done.stderr
    assert (out / "poses.csv").stat().st_size > 100_000


def test_each_compiled_module_says_so_and_what_that_rules_out() -> None:
    for name in _setup_list():
        doc = ast.get_docstring(ast.parse((ROOT / "fusion" / f"{name}.py").read_text())) or ""
        assert "Compiled with mypyc" in doc and "subclassed" in doc, name
