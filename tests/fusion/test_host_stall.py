"""A stalled host, from outside the pipeline: rows deleted from a simulated run.

The IMU is silent for 6 s while the truck drives, and the KVH and the wheels for the first 5 s
of it (their samples lost as well, as a tty or socket buffer drops them), so the dead reckoning
over the outage has a 5 s hole in both of its streams. It used to carry the first sample after
the hole back over it as if the truck had done that all along, with the covariance of a
continuous stream: 41 % of the time inside 3 sigma afterwards (seed 1).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fusion.dead_reckoning import DeadReckoning
from fusion.metrics import consistency
from fusion.pipeline import DEGRADED_HEADING_UNSEEN, PipelineConfig
from fusion.replay import replay
from fusion.sim import simulate


def _without(a: np.ndarray, start_s: float, end_s: float) -> np.ndarray:
    return a[~((a[:, 0] > start_s) & (a[:, 0] < end_s))]


@pytest.mark.parametrize("seed", [1])
def test_an_outage_with_holes_in_the_aiding_streams_stays_inside_3_sigma(seed: int) -> None:
    ds = simulate("ntu-loop", seed).dataset
    t0 = 150.0  # driving the loop
    ds = dataclasses.replace(ds, imu=_without(ds.imu, t0, t0 + 6.0),
                             yaw_gyro=_without(ds.yaw_gyro, t0, t0 + 5.0),
                             wheels=_without(ds.wheels, t0, t0 + 5.0))
    poses, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, "extended"))
    assert pipe.counters.gaps_bridged == 1
    inside = consistency(poses, ds.truth)
    assert min(inside.values()) >= 0.99, inside


@pytest.mark.parametrize(("seed", "start_s", "length_s"),
                         [(1, 120.0, 2.0), (1, 200.0, 4.0), (0, 120.0, 4.0), (2, 120.0, 6.0)])
def test_an_outage_of_every_stream_at_once_stays_inside_3_sigma(seed: int, start_s: float,
                                                                length_s: float) -> None:
    """Nothing at all for 2-6 s while driving (the whole host stalled and its buffers were
    dropped). The bridge used to extrapolate the last yaw rate with a heading sigma of 12 rad
    and leave the KVH's integral to cross the outage on its own; the first updates after it
    drew the heading sigma down to 0.3 deg while it was 8.6 deg off, its heading 31 % (61 %)
    of the time inside 3 sigma. Now the outage is crossed at the mean of the speed and yaw
    rate either side of it (the lookahead's wheels and IMU), as a hole is.

    Across the S-bend at 120 s (4 and 6 s) that crossing is 12° and 38° off. Put into the
    filter's heading, the first wheel updates drew its sigma from 26° to 0.5°: heading 28 %,
    velocity 37 % of the time inside 3 sigma. The crossing's heading is now kept beside the
    filter, as no aid can see it (fusion.unseen_heading), and the pose says it is degraded."""
    ds = simulate("ntu-loop", seed).dataset
    end = start_s + length_s
    ds = dataclasses.replace(ds, imu=_without(ds.imu, start_s, end),
                             yaw_gyro=_without(ds.yaw_gyro, start_s, end),
                             wheels=_without(ds.wheels, start_s, end))
    poses, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, "extended"))
    assert pipe.counters.gaps_bridged == 1
    inside = consistency(poses, ds.truth)
    assert min(inside.values()) >= 0.99, inside
    unseen_deg = np.degrees(np.sqrt(pipe.filter.unseen.var_rad2))
    assert unseen_deg > 1.0
    assert pipe.status()["unseen_heading_std_deg"] == pytest.approx(unseen_deg)
    assert pipe.degraded_reason == DEGRADED_HEADING_UNSEEN, (
        pipe.degraded_reason, unseen_deg)


def test_a_set_pose_heading_ends_the_unseen_heading_and_keeps_the_track_it_turned() -> None:
    ds = simulate("ntu-loop", 1).dataset
    ds = dataclasses.replace(ds, imu=_without(ds.imu, 120.0, 124.0),
                             yaw_gyro=_without(ds.yaw_gyro, 120.0, 124.0),
                             wheels=_without(ds.wheels, 120.0, 124.0))
    short = dataclasses.replace(ds, imu=ds.imu[ds.imu[:, 0] < 180.0],
                                yaw_gyro=ds.yaw_gyro[ds.yaw_gyro[:, 0] < 180.0],
                                wheels=ds.wheels[ds.wheels[:, 0] < 180.0])
    poses, pipe = replay(short, PipelineConfig.from_meta(ds.meta, "extended"))
    f = pipe.filter
    assert f.unseen.var_rad2 > 0.0
    before = poses[-1]
    true_yaw = np.radians(np.interp(pipe.filter.tj, ds.truth[:, 0], np.degrees(
        np.unwrap(np.radians(ds.truth[:, 9])))))
    pipe.set_pose(float(true_yaw))
    assert f.unseen.var_rad2 == 0.0
    P = f.ekf.P
    # The north/east sigmas keep what the unseen heading had done to the track.
    assert np.sqrt(P[0, 0] + P[1, 1]) >= 0.5 * np.hypot(before[10], before[11])


def test_dead_reckoning_crosses_a_hole_at_the_mean_and_counts_it() -> None:
    dr = DeadReckoning(0.0, 0.0, 0.0)
    dr.seed(10.0, 0.0)
    dr.speed(0.01, 10.0)
    dr.speed(4.01, 14.0)  # 4 s without a sample: 12 m/s on average, not 14
    dr.until(4.01)
    assert dr.distance_m == pytest.approx(0.1 + 4.0 * 12.0)
    assert dr.speed_holes.length_sum == pytest.approx(4.0 ** 4)
    assert dr.speed_holes.jump_var == pytest.approx((0.5 * 4.0 * 4.0) ** 2)
    # The yaw rate was never sampled: a hole from the start to the end.
    assert dr.rate_holes.length_sum == pytest.approx(4.01 ** 3)


def test_a_restart_on_the_road_keeps_the_unseen_heading() -> None:
    """Killed at 150 s, 26 s after an outage across the bend left its heading 12° off: the saved
    state keeps the unseen heading apart, and the restored filter publishes it again (folded
    into the saved covariance, the first wheel updates would draw it down as before)."""
    from fusion.sim_restart import replay_with_restart

    sim = simulate("ntu-loop", 0)
    ds = sim.dataset
    ds = dataclasses.replace(ds, imu=_without(ds.imu, 120.0, 124.0),
                             yaw_gyro=_without(ds.yaw_gyro, 120.0, 124.0),
                             wheels=_without(ds.wheels, 120.0, 124.0))
    sim = dataclasses.replace(sim, dataset=ds)
    cfg = PipelineConfig.from_meta(ds.meta, "extended")
    poses, first, second = replay_with_restart(sim, cfg, 150.0, 1.0)
    assert second.start_info.way == "restored-moving"
    assert second.filter.unseen.var_rad2 == pytest.approx(first.filter.unseen.var_rad2)
    assert second.degraded_reason == DEGRADED_HEADING_UNSEEN
    inside = consistency(poses[poses[:, 0] > 151.0], ds.truth)
    assert min(inside.values()) >= 0.99, inside


@pytest.mark.parametrize(("seed", "start_s"), [(2, 85.6), (0, 85.6)])
def test_an_imu_outage_in_a_curve_moves_the_imu_with_the_turned_lever(seed: int,
                                                                       start_s: float) -> None:
    """The IMU alone silent for 3 s in the 40° curve at 85 s (a host stall on the bench left
    this, the KVH and the wheels complete). The dead reckoning follows the road contact under
    the rear axle; the IMU sits 1.2 m ahead of it, so a turn moves the IMU by the lever turned
    with the truck as well (2 · 1.2 m · sin 20° = 0.8 m). The bridge moved it by the axle's
    path alone: 0.8 m off with a sigma of 0.3 m, 88 % of the time inside 3 sigma after it."""
    ds = simulate("ntu-loop", seed).dataset
    ds = dataclasses.replace(ds, imu=_without(ds.imu, start_s, start_s + 3.0))
    poses, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, "extended"))
    assert pipe.counters.gaps_bridged == 1
    truth = ds.truth
    assert truth is not None

    def error(t0: float, t1: float) -> np.ndarray:
        p = poses[(poses[:, 0] > t0) & (poses[:, 0] < t1)]
        return np.column_stack([p[:, c] - np.interp(p[:, 0], truth[:, 0], truth[:, c])
                                for c in (1, 2)])

    # What the crossing added to the horizontal error: once the delayed filter has crossed it
    # (the poses just after the outage have a sigma of tens of metres until then), against
    # just before it.
    added = error(start_s + 8.0, start_s + 10.0) - error(start_s - 0.5, start_s).mean(axis=0)
    assert float(np.max(np.hypot(added[:, 0], added[:, 1]))) < 0.2
    inside = consistency(poses, truth)
    assert min(inside.values()) >= 0.99, inside


@pytest.mark.parametrize(("seed", "start_s", "mcra"),
                         [(3, 88.0, True), (3, 120.0, False), (0, 140.5, True)])
def test_an_imu_outage_into_a_bend_leaves_the_attitude_inside_its_sigma(
        seed: int, start_s: float, mcra: bool) -> None:
    """The IMU alone silent for 3 s as the truck rolls into a bend (its rows cut from the
    dataset, as an outside reviewer did). The prediction carried the first sample's roll and
    pitch rates over the whole outage: 7° of roll with a sigma of 0.04° for the 3.5 s until
    the filter crossed it. Without MCRA's delay the filter levelled from the 50 ms the
    lookahead held: a tick-quantised speed slope over that put 4.7° into the roll with a sigma
    of 0.05°, and the run ended 181 m off. Into the banked bend at 140 s the bridge's heading
    came out 0.19° short, three sigma, for the rest of the run (heading 36 % inside 3 sigma):
    the KVH's rate was taken for the yaw rate with no body y rate at 4° of bank, and the dead
    reckoning carried each rate half a sample on."""
    ds = simulate("ntu-loop", seed).dataset
    ds = dataclasses.replace(ds, imu=_without(ds.imu, start_s, start_s + 3.0))
    poses, pipe = replay(ds, PipelineConfig.from_meta(ds.meta, "extended", mcra=mcra))
    assert pipe.counters.gaps_bridged == 1
    # The wheels are whole: none may fail the check against a gyro rate from before the bend.
    assert pipe.counters.wheels_implausible == 0
    truth = ds.truth
    assert truth is not None
    inside = consistency(poses, truth)
    assert min(inside.values()) >= 0.99, inside
    final = poses[-1]
    k = int(np.argmin(np.abs(truth[:, 0] - final[0])))
    assert np.hypot(final[1] - truth[k, 1], final[2] - truth[k, 2]) < 2.0
