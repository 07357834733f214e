"""The wheel reader's stamps through its own codec, unwrapper and clock, from the frame bytes
on: a stall that loses whole wraps of the node's 4-bit rolling counter."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.can_transport import WheelReader

RATE_HZ = 100.2  # the node's crystal, 0.2 % fast of its nominal 100 Hz
SPEED_MPS = 10.0
RADIUS_M = 0.36
TICKS_PER_REV = 2048


def _drive(reader: WheelReader, stall: tuple[float, float], buffered: int, seconds: float,
           seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames of a node measuring every 1/RATE_HZ at constant speed, each read on its own a
    jittery millisecond or two later, except in the host ``stall`` (start, length): then the
    first ``buffered`` frames wait in the port and come in one read at its end, the others are
    lost (the port overran). (true times, stamps, wheel rates) of the samples read."""
    rng = np.random.default_rng(seed)
    codec = reader.codec
    ticks_per_frame = SPEED_MPS / RATE_HZ / (2 * math.pi * RADIUS_M) * TICKS_PER_REV
    start, length = stall
    true_t, stamps, rates = [], [], []
    pending: list[tuple[float, tuple[float, int, bool, bytes]]] = []
    for k in range(int(seconds * RATE_HZ)):
        t = k / RATE_HZ
        ticks = int(k * ticks_per_frame)
        payload = codec.encode(k % 16, ticks, ticks)
        frame = (0.0, codec.frame_id, codec.is_extended, payload)
        if start <= t < start + length:
            if len(pending) < buffered:
                pending.append((t, frame))
            continue
        batch = [*pending, (t, frame)]
        pending = []
        receipt = t + 0.001 + rng.exponential(0.001)
        frames = [(receipt, *f[1:]) for _, f in batch]
        out = reader._decode(frames, receipt)
        true_t.extend(bt for bt, _ in batch)
        stamps.extend(s.t for s in out)
        rates.extend(s.left_rad_s if s.valid else math.nan for s in out)
    return np.array(true_t), np.array(stamps), np.array(rates)


def _settled_errors(true_t: np.ndarray, stamps: np.ndarray, stall: tuple[float, float]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Stamp errors less their constant part before the stall (the least delay), and which
    samples count: from 25 s on, except the stall and the half second after it."""
    err = stamps - true_t
    err -= np.median(err[true_t < stall[0]])
    settled = (true_t > 25.0) & ~((true_t >= stall[0]) & (true_t < sum(stall) + 0.5))
    return err, settled


def test_a_stall_that_loses_whole_counter_wraps_keeps_the_wheels_on_time() -> None:
    """3.5 s of host stall: 40 frames wait in the port, 311 are lost. 311 = 19 wraps of 16 and 7,
    so the counter steps by 8 and the reader counts 7 lost: its index falls 304 short. Half a
    second after the stall the stamps are the device's again (within a few ms), and the wheel
    rates of valid samples are the truck's. The cap took the 3.04 s rise for a late burst: the
    wheels came 3 s early, for several seconds (run 12 of the stress loop: 9.4 s, 36 m off)."""
    reader = WheelReader(interface="virtual", channel="stall-test", wheel_radius_m=RADIUS_M,
                         ticks_per_rev=TICKS_PER_REV)
    stall = (30.0, 3.5)
    true_t, stamps, rates = _drive(reader, stall, buffered=40, seconds=45.0, seed=3)
    lost = int(45.0 * RATE_HZ) - len(true_t)
    assert lost == 311 and len(stamps) == len(true_t)  # every frame read is a sample
    err, settled = _settled_errors(true_t, stamps, stall)
    assert np.max(np.abs(err[settled])) < 5e-3, np.max(np.abs(err[settled]))
    omega = SPEED_MPS / RADIUS_M
    ok = settled & np.isfinite(rates)
    assert ok.sum() > 0.9 * settled.sum()
    assert np.max(np.abs(rates[ok] / omega - 1.0)) < 0.02, (np.nanmin(rates), np.nanmax(rates))


@settings(max_examples=25, deadline=None)
@given(length_s=st.floats(0.3, 6.0), buffered=st.integers(0, 150), seed=st.integers(0, 99))
def test_after_any_stall_the_wheels_are_back_on_time_within_half_a_second(
        length_s: float, buffered: int, seed: int) -> None:
    """Whatever the stall loses — nothing, fewer than a wrap (the counter's step counts them),
    whole wraps and some (the index short), or a step beyond the reader's limit (the clock
    restarts) — the stamps are the device's again half a second after it."""
    reader = WheelReader(interface="virtual", channel="stall-test", wheel_radius_m=RADIUS_M,
                         ticks_per_rev=TICKS_PER_REV)
    stall = (30.0, length_s)
    true_t, stamps, _ = _drive(reader, stall, buffered=buffered, seconds=40.0, seed=seed)
    err, settled = _settled_errors(true_t, stamps, stall)
    assert np.max(np.abs(err[settled])) < 5e-3, np.max(np.abs(err[settled]))
