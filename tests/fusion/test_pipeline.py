"""The pipeline on simulated runs: truth agreement, predictor, gating, determinism, bad input."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from fusion.counters import Counters
from fusion.dataset import Dataset, FloatArray
from fusion.horizon import DelayedHorizon
from fusion.mcra import Mcra
from fusion.measurements import ImuSample, NavState, WheelSample, YawGyroSample
from fusion.metrics import compute_metrics
from fusion.pipeline import PassThrough, Pipeline, PipelineConfig, make_denoiser
from fusion.pose import estimate_row
from fusion.replay import replay
from fusion.sim import SensorErrors, SimRun, SlipEpisode, simulate

END_S = 110.0  # 60 s alignment and 50 s of the loop keep the tests quick


def _cut(ds: Dataset, end_s: float = END_S) -> Dataset:
    def keep(a: np.ndarray) -> np.ndarray:
        return a[a[:, 0] <= end_s]
    assert ds.truth is not None
    return Dataset(imu=keep(ds.imu), yaw_gyro=keep(ds.yaw_gyro), wheels=keep(ds.wheels),
                   meta=ds.meta, truth=keep(ds.truth))


@pytest.fixture(scope="module")
def run() -> SimRun:
    return simulate("ntu-loop", seed=3)


@pytest.fixture(scope="module")
def short(run: SimRun) -> Dataset:
    return _cut(run.dataset)


def test_free_ins_on_noise_free_imu_follows_the_simulator_truth(run: SimRun) -> None:
    ds = _cut(run.dataset)
    clean = replace(ds, imu=run.clean_imu[run.clean_imu[:, 0] <= END_S])
    poses, _ = replay(clean, PipelineConfig.from_meta(ds.meta, "paper", mcra=False, free=True))
    assert ds.truth is not None
    m = compute_metrics(poses, ds.truth)
    assert m.distance_m > 300.0
    assert m.final_horizontal_m < 0.05
    assert m.mean_abs_down_m < 0.05
    assert max(m.mean_abs_vn_mps, m.mean_abs_ve_mps, m.mean_abs_vd_mps) < 2e-3
    assert m.mean_abs_heading_deg < 1e-3
    # ...and with the real sensor errors the free INS drifts away (the test can fail).
    noisy, _ = replay(ds, PipelineConfig.from_meta(ds.meta, "paper", mcra=False, free=True))
    assert compute_metrics(noisy, ds.truth).final_horizontal_m > 10 * m.final_horizontal_m


@pytest.mark.parametrize("mode", ["paper", "extended"])
def test_aided_modes_bound_the_error(short: Dataset, mode: str) -> None:
    poses, pipe = replay(short, PipelineConfig.from_meta(short.meta, mode, mcra=True))
    assert short.truth is not None
    m = compute_metrics(poses, short.truth)
    assert m.mean_abs_north_m < 1.0 and m.mean_abs_east_m < 1.0
    assert m.mean_abs_vn_mps < 0.05 and m.mean_abs_ve_mps < 0.05
    assert m.mean_abs_heading_deg < 0.2
    assert np.isfinite(poses).all()
    assert pipe.counters.updates > 50 and pipe.state == NavState.NAVIGATING
    last = pipe.last_estimate
    assert last is not None and last.t == poses[-1, 0]
    status = pipe.status()
    assert status["state"] == "navigating" and status["mode"] == mode
    assert (np.diff(poses[:, 0]) > 0).all()


def _imu_rows(pipe: Pipeline, ds: Dataset) -> Iterator[list[float]]:
    """Push the aiding samples of ``ds`` in time order (KVH, then wheels, then IMU at equal
    times) and yield each IMU row at its place, for the caller to push."""
    events: list[tuple[float, int, list[float]]] = []
    for kind, arr in ((0, ds.yaw_gyro), (1, ds.wheels), (2, ds.imu)):
        events.extend((r[0], kind, r) for r in arr.tolist())
    events.sort(key=lambda e: (e[0], e[1]))
    for _, kind, r in events:
        if kind == 0:
            pipe.push_yaw_gyro(YawGyroSample(r[0], r[1]))
        elif kind == 1:
            pipe.push_wheels(WheelSample(r[0], r[1], r[2]))
        else:
            yield r


def _stream(ds: Dataset, config: PipelineConfig) -> np.ndarray:
    """Feed a dataset through the streaming API in time order."""
    pipe = Pipeline(config)
    rows = []
    for r in _imu_rows(pipe, ds):
        est = pipe.push_imu(ImuSample(*r))
        if est is not None:
            rows.append(estimate_row(est))
    return np.array(rows)


def test_streaming_equals_batch_and_replays_are_bit_identical(short: Dataset) -> None:
    ds = _cut(short, 75.0)
    cfg = PipelineConfig.from_meta(ds.meta, "extended", mcra=True)
    a, _ = replay(ds, cfg)
    b, _ = replay(ds, PipelineConfig.from_meta(ds.meta, "extended", mcra=True))
    assert a.shape[0] > 1000
    assert a.tobytes() == b.tobytes()
    streamed = _stream(ds, PipelineConfig.from_meta(ds.meta, "extended", mcra=True))
    assert streamed.tobytes() == a.tobytes()


@pytest.mark.parametrize("mcra", [False, True])
def test_output_predictor_agrees_with_the_delayed_filter(short: Dataset, mcra: bool) -> None:
    """The pose published at t_k is the raw-IMU prediction; when the delayed filter reaches
    t_k its own state (denoised IMU and the aiding up to t_k) must agree with it."""
    ds = _cut(short, 90.0)
    cfg = PipelineConfig.from_meta(ds.meta, "extended", mcra=mcra, free=not mcra)
    pipe = Pipeline(cfg)
    published: dict[int, tuple[float, ...]] = {}
    filtered: dict[int, tuple[float, ...]] = {}
    for r in _imu_rows(pipe, ds):
        j_before = pipe.filter_index
        est = pipe.push_imu(ImuSample(*r))
        if est is not None:
            published[pipe.imu_index] = (est.vn, est.ve, est.vd, est.yaw_rad)
        if pipe.nav is not None and pipe.filter_index != j_before:
            nav = pipe.nav
            filtered[pipe.filter_index] = (nav.vn, nav.ve, nav.vd, nav.euler()[2])
    common = sorted(set(published) & set(filtered))
    assert len(common) > 3000
    diff = np.array([np.subtract(published[k], filtered[k]) for k in common])
    diff[:, 3] = (diff[:, 3] + math.pi) % (2 * math.pi) - math.pi
    assert pipe.delay_samples == (699 if mcra else 0)
    if mcra:
        assert np.percentile(np.abs(diff[:, :3]), 95) < 0.02
        assert np.max(np.abs(diff[:, 3])) < math.radians(0.05)
    else:  # same samples, no corrections: the two integrations are the same to round-off
        assert np.max(np.abs(diff[:, :3])) < 1e-6
        assert np.max(np.abs(diff[:, 3])) < 1e-7


def test_a_long_reorder_window_keeps_the_predictor_on_its_base(short: Dataset) -> None:
    """The bench scales the reorder window with its speed: the filter then lags seconds behind,
    and the predictor's ring must still hold the filter's sample (free INS: the two integrate
    the same samples: over a 3 s lag the predictor differs from the filter by under a mm)."""
    ds = _cut(short, 80.0)
    poses = []
    for window_s in (0.05, 3.0):
        cfg = replace(PipelineConfig.from_meta(ds.meta, "paper", mcra=False, free=True),
                      reorder_window_s=window_s)
        poses.append(replay(ds, cfg)[0])
    assert poses[0].shape == poses[1].shape and poses[0].shape[0] > 3000
    assert np.max(np.abs(poses[1][:, 1:7] - poses[0][:, 1:7])) < 0.005  # m, m/s


def test_gating_rejects_a_slipping_wheel() -> None:
    slip = (SlipEpisode(start_s=80.0, duration_s=3.0, slip_ratio=0.4, wheel="both"),)
    ds = _cut(simulate("ntu-loop", seed=5, errors=SensorErrors(slip_episodes=slip)).dataset,
              100.0)
    assert ds.truth is not None
    gated, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, "extended", mcra=False))
    wheels = pipe.filter.sources["wheels"] if pipe.filter is not None else None
    assert wheels is not None and wheels.rejected >= 5
    # Only the slipping source was rejected; the others went on being fused.
    assert pipe.filter is not None and pipe.filter.sources["heading"].rejected == 0
    cfg = PipelineConfig.from_meta(ds.meta, "extended", mcra=False)
    cfg.filter = cfg.filter.without_gates()
    ungated, pipe2 = replay(ds, cfg)
    assert pipe2.counters.updates_gated == 0
    e_gated = compute_metrics(gated, ds.truth)
    e_ungated = compute_metrics(ungated, ds.truth)
    assert e_gated.final_horizontal_m < 1.0
    assert e_ungated.final_horizontal_m > 2.0 * e_gated.final_horizontal_m


def test_bad_input_is_counted_never_crashes_never_nan(short: Dataset) -> None:
    ds = _cut(short, 80.0)
    pipe = Pipeline(PipelineConfig.from_meta(ds.meta, "extended", mcra=True))
    rows = []
    rng = np.random.default_rng(0)
    wheels = {round(r[0], 3): r for r in ds.wheels.tolist()}
    kvh = {round(r[0], 3): r for r in ds.yaw_gyro.tolist()}
    for i, r in enumerate(ds.imu.tolist()):
        t = r[0]
        if 70.0 < t < 71.0:
            continue  # an IMU gap of one second
        if i % 997 == 0:
            pipe.push_imu(ImuSample(t - 0.5, *r[1:]))  # time going backwards
        if i % 1499 == 0:
            pipe.push_imu(ImuSample(t + 1e-4, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0))
        w = wheels.get(round(t, 3))
        if w is not None and t < 75.0:  # the wheel node stops at 75 s
            slip = 3.0 / 0.36 if rng.random() < 0.02 else 0.0
            pipe.push_wheels(WheelSample(w[0], w[1] + slip, w[2] + slip))
        k = kvh.get(round(t, 3))
        if k is not None:
            pipe.push_yaw_gyro(YawGyroSample(k[0], k[1], valid=i % 500 != 0))
            if i % 700 == 0:
                pipe.push_yaw_gyro(YawGyroSample(k[0] - 10.0, k[1]))  # far too late
        est = pipe.push_imu(ImuSample(*r))
        if est is not None:
            rows.append(estimate_row(est))
    c = pipe.counters
    assert c.imu_backwards > 0 and c.imu_nonfinite > 0 and c.imu_gaps >= 1
    assert c.yaw_invalid > 0 and c.yaw_backwards > 0
    assert np.isfinite(np.array(rows)).all()
    assert pipe.state == NavState.DEGRADED  # no wheels for 5 s
    assert ds.truth is not None
    m = compute_metrics(np.array(rows), ds.truth)
    assert m.final_horizontal_m < 5.0


def test_heading_keeps_being_aided_when_the_wheels_stop(short: Dataset) -> None:
    ds = _cut(short, 95.0)
    assert ds.truth is not None

    def run(kvh_until: float) -> tuple[Pipeline, np.ndarray]:
        cut = replace(ds, wheels=ds.wheels[ds.wheels[:, 0] <= 75.0],
                      yaw_gyro=ds.yaw_gyro[ds.yaw_gyro[:, 0] <= kvh_until])
        poses, pipe = replay(cut, PipelineConfig.from_meta(ds.meta, "extended", mcra=False))
        return pipe, poses

    with_kvh, poses = run(95.0)
    without, _ = run(75.0)
    assert with_kvh.state == NavState.DEGRADED and without.state == NavState.DEGRADED
    # 20 s of heading-only updates, one per 20 KVH samples (5 Hz).
    assert with_kvh.counters.updates - without.counters.updates > 80
    assert compute_metrics(poses, ds.truth).mean_abs_heading_deg < 0.1
    assert np.isfinite(poses).all()


class _DelayedPassThrough:
    """MCRA's 3.5 s latency without changing the samples (a Denoiser of its own: the
    compiled PassThrough cannot be subclassed from interpreted code)."""

    latency_samples = 699

    def push_sample(self, values: list[float]) -> FloatArray:
        return PassThrough().push_sample(values)


class _OneAtATime:
    """MCRA as a Denoiser without the block calls: the horizon pushes it sample by sample."""

    def __init__(self, mcra: Mcra) -> None:
        self.mcra = mcra
        self.latency_samples = mcra.latency_samples

    def push_sample(self, values: list[float]) -> FloatArray:
        return self.mcra.push_sample(values)


def test_mcra_pushed_a_block_at_a_time_gives_the_poses_of_one_sample_at_a_time(
        short: Dataset) -> None:
    """The horizon keeps a hop of samples and pushes them at once: bit-identical poses."""
    config = PipelineConfig.from_meta(short.meta, "extended", mcra=True, free=True)
    rows = []
    for blocks in (True, False):
        mcra = make_denoiser(config)
        assert isinstance(mcra, Mcra)
        pipe = Pipeline(config, denoiser=mcra if blocks else _OneAtATime(mcra))
        rows.append([estimate_row(e) for r in short.imu.tolist()
                     if (e := pipe.push_imu(ImuSample(*r))) is not None])
    assert len(rows[0]) > 1000 and rows[0] == rows[1]


def test_the_horizon_pushes_mcra_blocks_when_its_hops_complete() -> None:
    """Its output comes at the same samples as one sample at a time, also from an MCRA that
    had samples before (the first block completes its hop)."""
    x = np.random.default_rng(5).standard_normal((2000, 3)).tolist()
    emitted = []
    for blocks in (True, False):
        mcra = Mcra()
        for r in x[:123]:
            mcra.push_sample(r)
        horizon = DelayedHorizon(mcra if blocks else _OneAtATime(mcra), 0.1, Counters())
        seen = []
        for r in x[123:]:
            horizon.warm(*r)
            seen.append(mcra.emitted)
        emitted.append(seen)
    assert emitted[0] == emitted[1] and emitted[0][-1] > 1000


def test_predictor_over_the_mcra_horizon_is_exact_on_clean_data(run: SimRun) -> None:
    """Same samples for predictor and filter, 3.5 s apart, through turns: the pre-integrated
    prediction equals the filter's own strapdown to far below the sensor errors."""
    ds = _cut(run.dataset, 100.0)
    imu = run.clean_imu[run.clean_imu[:, 0] <= 100.0]
    pipe = Pipeline(PipelineConfig.from_meta(ds.meta, "extended", mcra=False, free=True),
                    denoiser=_DelayedPassThrough())
    assert pipe.delay_samples == 699
    published: dict[int, tuple[float, ...]] = {}
    diffs = []
    for r in imu.tolist():
        j_before = pipe.filter_index
        est = pipe.push_imu(ImuSample(*r))
        if est is not None:
            published[pipe.imu_index] = (est.vn, est.ve, est.vd, est.north_m, est.yaw_rad)
        nav = pipe.nav
        if nav is not None and pipe.filter_index != j_before and pipe.filter_index in published:
            p = published[pipe.filter_index]
            north = pipe.frame.ned(nav.lat, nav.lon, nav.h)[0]
            diffs.append((p[0] - nav.vn, p[1] - nav.ve, p[2] - nav.vd, p[3] - north,
                          math.remainder(p[4] - nav.euler()[2], 2 * math.pi)))
    d = np.abs(np.array(diffs))
    assert d.shape[0] > 6000
    assert d[:, :3].max() < 5e-4  # m/s
    assert d[:, 3].max() < 2e-3  # m
    assert d[:, 4].max() < 2e-6  # rad


