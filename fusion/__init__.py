"""Numerical core: MCRA, strapdown INS, filter, pipeline, simulator, metrics. No I/O, no clocks.

The hot-path modules are compiled by mypyc at install time (``setup.py``). An editable install
keeps each compiled module next to its source and Python loads the compiled one first, so a
source edited since the build would silently not run: importing ``fusion`` refuses that.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
from collections.abc import Mapping
from pathlib import Path

_HERE = Path(__file__).parent


def compiled_modules(directory: Path = _HERE) -> list[str]:
    """Names of the modules in ``directory`` that this interpreter would load compiled (none
    from plain source). ``pipeline.cpython-312-….so`` is not one of them under 3.11."""
    names = set()
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        for path in directory.glob(f"*{suffix}"):
            stem = path.name[:-len(suffix)]
            if "." not in stem:
                names.add(stem)
    return sorted(names)


def check_build(directory: Path, record: Mapping[str, str]) -> None:
    """Raise ImportError unless every compiled module in ``directory`` was built from its
    source as it is now (``record``: SHA-256 per ``fusion/<name>.py``, written by setup.py
    after the build)."""
    for name in compiled_modules(directory):
        source = directory / f"{name}.py"
        if not source.exists():
            raise ImportError(f"{directory} holds a compiled {name} without its source {source}: "
                              "reinstall with `.venv/bin/pip install -e .`")
        if record.get(f"fusion/{name}.py") != hashlib.sha256(source.read_bytes()).hexdigest():
            raise ImportError(
                f"{source} has changed since it was compiled (or was compiled by another "
                "build): rebuild with `.venv/bin/pip install -e .`, or delete "
                f"{directory}/*.so and the fusion_native__mypyc*.so beside {directory.name}/ "
                "to run the sources uncompiled")


def _record() -> dict[str, str]:
    try:
        sha256: dict[str, str] = importlib.import_module("fusion._compiled_sources").SHA256
    except ImportError:
        return {}
    return sha256


check_build(_HERE, _record())
