"""The in-motion start (fusion.start): the first state of a truck already driving in a curve.

On error-free sensors the start state must be the truth at the start time to what the window's
averaging leaves: the IMU sits a lever arm ahead of and above the rear axle the wheels measure,
so in a curve its velocity is not the axle's (``ω × r``), its specific force holds a
centripetal term of its own (``ω × (ω × r)``), and its path is not the axle's.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fusion.dataset import Dataset, DatasetMeta
from fusion.earth import LocalFrame
from fusion.measurements import NavState
from fusion.pipeline import Pipeline, PipelineConfig
from fusion.sim import SensorErrors, simulate
from tests.fusion.streaming import feed


@pytest.fixture(scope="module")
def started() -> tuple[object, np.ndarray, object]:
    """The filter's state the moment an in-motion start of ``moving-start`` (15 m/s in a
    150 m curve) made it, on error-free sensors, and the truth then."""
    sim = simulate("moving-start", 0, SensorErrors.none())
    ds = sim.dataset
    assert ds.truth is not None
    pipe = Pipeline(PipelineConfig.from_meta(ds.meta, "extended", mcra=False))
    for _ in feed(pipe, ds):
        if pipe.filter is not None:
            break
    f = pipe.filter
    assert f is not None and pipe.start_info.way == "in-motion"
    k = int(np.argmin(np.abs(ds.truth[:, 0] - f.tj)))
    assert abs(ds.truth[k, 0] - f.tj) < 1e-6
    return f, ds.truth[k], pipe.frame


def test_in_motion_start_levels_with_the_imus_own_centripetal_acceleration(started) -> None:
    f, truth, _ = started
    roll, pitch, _ = f.nav.euler()
    # 15 m/s on 150 m: ω_z = 0.1 rad/s, and 1.2 m ahead of the axle ω_z² · 1.2 m = 0.012 m/s²
    # along x, 1.2 mrad of pitch if taken for gravity.
    assert math.degrees(pitch) - truth[8] == pytest.approx(0.0, abs=0.02)
    assert math.degrees(roll) - truth[7] == pytest.approx(0.0, abs=0.02)


def test_in_motion_start_velocity_is_the_imus_not_the_axles(started) -> None:
    f, truth, _ = started
    # Sideways, the IMU 1.2 m ahead of the axle moves at ω_z · 1.2 m = 0.12 m/s.
    dv = np.array([f.nav.vn, f.nav.ve, f.nav.vd]) - truth[4:7]
    assert np.hypot(dv[0], dv[1]) < 0.02


def test_in_motion_start_position_is_the_imus_not_the_axles(started) -> None:
    f, truth, frame = started
    n, e, _ = frame.ned(f.nav.lat, f.nav.lon, f.nav.h)
    # The heading turned by ω_z · window while the data began: the IMU's offset from the axle
    # turned with it (1.2 m · 0.07 rad, 8 cm across the track).
    assert math.hypot(n - truth[1], e - truth[2]) < 0.02


def test_a_restart_while_driving_levels_with_the_saved_biases() -> None:
    """A restored-moving start knows the accelerometer biases its saved state estimated: the
    levelling must take them out (uncorrected, a bias b tilts the start by b / g)."""
    from fusion.sim_restart import replay_with_restart

    # The realistic sensors with a 0.03 m/s² (datasheet) accelerometer bias: seed 1 draws
    # -0.067 m/s² along x and 0.031 across, 0.39 and 0.18 deg of tilt if left in (the window's
    # speed fit alone leaves about 0.1 deg of pitch).
    errors = replace(SensorErrors(), accel_bias_mps2=0.03)
    sim = simulate("ntu-loop", 1, errors)
    assert abs(sim.drawn.accel_bias_mps2[0]) > 0.05
    cfg = PipelineConfig.from_meta(sim.dataset.meta, "extended", mcra=False)
    poses, _, second = replay_with_restart(sim, cfg, 150.0, 3.0)
    assert second.start_info.way == "restored-moving"
    i = int(np.searchsorted(poses[:, 0], second.start_info.t))
    truth = sim.dataset.truth
    assert truth is not None
    k = int(np.searchsorted(truth[:, 0], poses[i, 0]))
    assert abs(truth[k, 0] - poses[i, 0]) < 1e-6
    assert poses[i, 7] - truth[k, 7] == pytest.approx(0.0, abs=0.08)  # roll, deg
    assert poses[i, 8] - truth[k, 8] == pytest.approx(0.0, abs=0.08)  # pitch, deg


def _depot(meta: DatasetMeta) -> PipelineConfig:
    """The daemon's kind of configuration: parked 2 km north-east of where the data begin,
    facing 100° away."""
    cfg = replace(PipelineConfig.from_meta(meta, "extended"), start_pose_in_motion=False)
    cfg.origin_latitude_deg += 0.012
    cfg.origin_longitude_deg += 0.012
    cfg.initial_heading_deg += 100.0
    return cfg


def _away_from_the_depot() -> tuple[Dataset, np.ndarray, Pipeline, LocalFrame]:
    """moving-start seed 2 in a pipeline configured with the depot, and the frame of the
    data's own origin the truth is in."""
    ds = simulate("moving-start", 2).dataset
    assert ds.truth is not None
    frame = LocalFrame(math.radians(ds.meta.origin.latitude_deg),
                       math.radians(ds.meta.origin.longitude_deg), ds.meta.origin.height_m)
    return ds, ds.truth, Pipeline(_depot(ds.meta)), frame


