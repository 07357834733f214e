"""Mounting rotations and the counter clock that removes receive jitter."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from drivers.health import RateMeter
from drivers.mounting import Mounting
from drivers.timing import CounterClock, Unwrapper


def test_identity_mounting_passes_through() -> None:
    m = Mounting()
    v = np.array([[1.0, 2.0, 3.0]])
    assert m.identity
    np.testing.assert_array_equal(m.to_vehicle(v), v)
    assert m.yaw_axis_factor == 1.0


def test_yaw_90_maps_device_x_to_vehicle_right() -> None:
    m = Mounting(yaw_deg=90)
    np.testing.assert_allclose(m.to_vehicle(np.array([1.0, 0, 0])), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(m.to_vehicle(np.array([0, 1.0, 0])), [-1, 0, 0], atol=1e-12)


def test_upside_down_flips_y_z_and_the_kvh_sign() -> None:
    m = Mounting(roll_deg=180)
    np.testing.assert_allclose(m.to_vehicle(np.array([1.0, 2, 3])), [1, -2, -3], atol=1e-12)
    assert m.yaw_axis_factor == pytest.approx(-1.0)


def test_zyx_order_and_inverse() -> None:
    m = Mounting(10, -20, 30)
    r = np.random.default_rng(0).normal(size=(5, 3))
    np.testing.assert_allclose(m.to_device(m.to_vehicle(r)), r, atol=1e-12)
    # pitch 90 (nose up): device x points to vehicle up (-z)
    np.testing.assert_allclose(Mounting(pitch_deg=90).to_vehicle(np.array([1.0, 0, 0])),
                               [0, 0, -1], atol=1e-12)


def test_one_vector_path_agrees_with_the_array_path() -> None:
    r = np.random.default_rng(1).normal(size=(20, 3))
    for m in (Mounting(), Mounting(10, -20, 30), Mounting(roll_deg=180)):
        one = [m.xyz_to_vehicle(*v) for v in r.tolist()]
        np.testing.assert_allclose(one, m.to_vehicle(r), rtol=0, atol=1e-15)


def test_tilted_single_axis_rejected() -> None:
    with pytest.raises(ValueError):
        Mounting(roll_deg=80).check_single_axis()


def test_counter_clock_removes_jitter() -> None:
    rng = np.random.default_rng(5)
    rate = 200.0
    clock = CounterClock(rate, latency_s=0.0)
    t0 = 1000.0
    errors = []
    naive = []
    i = 0
    while i < 4000:
        k = int(rng.integers(1, 8))  # frames arriving together
        idx = np.arange(i, i + k)
        true_t = t0 + idx / rate
        host = true_t[-1] + 0.002 + rng.exponential(0.004)  # always later, jittery
        got = np.array(clock.stamp(idx.tolist(), host))
        if i > 600:
            errors.extend(got - true_t)
            naive.extend(host - true_t)
        i += k
    err = np.abs(np.array(errors) - 0.002)  # the constant part (minimum delay) stays
    assert np.max(err) < 1e-3
    # stamping with the receipt time would be off by up to tens of ms
    assert np.max(np.abs(np.array(naive) - 0.002)) > 10e-3


def test_counter_clock_learns_a_nominal_rate() -> None:
    rng = np.random.default_rng(6)
    true_rate = 103.0  # a KVH 3 % fast
    clock = CounterClock(100.0, learn_rate=True)
    last = None
    for i in range(1, 1500):
        host = 50.0 + i / true_rate + rng.exponential(0.002)
        last = clock.stamp([i], host)
    assert clock.rate_hz == pytest.approx(true_rate, rel=2e-3)
    assert last is not None and abs(last[0] - (50.0 + 1499 / true_rate)) < 3e-3


def test_unwrapper_flags_jumps() -> None:
    u = Unwrapper(16, 8)
    idx, jump = u.unwrap([14, 15, 0, 1])
    assert idx == [1, 2, 3, 4] and jump == 0  # the very first sample starts an epoch
    idx, jump = u.unwrap([2, 12, 13])
    assert idx == [5, 6, 7] and jump == 1
    idx, jump = u.unwrap([13])  # a zero step is a discontinuity too
    assert idx == [8] and jump == 0


def test_rate_meter() -> None:
    m = RateMeter(window_s=1.0)
    for k in range(300):
        m.add(k * 0.01, 2)
    assert m.rate_hz(2.99) == pytest.approx(200.0, rel=0.02)
    assert m.rate_hz(10.0) == 0.0


def _stalled_reads(true_rate: float, stalls: list[tuple[float, float]], seconds: float,
                   seed: int, lost: int = 0) -> list[tuple[list[int], float, np.ndarray]]:
    """Reads of a device at ``true_rate``: each sample on its own, a jittery millisecond or two
    after it was measured, except in the host ``stalls`` (start, length); after one the
    backlog comes in bursts of 30 samples 5 ms apart until the reader has caught up, its
    first ``lost`` samples missing (an overrun: a counter-less device's count falls short).
    (indices as the reader counts them, receipt time, true times) per read."""
    rng = np.random.default_rng(seed)
    t0, n = 500.0, int(seconds * true_rate)
    reads: list[tuple[list[int], float, np.ndarray]] = []
    i = short = 0
    while i < n:
        ti = t0 + i / true_rate
        stall = [s for s in stalls if t0 + s[0] <= ti < t0 + s[0] + s[1]]
        if not stall:
            reads.append(([i - short], ti + 0.001 + rng.exponential(0.001), np.array([ti])))
            i += 1
            continue
        i += lost
        short += lost
        receipt = t0 + stall[0][0] + stall[0][1]  # the reader wakes, drains what is there
        while i < n and t0 + i / true_rate < receipt:
            k = i
            while k < min(n, i + 30) and t0 + k / true_rate < receipt:
                k += 1
            idx = np.arange(i, k)
            reads.append(((idx - short).tolist(), receipt + rng.exponential(0.0005),
                          t0 + idx / true_rate))
            i = k
            receipt += 0.005
    return reads


@pytest.mark.parametrize("learn", [False, True])
def test_counter_clock_dates_a_stalled_hosts_backlog_by_the_counter(learn: bool) -> None:
    """A host that stops reading for 0.4-5 s gets the samples measured meanwhile in bursts:
    their stamps stay on the device's grid (within a few ms), the learnt rate on the true one.
    A window of receipt time forgot the minimum over a stall and stamped the burst as it came
    (seconds late, then clamped flat); a least-squares rate leant to the late samples."""
    true_rate = 100.3 if learn else 100.0
    stalls = [(30.0, 1.9), (38.0, 0.4), (45.0, 5.0), (52.0, 0.4), (53.0, 1.2)]
    clock = CounterClock(100.0, learn_rate=learn)
    errors, rates = [], []
    for idx, host, true_t in _stalled_reads(true_rate, stalls, 70.0, 7):
        got = np.array(clock.stamp(idx, host))
        if true_t[0] > 500.0 + 25.0:
            errors.extend(got - true_t)
            rates.append(clock.rate_hz)
    err = np.array(errors)
    spread = err - np.median(err)
    assert np.max(np.abs(spread)) < 5e-3, (spread.min(), spread.max())
    assert np.max(np.abs(np.array(rates) / true_rate - 1.0)) < 1e-3


def test_counter_clock_follows_samples_lost_in_a_stall() -> None:
    """A counter-less device (the KVH's line count) that loses 40 lines in each stall: the
    offset's capped rise gives way once the lateness holds for a window, and the stamps are
    back on the device's time (within a few ms) from 3 s after each stall on. The learnt rate
    stays on the true one: fitted across the loss, it was 3 % slow."""
    stalls = [(30.0, 1.9), (45.0, 5.0)]
    clock = CounterClock(100.0, learn_rate=True)
    errors, rates = [], []
    for idx, host, true_t in _stalled_reads(100.3, stalls, 70.0, 8, lost=40):
        got = np.array(clock.stamp(idx, host))
        if true_t[0] > 525.0:
            rates.append(clock.rate_hz)
        after = [true_t[0] - 500.0 - (s + d) for s, d in stalls]
        if true_t[0] > 525.0 and not any(-d - 0.1 < a < 3.0 for a, (_, d) in zip(after, stalls,
                                                                              strict=True)):
            errors.extend(got - true_t)
    spread = np.array(errors) - np.median(errors)
    assert np.max(np.abs(spread)) < 5e-3, (spread.min(), spread.max())
    assert np.max(np.abs(np.array(rates) / 100.3 - 1.0)) < 1e-3, (min(rates), max(rates))


@pytest.mark.parametrize(("lost", "stalls"), [
    (320, [(30.0, 3.5), (45.0, 5.0)]),  # 20 wraps of a 4-bit counter: the run 12 stall
    (16, [(30.0, 1.9), (45.0, 0.4)]),   # one wrap
])
def test_counter_clock_restores_whole_counter_wraps_lost_in_a_stall(
        lost: int, stalls: list[tuple[float, float]]) -> None:
    """A 4-bit rolling counter that lost whole wraps in a stall reads as if nothing was lost:
    the index falls ``lost`` short, and the prompt frames after it come ``lost / rate`` late.
    Within half a second of each stall the index has moved on by the lost wraps and the stamps
    are on the device's time again (within a few ms). The rise was taken for a late burst and
    capped for two windows of the clock and more: the wheels stamped 3.2 s early for 9.4 s."""
    clock = CounterClock(100.0, learn_rate=True, wrap=16)
    errors, rates = [], []
    for idx, host, true_t in _stalled_reads(100.3, stalls, 70.0, 9, lost=lost):
        got = np.array(clock.stamp(idx, host))
        after = [true_t[0] - 500.0 - (s + d) for s, d in stalls]
        if true_t[0] > 525.0:
            rates.append(clock.rate_hz)
            if not any(-d - 0.1 < a < 0.5 for a, (_, d) in zip(after, stalls, strict=True)):
                errors.extend(got - true_t)
    spread = np.array(errors) - np.median(errors)
    assert np.max(np.abs(spread)) < 5e-3, (spread.min(), spread.max())
    assert np.max(np.abs(np.array(rates) / 100.3 - 1.0)) < 1e-3, (min(rates), max(rates))


@pytest.mark.parametrize("lost", [0, 40])
def test_a_small_counters_clock_keeps_bursts_and_partial_losses_as_before(lost: int) -> None:
    """With ``wrap`` set, a stall's late burst (nothing lost) keeps its stamps on the device's
    grid, and an index short by no whole number of wraps (40 of 16: a count that does not
    match the counter, as a counter-less device's) still moves the offset by the capped rise's
    own rule: two windows of the clock after each stall the stamps are within a few ms. The
    learnt rate stays on the true one: with a loss in each of two stalls 8 s apart the rate
    fitted across the second step came out 9 % slow."""
    stalls = [(30.0, 1.9), (38.0, 0.4), (45.0, 5.0), (52.0, 0.4), (53.0, 1.2)]
    clock = CounterClock(100.0, learn_rate=True, wrap=16)
    errors, rates = [], []
    for idx, host, true_t in _stalled_reads(100.3, stalls, 70.0, 10, lost=lost):
        got = np.array(clock.stamp(idx, host))
        after = [true_t[0] - 500.0 - (s + d) for s, d in stalls]
        settle = 5.0 if lost else 0.0
        if true_t[0] > 525.0:
            rates.append(clock.rate_hz)
            if not any(-d - 0.1 < a < settle for a, (_, d) in zip(after, stalls, strict=True)):
                errors.extend(got - true_t)
    spread = np.array(errors) - np.median(errors)
    assert np.max(np.abs(spread)) < 5e-3, (spread.min(), spread.max())
    assert np.max(np.abs(np.array(rates) / 100.3 - 1.0)) < 1e-3, (min(rates), max(rates))


def _busy_reads(true_rate: float, seconds: float, seed: int, lost_at_s: float, lost: int
                ) -> list[tuple[list[int], float, float]]:
    """Reads of a device on a busy host: each sample a jittery millisecond or two late, plus
    0-15 ms for stretches of 0.5-3 s (the host's load comes and goes); ``lost`` samples
    missing at ``lost_at_s`` (the count short). (indices, receipt time, true time) per read."""
    rng = np.random.default_rng(seed)
    edges = np.cumsum(rng.uniform(0.5, 3.0, 400))
    extra = rng.uniform(0.0, 0.015, 400)
    reads = []
    for i in range(int(seconds * true_rate)):
        t = i / true_rate
        short = lost if i >= int(lost_at_s * true_rate) else 0
        busy = float(extra[np.searchsorted(edges, t)])
        reads.append(([i - short], 100.0 + t + 0.001 + rng.exponential(0.001) + busy, t))
    return reads


@pytest.mark.parametrize("seed", range(4))
def test_a_busy_hosts_fits_never_replace_a_better_rate(seed: int) -> None:
    """A wheel node (crystal tolerance 1e-3, 2e-4 off) on a busy host, 40 samples lost at 25 s
    (the anchors cleared): the rate stays within 1.5e-3 of the true one throughout, the most a
    chance trend of the load (15 ms across the 20 s window) puts into a line that looks
    straight. When every fit was taken, the first ones and those through the few seconds after
    the loss included, it came out 6-12 % off; when a later fit needed only to span about as
    long, up to 3.6e-3."""
    clock = CounterClock(100.0, learn_rate=True, rate_tolerance=1e-3)
    errors = []
    for idx, host, _ in _busy_reads(100.02, 60.0, seed, lost_at_s=25.0, lost=40):
        clock.stamp(idx, host)
        errors.append(clock.rate_hz / 100.02 - 1.0)
    assert np.max(np.abs(errors)) < 1.5e-3, (min(errors), max(errors))


def test_a_quiet_hosts_wheel_node_rate_is_learnt() -> None:
    """The same node 5e-4 off its nominal, on a quiet host: the rate is learnt within 5e-5 by
    30 s (the nominal kept would be 10 times worse)."""
    rng = np.random.default_rng(4)
    clock = CounterClock(100.0, learn_rate=True, rate_tolerance=1e-3)
    for i in range(3000):
        clock.stamp([i], 100.0 + i / 100.05 + 0.001 + rng.exponential(0.001))
    assert abs(clock.rate_hz / 100.05 - 1.0) < 5e-5, clock.rate_hz


def test_a_queue_late_by_a_wrap_costs_only_its_own_stretch() -> None:
    """Nothing lost, but every frame 165 ms late for 1 s (a queue that stays behind): the
    clock takes it for a wrap lost (160 ms) and stamps those frames late; within half a second
    of the queue draining, the stamps are the device's again."""
    rng = np.random.default_rng(11)
    clock = CounterClock(100.0, learn_rate=True, rate_tolerance=1e-3, wrap=16)
    errors = []
    for i in range(4000):
        t = i / 100.0
        lag = 0.165 if 30.0 <= t < 31.0 else 0.0
        got = clock.stamp([i], 100.0 + t + 0.001 + rng.exponential(0.001) + lag)[0]
        if t > 25.0 and not 30.0 <= t < 31.5:
            errors.append(got - 100.0 - t)
    assert clock._shift == 16  # the wrong shift this test is about was made
    spread = np.array(errors) - np.median(errors)
    assert np.max(np.abs(spread)) < 5e-3, (spread.min(), spread.max())


def test_a_counter_too_fast_to_tell_from_jitter_is_refused() -> None:
    with pytest.raises(ValueError, match="cannot be told from receipt jitter"):
        CounterClock(1000.0, wrap=4)


def test_a_rescaled_clock_keeps_every_setting() -> None:
    """The bench's time scale makes a new clock per reader: every setting the constructor
    takes is kept (a copy that named each setting lost those added after it)."""
    params = [p for p in inspect.signature(CounterClock).parameters.values()
              if p.kind is inspect.Parameter.KEYWORD_ONLY]
    # a value unlike the default for each (a multiple of 16 for the wrap)
    kwargs = {p.name: (not p.default) if isinstance(p.default, bool) else p.default * 2 + 16
              for p in params}
    clock = CounterClock(10.0, **kwargs)
    clock.stamp([1, 2], 10.0)
    scaled = clock.rescaled(3.0)
    assert scaled.nominal_rate_hz == scaled.rate_hz == 30.0
    assert repr(vars(scaled)) == repr(vars(CounterClock(30.0, **kwargs)))
