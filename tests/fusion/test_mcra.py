"""Streaming MCRA (fusion/mcra.py): the paper's behaviour, exactness, streaming and bad input."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusion.mcra import (
    WHITE_NOISE_FALSE_PRESENCE,
    Mcra,
    McraParams,
    white_noise_false_presence,
)

FS = 200.0
G0 = 9.80665
PAPER = McraParams()
SHORT = McraParams.with_frame(64)


def _split(params: McraParams, noisy: np.ndarray, part: np.ndarray,
           channels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Run MCRA on ``noisy``, then replay its gains on ``part`` (a linear component of it)."""
    mcra = Mcra(params, channels=channels, keep_gains=True)
    y = mcra.batch(noisy)
    shadow = Mcra(params, channels=channels, gains=mcra.gain_history).batch(part)
    return y, shadow


def _tone_db(params: McraParams, onset_frame: int, frames_after: int, seed: int = 3) -> float:
    """Energy (dB) left of a 0.05 m/s² 23.3 Hz tone in hop ``frames_after`` after its onset."""
    hop = params.frame_len(FS) // 2
    n = hop * (onset_frame + frames_after + 3)
    t = np.arange(n) / FS
    rng = np.random.default_rng(seed)
    tone = 0.05 * np.sin(2 * np.pi * 23.3 * t) * (t >= onset_frame * hop / FS)
    noisy = (tone + 0.01 * rng.standard_normal(n))[:, None]
    _, shadow = _split(params, noisy, tone[:, None])
    k = onset_frame + frames_after
    window = slice(k * hop, (k + 1) * hop)
    db = 10 * np.log10(np.mean(shadow[window, 0] ** 2) / np.mean(tone[window] ** 2))
    return float(db)


@pytest.mark.parametrize("params", [PAPER, SHORT], ids=["N700", "N64"])
def test_stationary_tone_removed_within_2L_frames(params: McraParams) -> None:
    """A vibration tone present from the start (paper Fig. 1) is at the floor after 2L frames."""
    L = Mcra(params).L
    db = _tone_db(params, onset_frame=0, frames_after=2 * L)
    floor_db = 20 * np.log10(params.floor)
    assert db < floor_db + 1.5, f"tone left at {db:.1f} dB, floor {floor_db:.1f} dB"


def test_tone_appearing_later_is_learned_within_2L_frames() -> None:
    """A tone that starts mid-stream is first kept (presence), then accepted as noise.

    The minimum search needs at most 2L frames to reach the new level (eqs. 3-6); after that
    the noise estimate converges with α_d (time constant 1/(1 - α_d) = 20 frames).
    """
    params = PAPER
    mcra = Mcra(params, channels=1)
    hop, L = mcra.hop, mcra.L
    onset = 20
    t = np.arange(hop * (onset + 4 * L)) / FS
    rng = np.random.default_rng(5)
    x = 0.05 * np.sin(2 * np.pi * 23.3 * t) * (t >= onset * hop / FS)
    x = (x + 0.01 * rng.standard_normal(t.size))[:, None]
    k = round(23.3 / FS * params.frame_len(FS))
    presence = []
    for i in range(0, x.shape[0], hop):
        mcra.push(x[i:i + hop])
        presence.append(mcra.presence[k, 0])
    assert presence[onset + 2] > 0.9           # the onset is seen as signal
    assert max(presence[onset + 2 * L:]) < 0.2  # ... and as noise after 2L frames
    kept_db = _tone_db(params, onset, 2, seed=5)
    late_db = _tone_db(params, onset, 2 * L + 30, seed=5)
    assert kept_db > -1.0
    assert late_db < 20 * np.log10(params.floor) + 1.5


def _level_imu(seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Level stationary IMU specific force (FRD: -g on z) with white noise and engine tones."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FS)) / FS
    clean = np.zeros((t.size, 3))
    clean[:, 2] = -G0
    noisy = clean + 0.005 * rng.standard_normal(clean.shape)
    for f, a in ((17.0, 0.03), (34.1, 0.02), (51.3, 0.01)):
        noisy += a * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi, 3)[None, :].T).T
    return clean, noisy