def test_set_pose_resets_the_heading_after_alignment(short: Dataset) -> None:
    ds = _cut(short, 80.0)
    pipe = Pipeline(PipelineConfig.from_meta(ds.meta, "extended", mcra=False))
    assert ds.truth is not None
    truth = {round(r[0], 3): r for r in ds.truth.tolist()}
    errors = []
    for r in _imu_rows(pipe, ds):
        t = r[0]
        est = pipe.push_imu(ImuSample(*r))
        # Navigation starts as the truck moves off (at 60 s; the rest detector sees it
        # within a second).
        assert est is not None or t <= 61.0
        if est is not None and abs(t - 70.0) < 1e-9:
            pipe.set_pose(est.yaw_rad + math.radians(5.0))
        if est is not None and t > 70.5:
            errors.append(math.degrees(est.yaw_rad) - truth[round(t, 3)][9])
    # The heading follows the request and the KVH aiding keeps it there (heading itself is
    # unobservable), the wheels and KVH go on being fused.
    assert len(errors) > 1500
    assert np.allclose(errors, 5.0, atol=0.1)
    assert pipe.counters.updates_gated < 5
    assert np.isfinite(pipe.ekf.P).all() if pipe.ekf is not None else False


def test_set_position_moves_the_pose_before_and_after_alignment(short: Dataset) -> None:
    ds = _cut(short, 80.0)
    cfg = PipelineConfig.from_meta(ds.meta, "extended", mcra=True)
    lat0 = math.radians(ds.meta.origin.latitude_deg)
    rm = 6335439.0  # meridian radius near the equator, m: 10 m north is 10 / rm rad
    pipe = Pipeline(cfg)
    assert ds.truth is not None
    truth = {round(r[0], 3): r for r in ds.truth.tolist()}
    pipe.set_position(lat0 + 10.0 / rm, None, ds.meta.origin.height_m + 2.0)  # while waiting
    start: list[float] = []
    moved: list[tuple[float, float, float]] = []
    for r in _imu_rows(pipe, ds):
        t = r[0]
        est = pipe.push_imu(ImuSample(*r))
        if est is None:
            continue
        ref = truth[round(t, 3)]
        if not start:
            start = [est.north_m - ref[1], est.east_m - ref[2], est.down_m - ref[3]]
        if abs(t - 70.0) < 1e-9:
            # 5 m east of where the pose is now (the filter runs 3.5 s behind this).
            pipe.set_position(None, est.longitude_rad + 5.0 / (6378137.0 * math.cos(lat0)))
        if t > 70.0 + 1e-9:
            moved.append((est.north_m - ref[1], est.east_m - ref[2], est.down_m - ref[3]))
    assert np.allclose(start, [10.0, 0.0, -2.0], atol=0.05)
    err = np.array(moved)
    assert err.shape[0] > 1500
    # Position is unobservable from the aiding: the offsets stay where they were set.
    assert np.allclose(err[:, 0], 10.0, atol=0.3) and np.allclose(err[:, 2], -2.0, atol=0.3)
    assert np.allclose(err[:, 1], 5.0, atol=0.3)
    assert pipe.ekf is not None and np.isfinite(pipe.ekf.P).all()


