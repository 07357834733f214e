"""The mypyc build of the fusion hot path: present, current, and bit-identical to the source."""

from __future__ import annotations

import hashlib
import importlib.machinery
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import fusion
import fusion.odometry
import fusion.pipeline
import fusion.strapdown
from fusion.pipeline import PipelineConfig, replay
from fusion.sim import simulate

FUSION_DIR = Path(fusion.__file__).parent
SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]
HOT = (fusion.odometry, fusion.pipeline, fusion.strapdown)
needs_build = pytest.mark.skipif(
    os.environ.get("AIDED_INS_NO_COMPILE") == "1",
    reason="installed with AIDED_INS_NO_COMPILE=1: nothing compiled to check")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _assert_hot_path_loaded_compiled() -> None:
    for module in HOT:
        assert module.__file__ is not None and module.__file__.endswith(SUFFIX), module


def test_a_compiled_module_must_match_its_source(tmp_path: Path) -> None:
    source = tmp_path / "pipeline.py"
    source.write_text("x = 1\n")
    (tmp_path / f"pipeline{SUFFIX}").write_bytes(b"")
    record = {"fusion/pipeline.py": _digest(source)}
    fusion.check_build(tmp_path, record)  # as built: fine
    source.write_text("x = 2\n")
    with pytest.raises(ImportError, match="changed since it was compiled"):
        fusion.check_build(tmp_path, record)
    with pytest.raises(ImportError, match="pip install -e"):
        fusion.check_build(tmp_path, {})  # compiled, but by no build that left a record
    (tmp_path / f"pipeline{SUFFIX}").unlink()
    fusion.check_build(tmp_path, {})  # plain source: nothing to check
    (tmp_path / "pipeline.cpython-312-x86_64-linux-gnu.so").write_bytes(b"")
    assert fusion.compiled_modules(tmp_path) == []  # another Python's build is not loaded
    (tmp_path / f"strapdown{SUFFIX}").write_bytes(b"")
    with pytest.raises(ImportError, match="without its source"):
        fusion.check_build(tmp_path, {"fusion/strapdown.py": _digest(source)})


@needs_build
def test_the_hot_path_is_compiled() -> None:
    record = fusion._record()
    assert record, "fusion is not built: install with `.venv/bin/pip install -e .`"
    built = sorted(Path(path).stem for path in record)
    assert built == sorted(m.__name__.split(".")[1] for m in HOT)
    assert fusion.compiled_modules() == built
    _assert_hot_path_loaded_compiled()


_INTERPRETED = textwrap.dedent("""
    import hashlib
    import fusion, fusion.pipeline
    from fusion.pipeline import PipelineConfig, replay
    from fusion.sim import simulate
    assert fusion.compiled_modules() == [], fusion.compiled_modules()
    assert fusion.pipeline.__file__.endswith(".py"), fusion.pipeline.__file__
    ds = simulate("ntu-loop", 2).dataset
    for mode in ("paper", "extended"):
        poses, _ = replay(ds, PipelineConfig.from_meta(ds.meta, mode, True, False))
        print(mode, hashlib.sha256(poses.tobytes()).hexdigest())
""")


@needs_build
def test_compiled_and_interpreted_replays_are_bit_identical(tmp_path: Path) -> None:
    """mypyc does the same IEEE operations in the same order and calls the same math
    functions: the compiled pipeline must give exactly the poses of its source run by the
    interpreter."""
    _assert_hot_path_loaded_compiled()  # else this would compare the interpreter with itself
    copy = tmp_path / "fusion"
    copy.mkdir()
    for path in FUSION_DIR.glob("*.py"):
        if path.name != "_compiled_sources.py":
            shutil.copy2(path, copy / path.name)
    # The copy is first on sys.path (the script's directory), before the editable install.
    script = tmp_path / "interpreted.py"
    script.write_text(_INTERPRETED)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=240, check=False)
    assert done.returncode == 0, done.stderr
    ds = simulate("ntu-loop", 2).dataset
    compiled = []
    for mode in ("paper", "extended"):
        poses, _ = replay(ds, PipelineConfig.from_meta(ds.meta, mode, True, False))
        compiled.append(f"{mode} {hashlib.sha256(poses.tobytes()).hexdigest()}")
    assert done.stdout.split("\n")[:2] == compiled
