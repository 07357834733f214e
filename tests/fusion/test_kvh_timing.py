"""The KVH's time stamps and silences, perturbed from outside the pipeline.

The KVH has no counter: the host stamps its lines at receipt, so its stamps wander by
milliseconds (a USB adapter, a busy machine; on the bench a pty proxy). Here the simulated
dataset's KVH stamps are moved before the pipeline sees them, or its rows deleted, as a real
link would do. Each test failed on the code before the fix: plausibility tests too tight for a
wandering stamp (every turn's samples rejected, the heading integral broken, its bias run away
to thousands of °/h by a source reset), a re-anchored KVH state that made the covariance
indefinite, and a yaw-gyro monitor that raised false alarms on clean data.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fusion.dataset import Dataset
from fusion.metrics import compute_metrics, consistency
from fusion.navfilter import _robust_slope
from fusion.pipeline import Pipeline, PipelineConfig
from fusion.replay import replay
from fusion.sim import simulate
from tests.fusion.streaming import feed

SEED = 2  # the bench's seed in tests/e2e/test_e2e_integrity.py


@pytest.fixture(scope="module")
def clean() -> Dataset:
    return simulate("ntu-loop", SEED).dataset


def wandering_stamps(ds: Dataset, span_s: float, seed: int) -> Dataset:
    """The KVH stamps late by an offset wandering over 0..``span_s`` (period 7 s) plus 3 ms
    of uniform jitter, kept increasing: what receipt stamping through a batching link gives."""
    y = ds.yaw_gyro.copy()
    t = y[:, 0]
    rng = np.random.default_rng(seed)
    late = span_s * (0.5 + 0.5 * np.sin(2.0 * math.pi * t / 7.0)) + rng.uniform(0, 0.003, len(t))
    y[:, 0] = np.maximum.accumulate(t + late + np.arange(len(t)) * 1e-9)
    return dataclasses.replace(ds, yaw_gyro=y)


def test_kvh_stamps_that_wander_by_20_ms_keep_the_filter_accurate_and_honest(clean) -> None:
    cfg = PipelineConfig.from_meta(clean.meta, "extended")
    base, _ = replay(clean, cfg)
    ds = wandering_stamps(clean, 0.02, 100 + SEED)
    poses, pipe = replay(ds, cfg)
    rms = compute_metrics(poses, ds.truth).rms_horizontal_m
    rms_clean = compute_metrics(base, clean.truth).rms_horizontal_m
    inside = consistency(poses, ds.truth)
    c = pipe.counters
    f = pipe.filter
    assert f is not None
    print(f"\nrms horizontal {rms:.3f} m (stamps exact: {rms_clean:.3f} m); inside 3 sigma "
          f"{inside}; KVH implausible {c.yaw_implausible}, resets {c.resets}; KVH bias "
          f"{math.degrees(f.kvh.bias_rad_s) * 3600:.1f} deg/h")
    # Every sample is a true reading a few ms late: none is implausible.
    assert c.yaw_implausible == 0
    assert min(inside.values()) >= 0.99, inside
    assert rms <= 2.0 * rms_clean, (rms, rms_clean)
    fp = cfg.filter
    assert abs(f.kvh.bias_rad_s) <= 3.0 * (fp.kvh_bias + fp.gyro_bias)


def test_kvh_stamps_jittered_by_3_ms_raise_no_gyro_alarm_and_no_reset(clean) -> None:
    ds = wandering_stamps(clean, 0.0, 200 + SEED)
    _, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, "extended"))
    # The yaw-gyro monitor used to take a turn's rate change seen a few ms apart by the two
    # gyros for a bias step of about 15 deg/h.
    assert pipe.counters.resets == 0


def _stream_until(ds: Dataset, cfg: PipelineConfig, end_s: float) -> Pipeline:
    pipe = Pipeline(cfg)
    for t in feed(pipe, ds):
        if t >= end_s:
            break
    return pipe


def test_kvh_silent_for_2_s_in_a_turn_comes_back_re_anchored(clean) -> None:
    truth = clean.truth
    assert truth is not None
    # The first moment the truck turns at more than 5 deg/s, after the start.
    yaw = np.unwrap(np.radians(truth[:, 9]))
    rate = np.gradient(yaw, truth[:, 0])
    t0 = float(truth[np.argmax((truth[:, 0] > 70.0) & (np.abs(rate) > math.radians(5.0))), 0])
    y = clean.yaw_gyro
    gone = (y[:, 0] > t0) & (y[:, 0] < t0 + 2.0)
    ds = dataclasses.replace(clean, yaw_gyro=y[~gone])
    cfg = PipelineConfig.from_meta(ds.meta, "extended")
    # Just after it is back: the re-anchored covariance must still be one.
    pipe = _stream_until(ds, cfg, t0 + 2.0 + 0.5 + pipe_delay(cfg))
    f = pipe.filter
    assert f is not None and f.tj > t0 + 2.0
    P = np.array(f.ekf.P)
    d = np.sqrt(np.diag(P))
    assert np.linalg.eigvalsh(P / np.outer(d, d)).min() > -1e-9
    poses, _ = replay(ds, cfg)
    inside = consistency(poses, ds.truth)
    assert min(inside.values()) >= 0.99, inside
    assert compute_metrics(poses, ds.truth).mean_abs_heading_deg < 0.1


def pipe_delay(cfg: PipelineConfig) -> float:
    """How far the delayed filter runs behind the newest IMU sample (s), with margin."""
    return cfg.mcra_params.frame_s + cfg.reorder_window_s + 0.5 if cfg.mcra else 1.0


def test_the_heading_drift_estimate_ignores_a_step() -> None:
    ramp = [(0.1 * i, 0.002 * 0.1 * i, 0.0) for i in range(30)]
    assert _robust_slope(ramp) == pytest.approx(0.002, rel=1e-9)
    # Flat, a jump of 0.1 rad, flat again: no drift at all, where least squares saw one.
    step = [(0.1 * i, 0.0 if i < 5 else 0.1, 0.0) for i in range(30)]
    assert _robust_slope(step) == pytest.approx(0.0, abs=1e-12)
    assert _robust_slope(step[:1]) == 0.0