def test_wheel_frames_between_imu_samples_are_not_gated(short: Dataset) -> None:
    # CAN frames arrive at any phase of the IMU's clock; the simulator's lie on its grid. A
    # frame just after an IMU sample is fused at the next one, and the KVH heading it is fused
    # with must be taken at that time too (it was taken at the frame's: ~15 % gated).
    for shift_s in (0.0002, 0.0008, 0.0031):
        wheels = short.wheels.copy()
        wheels[:, 0] += shift_s
        moved = dataclasses.replace(short, wheels=wheels)
        _, pipe = replay(moved, PipelineConfig.from_meta(moved.meta, "extended", mcra=False))
        assert pipe.counters.updates > 400
        assert pipe.counters.updates_gated <= 2, shift_s


@pytest.fixture(scope="module")
def loop2() -> Dataset:
    return simulate("ntu-loop", 2).dataset


@pytest.mark.parametrize("offset_s, gap_s", [(-0.0009, 5.03), (0.0, 5.03), (0.0009, 3.0),
                                             (-0.002, 3.0)])
def test_an_outage_bridged_keeps_the_covariance_a_covariance(loop2: Dataset, offset_s: float,
                                                             gap_s: float) -> None:
    """The bench found it: the IMU's stamps a millisecond before the aiding's (what a reader's
    latency estimate gives) and an outage at 110 s left a covariance with a negative
    eigenvalue after the bridge, which grew until the heading's variance went negative and
    its error left 3 sigma for a minute. The IMU rows are shifted and cut here, as a device
    and its reader would leave them."""
    from fusion.metrics import consistency

    imu = loop2.imu.copy()
    imu[:, 0] += offset_s
    imu = imu[~((imu[:, 0] > 110.0) & (imu[:, 0] < 110.0 + gap_s))]
    poses, pipe = replay(replace(loop2, imu=imu),
                         PipelineConfig.from_meta(loop2.meta, "extended", True))
    assert loop2.truth is not None and pipe.filter is not None
    assert pipe.counters.gaps_bridged == 1
    assert np.linalg.eigvalsh(pipe.filter.ekf.P).min() > -1e-12
    assert min(consistency(poses, loop2.truth).values()) >= 0.99