def test_gravity_survives() -> None:
    clean, noisy = _level_imu(120.0, seed=11)
    y = Mcra(PAPER).batch(noisy)
    assert abs(np.mean(y[:, 2]) - (-G0)) < 1e-3
    assert np.all(np.abs(np.mean(y[:, :2], axis=0)) < 1e-3)
    # and the noise is reduced at the same time
    assert np.mean((y - clean) ** 2) < 0.3 * np.mean((noisy - clean) ** 2)


def test_flushed_tail_is_reduced_like_the_rest() -> None:
    clean, noisy = _level_imu(100.0 + 123 / FS, seed=12)  # ends inside a hop
    err = Mcra(PAPER).batch(noisy) - clean
    tail = np.sqrt(np.mean(err[-(PAPER.frame_len(FS) // 2):] ** 2))
    middle = np.sqrt(np.mean(err[-20 * PAPER.frame_len(FS):-2 * PAPER.frame_len(FS)] ** 2))
    assert tail < 1.2 * middle, f"tail {tail:.4f} vs middle {middle:.4f} m/s² RMS"


def test_gravity_is_learned_as_noise_without_low_band_protection() -> None:
    """The trap the protection exists for: plain MCRA subtracts gravity."""
    _, noisy = _level_imu(120.0, seed=11)
    y = Mcra(McraParams(low_cut_hz=0.0)).batch(noisy)
    assert abs(np.mean(y[:, 2]) - (-G0)) > 1.0


def test_slow_specific_force_below_the_cutoff_is_kept() -> None:
    """A steady 0.2 Hz sway (below the 1 Hz cut-off) is stationary too, but is not removed."""
    clean, noisy = _level_imu(120.0, seed=17)
    t = np.arange(clean.shape[0]) / FS
    sway = np.zeros_like(clean)
    sway[:, 0] = 0.3 * np.sin(2 * np.pi * 0.2 * t)
    _, kept = _split(PAPER, noisy + sway, sway, channels=3)
    after = 2 * PAPER.frame_len(FS)  # past the start-up (the first frame initialises MCRA)
    rms = np.sqrt(np.mean((kept[after:, 0] - sway[after:, 0]) ** 2))
    assert rms < 0.003, f"sway distorted by {rms:.5f} m/s² RMS"


def test_white_noise_false_presence_matches_calibration() -> None:
    rate = white_noise_false_presence(PAPER, seed=7)
    assert 0.8 * WHITE_NOISE_FALSE_PRESENCE < rate < 1.25 * WHITE_NOISE_FALSE_PRESENCE
    # the rate is a property of δ: Cohen's δ = 5 flags (almost) nothing
    assert white_noise_false_presence(McraParams(delta=5.0), seed=7) < 0.001


def test_road_impact_keeps_its_energy() -> None:
    """A 0.3 s half-sine bump of 2 m/s² on the z axis after 60 s of warm-up passes through."""
    clean, noisy = _level_imu(90.0, seed=13)
    n = clean.shape[0]
    t = np.arange(n) / FS
    impact = np.zeros((n, 3))
    start = 60.0
    inside = (t >= start) & (t < start + 0.3)
    impact[inside, 2] = 2.0 * np.sin(np.pi * (t[inside] - start) / 0.3)
    y, shadow = _split(PAPER, noisy + impact, impact, channels=3)
    window = (t > start - 1) & (t < start + 1.3)
    kept = np.sum(shadow[window, 2] ** 2) / np.sum(impact[window, 2] ** 2)
    assert 0.9 < kept < 1.1, f"impact energy ratio {kept:.3f}"
    peak = np.max(y[window, 2] - clean[window, 2])
    assert abs(peak - 2.0) < 0.15


def test_gain_one_reproduces_input_exactly() -> None:
    rng = np.random.default_rng(2)
    x = rng.standard_normal((5000, 3)) * 0.1 + np.array([0.2, -0.1, -G0])
    for params in (PAPER, SHORT):
        assert np.array_equal(Mcra(params, gains=1.0).batch(x), x)
        assert np.array_equal(Mcra(replace(params, floor=1.0)).batch(x), x)


def test_window_overlap_add_is_exact_for_a_constant_gain() -> None:
    """sqrt(periodic Hann) squared sums to one at 50 % overlap: a gain g gives g·x."""
    rng = np.random.default_rng(4)
    x = rng.standard_normal((3000, 2))
    y = Mcra(McraParams(low_cut_hz=0.0), channels=2, gains=0.25).batch(x)
    np.testing.assert_allclose(y, 0.25 * x, atol=1e-12, rtol=0)


def _chunked(params: McraParams, x: np.ndarray, sizes: list[int]) -> np.ndarray:
    mcra = Mcra(params, channels=x.shape[1])
    out = []
    i = 0
    k = 0
    returned = 0
    while i < x.shape[0]:
        n = sizes[k % len(sizes)] if sizes else x.shape[0]
        assert mcra.emitted == returned
        got = mcra.push(x[i:i + n])
        out.append(got)
        returned += got.shape[0]
        i += n
        k += 1
    out.append(mcra.flush())
    return np.concatenate(out)


_SIGNAL = np.random.default_rng(9).standard_normal((4100, 3)) * 0.02 + np.array([0, 0, -G0])
_BATCH = {short: Mcra(SHORT if short else PAPER).batch(_SIGNAL) for short in (False, True)}


@settings(max_examples=30, deadline=None)
@given(sizes=st.lists(st.integers(min_value=0, max_value=900), min_size=1, max_size=12),
       short=st.booleans())
def test_streaming_equals_batch_for_any_chunking(sizes: list[int], short: bool) -> None:
    if not any(sizes):
        sizes = [*sizes, 1]
    params = SHORT if short else PAPER
    batch = _BATCH[short]
    assert batch.shape == _SIGNAL.shape
    assert np.array_equal(_chunked(params, _SIGNAL, sizes), batch)


def test_one_sample_pushes_equal_batch_and_latency_is_n_minus_1() -> None:
    x = _SIGNAL[:2000]
    mcra = Mcra(PAPER)
    final_at: list[int] = []
    out = []
    for k, row in enumerate(x):
        got = mcra.push_sample(tuple(row)) if k % 2 else mcra.push(x[k:k + 1])
        final_at.extend([k] * got.shape[0])
        out.append(got)
    delays = np.array(final_at) - np.arange(len(final_at))
    assert delays.max() == mcra.latency_samples == PAPER.frame_len(FS) - 1
    assert delays.min() == PAPER.frame_len(FS) // 2
    assert mcra.latency_s == pytest.approx(699 / 200)
    out.append(mcra.flush())
    assert np.array_equal(np.concatenate(out), Mcra(PAPER).batch(x))


def test_runs_of_one_sample_pushes_mixed_with_blocks_and_flush_equal_batch() -> None:
    """push_sample keeps its samples aside until a hop completes: runs of them (shorter and
    longer than a hop) between block pushes, the count, and a flush mid-hop lose nothing."""
    x = _SIGNAL[:1500]
    mcra = Mcra(PAPER)
    out, k = [], 0
    for run, block in ((3, 10), (349, 0), (500, 1), (7, 200)):
        for row in x[k:k + run]:
            out.append(mcra.push_sample(row.tolist()))
        k += run
        assert mcra.pushed == k
        out.append(mcra.push(x[k:k + block]))
        k += block
    for row in x[k:k + 20]:  # pending when the stream ends
        out.append(mcra.push_sample(row.tolist()))
    k += 20
    assert mcra.pushed == k
    out.append(mcra.flush())
    assert np.array_equal(np.concatenate(out), Mcra(PAPER).batch(x[:k]))


def test_a_bad_one_sample_push_after_pending_ones_names_its_index() -> None:
    mcra = Mcra(PAPER, names=("ax", "ay", "az"))
    for row in _SIGNAL[:5]:
        mcra.push_sample(row.tolist())
    with pytest.raises(ValueError, match=r"channel ax sample 5 is"):
        mcra.push_sample([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"expected 3 values, got 2"):
        mcra.push_sample([0.0, 0.0])
    # A sum that overflows is no reason to reject finite values.
    mcra.push_sample([1e308, 1e308, 0.0])
    assert mcra.pushed == 6


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_rejected_naming_channel_and_sample(bad: float) -> None:
    mcra = Mcra(PAPER, names=("ax", "ay", "az"))
    mcra.push(_SIGNAL[:100])
    x = _SIGNAL[100:200].copy()
    x[7, 1] = bad
    with pytest.raises(ValueError, match=r"channel ay sample 107 is"):
        mcra.push(x)
    with pytest.raises(ValueError, match=r"channel az sample 100 is"):
        mcra.push_sample((0.0, 0.0, bad))
    # nothing of the rejected pushes was taken: the stream continues as if they never happened
    rest = mcra.push(_SIGNAL[100:])
    expected = Mcra(PAPER).push(_SIGNAL)
    assert np.array_equal(rest, expected)


@pytest.mark.parametrize("value", [0.0, -G0, 1e6])
def test_constant_input_gives_finite_output(value: float) -> None:
    for params in (PAPER, McraParams(low_cut_hz=0.0), SHORT):
        x = np.full((3000, 3), value)
        y = Mcra(params).batch(x)
        assert np.all(np.isfinite(y))
        if params.low_cut_hz > 0:  # protected: a constant is the baseline and is kept
            assert np.max(np.abs(y - value)) <= 1e-9 * max(1.0, abs(value))
    assert np.array_equal(Mcra(PAPER).batch(np.zeros((3000, 3))), np.zeros((3000, 3)))


def test_time_constants_are_rescaled_with_the_frame() -> None:
    a_s, a_p, a_d, L = SHORT.effective(FS)
    assert a_s == pytest.approx(0.8 ** (32 / 350))
    assert a_p == pytest.approx(0.1 ** (32 / 350))
    assert a_d == pytest.approx(0.95 ** (32 / 350))
    assert round(15 * 350 / 32) == L
    assert PAPER.effective(FS) == pytest.approx((0.8, 0.1, 0.95, 15))


def test_diagnostics_shapes_and_cutoff() -> None:
    mcra = Mcra(PAPER)
    mcra.push(_SIGNAL)
    assert mcra.noise_power.shape == mcra.presence.shape == (351, 3)
    assert mcra.frequencies_hz[1] == pytest.approx(200 / 700)
    assert mcra.cutoff_bins == 4  # 0, 0.286, 0.571 and 0.857 Hz are below 1 Hz
    assert np.all(mcra.gain[:4] == 1.0)
    assert not np.all(mcra.gain[4:] == 1.0)
    assert np.all((mcra.presence >= 0) & (mcra.presence <= 1))


@pytest.mark.parametrize("kwargs", [
    {"frame_s": 0.0}, {"frame_s": float("nan")}, {"alpha_s": 1.0}, {"alpha_d": 0.0},
    {"L": 0}, {"delta": 1.0}, {"low_cut_hz": -1.0}, {"floor": 1.5},
])
def test_bad_parameters_are_rejected(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        McraParams(**kwargs)


def test_bad_shapes_are_rejected() -> None:
    mcra = Mcra(PAPER)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        mcra.push(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="below Nyquist"):
        Mcra(McraParams(low_cut_hz=150.0))


@pytest.mark.parametrize("rate_hz", [100.0, 104.0, 200.0, 400.0])
def test_the_frame_is_a_duration_whatever_the_imu_rate(rate_hz: float) -> None:
    # A 104 Hz IMU with a frame counted in samples had 6.7 s of latency; a duration keeps 3.5 s.
    mcra = Mcra(PAPER, channels=3, rate_hz=rate_hz)
    assert mcra.latency_s == pytest.approx(3.5, abs=1.5 / rate_hz)
    assert mcra.hop * 2 == mcra.frame_len
    # The hop lasts the reference 1.75 s at every rate, so the paper's factors hold as stated.
    assert (mcra.alpha_s, mcra.alpha_p, mcra.alpha_d) == pytest.approx((0.8, 0.1, 0.95),
                                                                       rel=5e-3)
    assert mcra.L == 15
