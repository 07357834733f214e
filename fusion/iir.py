"""A second-order IIR low-pass (Butterworth, bilinear transform) and its causal filtering.

MCRA's slow baseline (:mod:`fusion.mcra`, the low-band protection) is this filter; written here
so that the fusion core does not need scipy (whose import alone took a second of every command
start). The recursion is the transposed direct form II, the same arithmetic as
``scipy.signal.lfilter``, over plain lists of floats.

Compiled with mypyc at install (``setup.py``): its classes cannot be subclassed or given new
attributes from interpreted code, and replacing one of its functions at run time (a test's
monkeypatch) does not change the compiled modules that call it. Edited, it runs interpreted
until the next install (``fusion/__init__.py``).
"""

from __future__ import annotations

import math

Coefficients = tuple[float, float, float, float, float]  # b0, b1, b2, a1, a2 (a0 = 1)


def butter2_lowpass(cutoff_hz: float, rate_hz: float) -> Coefficients:
    """The 2nd-order Butterworth low-pass at ``cutoff_hz`` (-3 dB) for samples at ``rate_hz``:
    the analogue prototype pre-warped so the cut-off lands where asked, then bilinear."""
    if not 0.0 < cutoff_hz < 0.5 * rate_hz:
        raise ValueError(f"cut-off {cutoff_hz} Hz must be in (0, {0.5 * rate_hz}) Hz")
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    r2 = math.sqrt(2.0)
    norm = 1.0 / (1.0 + r2 * k + k * k)
    b0 = k * k * norm
    return b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) * norm, (1.0 - r2 * k + k * k) * norm


def steady_state(c: Coefficients) -> tuple[float, float]:
    """The filter's two states after a constant input of 1 forever (scale by the input)."""
    b0, b1, b2, a1, a2 = c
    gain = (b0 + b1 + b2) / (1.0 + a1 + a2)
    z2 = b2 - a2 * gain
    return b1 - a1 * gain + z2, z2


def filter_rows(c: Coefficients, x: list[float], channels: int, state: list[float]
                ) -> list[float]:
    """Filter ``x``, rows of ``channels`` samples flattened row by row, each channel on its own;
    ``state`` (2 per channel: z1 of every channel, then z2 of every channel) is updated."""
    b0, b1, b2, a1, a2 = c
    y = [0.0] * len(x)
    for ch in range(channels):
        z1 = state[ch]
        z2 = state[channels + ch]
        for i in range(ch, len(x), channels):
            xi = x[i]
            yi = z1 + b0 * xi
            z1 = z2 + xi * b1 - yi * a1
            z2 = xi * b2 - yi * a2
            y[i] = yi
        state[ch] = z1
        state[channels + ch] = z2
    return y