def test_a_state_that_stops_being_a_number_is_counted_with_its_time(short: Dataset) -> None:
    # Nothing valid in a sample can do this (the codecs and the dataset reader bound every
    # value), so the state is spoiled directly: navigation starts again, and the time is kept
    # for the replay command to name (daemon/commands/replay.py exits 65 with it).
    ds = _cut(short, 75.0)
    pipe = Pipeline(PipelineConfig.from_meta(ds.meta, "extended", mcra=False))
    spoiled_t = math.nan
    for r in _imu_rows(pipe, ds):
        pipe.push_imu(ImuSample(*r))
        if math.isnan(spoiled_t) and pipe.filter is not None and r[0] > 70.0:
            pipe.filter.nav.vn = math.nan
            spoiled_t = r[0]
    assert pipe.counters.nonfinite_estimates >= 1
    assert spoiled_t <= pipe.nonfinite_t < spoiled_t + 0.1


@pytest.mark.parametrize("left_gain", [0.0, 0.9])
def test_a_wheel_that_disagrees_with_the_gyro_is_no_measurement(left_gain: float) -> None:
    """The left encoder stuck at zero (or 10 % low) for 20 s at 7.5 m/s, changed in the
    dataset as an outside reviewer did: the wheels' speed difference turns the truck by 4.7
    (0.47) rad/s while the gyros say it drives straight. Taken as velocity, the run ended
    84 m (9 m) off inside a sigma of 0.6 m (0.8 m), still navigating."""
    from fusion.metrics import consistency

    ds = simulate("ntu-loop", 3).dataset
    wheels = ds.wheels.copy()
    during = (wheels[:, 0] >= 150.0) & (wheels[:, 0] < 170.0)
    wheels[during, 1] *= left_gain
    poses, pipe = replay(dataclasses.replace(ds, wheels=wheels),
                         PipelineConfig.from_meta(ds.meta, "extended"))
    assert pipe.counters.wheels_implausible >= 0.95 * during.sum()
    truth = ds.truth
    assert truth is not None
    inside = consistency(poses, truth)
    assert min(inside.values()) >= 0.99, inside
    metrics = compute_metrics(poses, truth)
    assert metrics.final_horizontal_m < 1.0
