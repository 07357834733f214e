"""Build hook: compile the fusion hot path with mypyc (everything else is in pyproject.toml).

The per-sample code (strapdown, output predictor, delayed filter) is scalar float arithmetic
and interpreter overhead was most of its cost. mypyc compiles the same typed Python to C with
the same IEEE double operations in the same order (``-ffp-contract=off``: no fused
multiply-add, which the interpreter never does) and the same math functions, so the results
do not change by a bit.

After a successful build a record of the compiled sources' SHA-256 is written next to the
compiled modules; ``fusion/__init__.py`` loads the sources instead when one has changed since
(an editable install keeps them next to the ``.py`` files, and Python loads them first).
``AIDED_INS_NO_COMPILE=1`` installs the plain sources (no C compiler needed; about half the
speed; the daemon says so in its log).
"""

import hashlib
import importlib.machinery
import os
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

# The per-sample path: everything a replay calls for each sample (compiled modules call each
# other natively; numpy-heavy modules used a few times a second are left interpreted).
HOT_PATH = ("rotation", "earth", "strapdown", "odometry", "counters", "pose", "pipeline_config",
            "horizon", "aid_wheels", "aid_heading", "navfilter", "predictor", "start",
            "pipeline", "replay", "iir", "dead_reckoning", "integrity", "gyro_monitor", "floats",
            "rate_blocks")
COMPILED = [f"fusion/{name}.py" for name in HOT_PATH]
HERE = Path(__file__).parent


class BuildExtWithRecord(build_ext):
    """build_ext, then the record of what was compiled, where the modules went."""

    def run(self) -> None:
        super().run()
        target = Path(self.get_ext_fullpath("fusion.pipeline")).parent
        names = {Path(path).stem for path in COMPILED}
        # A module compiled by an earlier build of a longer list would shadow its source.
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            for old in target.glob(f"*{suffix}"):
                stem = old.name[:-len(suffix)]
                if "." not in stem and stem not in names:
                    old.unlink()
        record = {p: hashlib.sha256((HERE / p).read_bytes()).hexdigest() for p in COMPILED}
        (target / "_compiled_sources.py").write_text(
            '"""Written by setup.py after a build: SHA-256 of each source compiled by mypyc."""'
            f"\n\nSHA256 = {record!r}\n")


if os.environ.get("AIDED_INS_NO_COMPILE") == "1":
    setup()
else:
    from mypyc.build import mypycify

    extensions = mypycify(COMPILED, opt_level="3", group_name="fusion_native")
    for ext in extensions:
        ext.extra_compile_args = [*ext.extra_compile_args, "-ffp-contract=off"]
    setup(ext_modules=extensions, cmdclass={"build_ext": BuildExtWithRecord})
