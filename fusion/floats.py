"""Float tests for the per-sample code.

mypyc compiles ``math.isfinite`` as a call through the math module (the float boxed, a
Python call, the result unboxed), where the same test in float arithmetic is a few
instructions: ``x - x`` is 0.0 for every finite ``x`` and NaN for an infinity or a NaN.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations


def finite(x: float) -> bool:
    """``math.isfinite(x)``, in float arithmetic."""
    return x - x == 0.0
