"""Build hook: compile the fusion hot path with mypyc (everything else is in pyproject.toml).

The per-sample code (strapdown, output predictor, delayed filter) is scalar float arithmetic
and interpreter overhead was most of its cost; mypyc compiles the same typed Python to C, with
the same IEEE double operations and libm calls, so results do not change bit for bit. A record
of the compiled sources' hashes lets ``fusion/__init__.py`` refuse a build older than its
source (an editable install keeps the compiled modules next to the ``.py`` files).
"""

import hashlib
from pathlib import Path

from mypyc.build import mypycify
from setuptools import setup

COMPILED = ["fusion/strapdown.py", "fusion/pipeline.py", "fusion/odometry.py"]

here = Path(__file__).parent
record = {path: hashlib.sha256((here / path).read_bytes()).hexdigest() for path in COMPILED}
(here / "fusion" / "_compiled_sources.py").write_text(
    '"""Written by setup.py: SHA-256 of each source compiled by mypyc."""\n\n'
    f"SHA256 = {record!r}\n")

setup(ext_modules=mypycify(COMPILED, opt_level="3", group_name="fusion_native"))