def test_a_start_on_the_road_away_from_the_parking_pose_says_it_knows_neither_where_nor_which_way(
) -> None:
    """The daemon's start pose is where the truck parks. Started on the road with nothing to
    restore, it is somewhere else, facing some other way: the first pose and every one after
    it must be degraded with sigmas that hold the truth, until a set_pose gives both."""
    from fusion.pipeline import DEGRADED_POSITION_UNKNOWN, UNKNOWN_POSITION_DEGRADED_M

    ds, truth, pipe, data_frame = _away_from_the_depot()

    def errors_in_sigmas() -> tuple[float, float]:
        p = pipe.predictor.pose
        k = int(np.argmin(np.abs(truth[:, 0] - p.t)))
        n, e, _ = data_frame.ned(p.latitude_rad, p.longitude_rad, p.height_m)
        return (max(abs(n - truth[k, 1]) / p.std_north_m, abs(e - truth[k, 2]) / p.std_east_m),
                max(abs(p.vn - truth[k, 4]) / p.std_vn, abs(p.ve - truth[k, 5]) / p.std_ve))

    before, after = [], []
    healed_at = math.inf
    for t in feed(pipe, ds):
        if pipe.filter is None:
            continue
        if pipe.start_info.t + 20.0 <= t < healed_at:  # a set_pose of the truth, 20 s in
            p = pipe.predictor.pose
            k = int(np.argmin(np.abs(truth[:, 0] - p.t)))
            lat, lon, h = data_frame.geodetic(truth[k, 1], truth[k, 2], truth[k, 3])
            pipe.set_pose(math.radians(truth[k, 9]))  # the heading first, as the daemon does
            pipe.set_position(lat, lon, h)
            healed_at = t
        if t < healed_at:
            before.append((pipe.state, pipe.degraded_reason, *errors_in_sigmas(),
                           pipe.predictor.pose.std_north_m))
        elif t > healed_at + 1.0:
            after.append((pipe.state, pipe.predictor.pose.std_north_m, *errors_in_sigmas()))
        if t > healed_at + 30.0:
            break
    info = pipe.start_info
    assert info.way == "in-motion" and not info.position_known and not info.heading_known
    assert "position unknown, heading unknown" in info.words()
    assert before and all(s is NavState.DEGRADED and r == DEGRADED_POSITION_UNKNOWN
                          for s, r, _, _, _ in before), before[:3]
    assert max(b[2] for b in before) < 3.0 and max(b[3] for b in before) < 3.0
    assert min(b[4] for b in before) > UNKNOWN_POSITION_DEGRADED_M  # not the filter's own
    assert after and all(s is NavState.NAVIGATING and std < 1.0 for s, std, _, _ in after)
    assert max(a[2] for a in after) < 3.0 and max(a[3] for a in after) < 3.0


def test_a_restart_keeps_saying_what_it_does_not_know() -> None:
    """Restarted on the road from a state saved while position and heading were unknown: the
    state carries the 10 km sigma and the unseen heading, and the start must say so too."""
    from fusion.pipeline import DEGRADED_POSITION_UNKNOWN
    from fusion.sim_restart import replay_with_restart

    sim = simulate("moving-start", 2)
    _, first, second = replay_with_restart(sim, _depot(sim.dataset.meta), 60.0, 1.0)
    assert not first.start_info.position_known
    info = second.start_info
    assert info.way == "restored-moving", info
    assert not info.position_known and not info.heading_known, info
    assert "position unknown, heading unknown" in info.words()
    assert second.degraded_reason == DEGRADED_POSITION_UNKNOWN


@pytest.mark.parametrize("heading_after_s", [0.0, 1.0])
def test_a_position_then_a_heading_set_pose_land_where_given(heading_after_s: float) -> None:
    """The position and the heading of the truck on the road given apart (two set_pose
    messages, the position first), within the filter's 3.5 s delay. The heading turned the
    track since the delayed filter's time about it, the stretch before the position too:
    49 m off with a sigma of 11 m (1 s apart), 67 m with 0.2 m (at once)."""

    ds, truth, pipe, frame = _away_from_the_depot()

    def truth_at(t: float) -> np.ndarray:
        return truth[int(np.argmin(np.abs(truth[:, 0] - t)))]

    t_pos = t_head = math.inf
    worst = 0.0
    for t in feed(pipe, ds):
        if pipe.filter is None:
            continue
        if t_pos == math.inf and t >= pipe.start_info.t + 10.0:
            tr = truth_at(pipe.predictor.pose.t)
            pipe.set_position(*frame.geodetic(tr[1], tr[2], tr[3]))
            t_pos, t_head = t, t + heading_after_s
        if t >= t_head:
            pipe.set_pose(math.radians(truth_at(pipe.predictor.pose.t)[9]))
            t_head = -math.inf  # given
        if t_head == -math.inf:
            p = pipe.predictor.pose
            tr = truth_at(p.t)
            n, e, _ = frame.ned(p.latitude_rad, p.longitude_rad, p.height_m)
            worst = max(worst, abs(n - tr[1]) / p.std_north_m, abs(e - tr[2]) / p.std_east_m)
            if t > t_pos + 20.0:
                assert math.hypot(n - tr[1], e - tr[2]) < 1.0
                break
    assert worst < 3.0
