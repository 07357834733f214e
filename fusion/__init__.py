"""Numerical core: MCRA, strapdown INS, filter, pipeline, simulator, metrics. No I/O, no clocks.

The per-sample modules are compiled by mypyc at install time (``setup.py``, ``COMPILED``). A
compiled module is only used while it was built from its source as the source is now: an
editable install keeps the compiled files next to the sources and Python would load them first,
so after an edit the compiled code would silently not be what runs. When any compiled module is
stale, all of them are loaded from their sources instead (one warning line: the compiled ones
call each other natively, so one stale module taints the group) until the next
``pip install -e .`` compiles them again.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import logging
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType

_HERE = Path(__file__).parent
log = logging.getLogger(__name__)


def built_modules(directory: Path = _HERE) -> list[str]:
    """Names of the modules in ``directory`` that this interpreter would load compiled (none
    from plain source). ``pipeline.cpython-312-….so`` is not one of them under 3.11."""
    names = set()
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        for path in directory.glob(f"*{suffix}"):
            stem = path.name[:-len(suffix)]
            if "." not in stem:
                names.add(stem)
    return sorted(names)


def stale_modules(directory: Path, record: Mapping[str, str]) -> list[str]:
    """The compiled modules in ``directory`` not built from their source as it is now
    (``record``: SHA-256 per ``fusion/<name>.py``, written by setup.py after the build).
    Raises ImportError for a compiled module whose source is missing (nothing to fall back
    on)."""
    stale = []
    for name in built_modules(directory):
        source = directory / f"{name}.py"
        if not source.exists():
            raise ImportError(f"{directory} holds a compiled {name} without its source {source}: "
                              "reinstall with `.venv/bin/pip install -e .`")
        if record.get(f"fusion/{name}.py") != hashlib.sha256(source.read_bytes()).hexdigest():
            stale.append(name)
    return stale


class _FromSource(importlib.abc.MetaPathFinder):
    """Finds ``fusion.<name>`` in its ``.py`` file for the named modules, so a compiled file
    beside it is not loaded. ``reason`` is logged once, when the first of them is imported (a
    command that never runs the hot path, such as ``check-config``, says nothing)."""

    def __init__(self, directory: Path, names: Sequence[str], reason: str = "") -> None:
        self.directory = directory
        self.names = frozenset(names)
        self.reason = reason

    def find_spec(self, fullname: str, path: Sequence[str] | None = None,
                  target: ModuleType | None = None) -> importlib.machinery.ModuleSpec | None:
        package, _, name = fullname.rpartition(".")
        if package != __name__ or name not in self.names:
            return None
        if self.reason:
            log.warning("fusion runs interpreted (about half the speed): %s", self.reason)
            self.reason = ""
        return importlib.util.spec_from_file_location(fullname, self.directory / f"{name}.py")


_interpreted: list[str] = []


def run_interpreted(reason: str = "") -> None:
    """Load every compiled module of this package from its source from now on. Must come
    before any of them is imported (the tests' ``--interpreted`` option calls it)."""
    names = built_modules()
    loaded = [n for n in names if f"{__name__}.{n}" in sys.modules]
    if loaded:
        raise RuntimeError(f"fusion modules already imported compiled: {', '.join(loaded)}")
    if names and not _interpreted:
        sys.meta_path.insert(0, _FromSource(_HERE, names, reason))
        _interpreted.extend(names)


def compiled_modules() -> list[str]:
    """The modules of this package that run compiled."""
    return [] if _interpreted else built_modules()


def _record() -> dict[str, str]:
    try:
        sha256: dict[str, str] = importlib.import_module("fusion._compiled_sources").SHA256
    except ImportError:
        return {}
    return sha256


_stale = stale_modules(_HERE, _record())
if _stale:
    run_interpreted(f"{', '.join(f'fusion/{n}.py' for n in _stale)} changed since the build; "
                    "`.venv/bin/pip install -e .` compiles them again")
