"""The simulator's streams, scenario shapes, wheel kinematics and determinism."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from daemon.dataset_files import read_dataset, write_dataset
from fusion.dataset import IMU_COLUMNS, TRUTH_COLUMNS, Origin, VehicleGeometry
from fusion.sim import SCENARIOS, SensorErrors, SimRun, SlipEpisode, simulate
from fusion.sim_ideal import ideal_outputs
from fusion.sim_scenarios import ntu_loop
from fusion.sim_trajectory import SmoothSteps, Trajectory, dcm_from_euler, evaluate


@pytest.fixture(scope="module")
def ntu() -> SimRun:
    return simulate("ntu-loop", seed=11)


def test_scenarios_are_named_and_unknown_ones_rejected() -> None:
    assert {"ntu-loop", "stationary", "straight"} <= set(SCENARIOS)
    with pytest.raises(ValueError, match="unknown scenario"):
        simulate("moon-landing")


def test_streams_have_the_agreed_shapes_rates_and_start(ntu: SimRun) -> None:
    ds = ntu.dataset
    assert ds.imu.shape[1] == len(IMU_COLUMNS) and ds.truth is not None
    assert ds.truth.shape == (ds.imu.shape[0], len(TRUTH_COLUMNS))
    assert ntu.clean_imu.shape == ds.imu.shape
    for stream, rate in ((ds.imu, 200.0), (ds.yaw_gyro, 100.0), (ds.wheels, 100.0),
                         (ntu.wheel_ticks, 100.0), (ds.truth, 200.0)):
        assert stream[0, 0] == 0.0
        np.testing.assert_allclose(np.diff(stream[:, 0]), 1.0 / rate, rtol=1e-9)
    np.testing.assert_array_equal(ds.imu[:, 0], ntu.clean_imu[:, 0])
    # Ticks are whole counts; wheel rates are their deltas.
    ticks = ntu.wheel_ticks[:, 1:]
    np.testing.assert_array_equal(ticks, np.round(ticks))
    tpr = ds.meta.vehicle.ticks_per_rev
    np.testing.assert_allclose(ds.wheels[1:, 1:], np.diff(ticks, axis=0) * 2 * np.pi / tpr / 0.01)


def test_loop_length_duration_relief_and_return_to_start(ntu: SimRun) -> None:
    truth = ntu.dataset.truth
    assert truth is not None
    horizontal = np.hypot(np.diff(truth[:, 1]), np.diff(truth[:, 2])).sum()
    assert 1500.0 < horizontal < 1700.0
    moving = np.flatnonzero(np.hypot(truth[:, 4], truth[:, 5]) > 0.05)
    loop_s = truth[moving[-1], 0] - truth[moving[0], 0]
    assert 210.0 < loop_s < 270.0  # "about 4 minutes"
    relief = truth[:, 3].max() - truth[:, 3].min()
    assert 27.0 < relief < 33.0
    # Stationary alignment span as meta says, then back where it started.
    meta = ntu.dataset.meta
    assert meta.alignment_start_s == 0.0 and meta.alignment_end_s == 60.0
    still = truth[:, 0] <= meta.alignment_end_s
    assert np.abs(truth[still, 4:7]).max() == 0.0
    assert np.hypot(truth[-1, 1], truth[-1, 2]) < 0.05 and abs(truth[-1, 3]) < 0.05
    np.testing.assert_allclose(truth[-1, 7:10], truth[0, 7:10], atol=1e-3)
    assert meta.initial_heading_deg == pytest.approx(truth[0, 9], abs=1e-6)
    # Stops: the truck stands still at least once in the middle of the loop.
    speed = np.hypot(truth[:, 4], truth[:, 5])
    inner = (truth[:, 0] > truth[moving[0], 0] + 10) & (truth[:, 0] < truth[moving[-1], 0] - 10)
    assert speed[inner].min() < 1e-6
    # A real drive: turns in both directions, tight corners, slopes, banked curves.
    yaw_rate = ntu.clean_imu[:, 6]
    assert yaw_rate.max() > 0.3 and yaw_rate.min() < -0.05
    assert np.abs(truth[:, 8]).max() > 3.0 and np.abs(truth[:, 7]).max() > 2.0
    lateral = np.abs(ntu.clean_imu[:, 2]).max()
    assert 1.0 < lateral < 4.0  # a pickup's comfortable lateral acceleration


def test_truth_velocity_is_the_derivative_of_truth_position(ntu: SimRun) -> None:
    truth = ntu.dataset.truth
    assert truth is not None
    dt = 0.005
    # Central difference of the tangent-plane position vs. the (local-level) velocity: they
    # differ only by the frame rotation over ~1 km (< 1e-3 relative) and the O(dt^2) error.
    dpos = (truth[2:, 1:4] - truth[:-2, 1:4]) / (2 * dt)
    assert np.abs(dpos - truth[1:-1, 4:7]).max() < 2e-3


def test_attitude_rates_are_consistent_with_euler_angles() -> None:
    """Body rates from the trajectory equal the rotation between neighbouring DCMs."""
    run_traj, _ = ntu_loop()
    t = np.linspace(61.0, 280.0, 4000)
    h = 1e-4
    kin = evaluate(run_traj, t)
    c0 = dcm_from_euler(evaluate(run_traj, t - h).euler)
    c1 = dcm_from_euler(evaluate(run_traj, t + h).euler)
    rel = np.transpose(c0, (0, 2, 1)) @ c1  # C_b(t-h)^b(t+h) ~ I + [w x] 2h
    w_num = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0],
                      rel[:, 1, 0] - rel[:, 0, 1]], axis=-1) / (4 * h)
    np.testing.assert_allclose(w_num, kin.w_nb_b, atol=1e-7)
    w0 = evaluate(run_traj, t - h).w_nb_b
    w1 = evaluate(run_traj, t + h).w_nb_b
    np.testing.assert_allclose((w1 - w0) / (2 * h), kin.dw_nb_b, atol=1e-5)
    a_num = (evaluate(run_traj, t + h).vel_n - evaluate(run_traj, t - h).vel_n) / (2 * h)
    np.testing.assert_allclose(a_num, kin.acc_n, atol=1e-5)


def test_smooth_steps_integral_and_derivatives() -> None:
    f = SmoothSteps(np.array([0.0, 2.0, 5.0, 6.0]), np.array([1.0, 3.0, -1.0, -1.0]))
    x = np.linspace(-1.0, 7.0, 80001)
    value, integral, d1, d2, d3 = f.evaluate(x)
    dx = x[1] - x[0]
    numeric = np.concatenate([[0.0], np.cumsum((value[1:] + value[:-1]) / 2 * dx)])
    numeric += integral[0]
    np.testing.assert_allclose(integral, numeric, atol=1e-6)
    np.testing.assert_allclose(np.gradient(value, dx), d1, atol=1e-4)
    np.testing.assert_allclose(np.gradient(d1, dx), d2, atol=1e-3)
    np.testing.assert_allclose(np.gradient(d2, dx), d3, atol=1e-2)
    assert integral[np.searchsorted(x, 0.0)] == pytest.approx(0.0, abs=1e-9)


def test_wheel_speeds_times_radius_match_the_truth_speed_at_the_rear_axle() -> None:
    run = simulate("ntu-loop", seed=5, errors=SensorErrors.none())
    ds, vehicle = run.dataset, run.dataset.meta.vehicle
    truth = ds.truth
    assert truth is not None
    r_left, r_right = run.drawn.wheel_radius_left_m, run.drawn.wheel_radius_right_m
    assert r_left == r_right == vehicle.wheel_radius_m  # no radius error drawn
    # Wheel rates are tick deltas over (t - 10 ms, t]: compare with truth at mid-interval.
    t = ds.wheels[1:, 0] - 0.005
    idx = np.searchsorted(truth[:, 0], t - 1e-9)
    np.testing.assert_allclose(truth[idx, 0], t, atol=1e-9)
    euler = np.radians(truth[idx, 7:10])
    c_bn = dcm_from_euler(euler)
    v_body = np.einsum("kji,kj->ki", c_bn, truth[idx, 4:7])
    w = run.clean_imu[idx, 4:7]  # body rates (Earth rate is 1e-4 of a turn's rate: ignored)
    lever = np.array([vehicle.imu_forward_m, vehicle.imu_right_m,
                      vehicle.imu_down_m - vehicle.wheel_radius_m])
    v_axle = v_body - np.cross(w, lever)  # rigid body: v_O = v_I - w x l
    # Across-the-body velocity of the rear axle is zero (no side slip), as the model says.
    assert np.abs(v_axle[:, 1]).max() < 2e-3
    # DESIGN 4.3: V = R (wl + wr) / 2 and yaw rate = R (wl - wr) / L, over 0.5 s windows
    # (one tick is 1.1 mm, a 10 ms delta quantises speed by ~0.1 m/s).
    window = 50
    kernel = np.ones(window) / window

    def smooth(x: np.ndarray) -> np.ndarray:
        return np.convolve(x, kernel, mode="valid")

    wl, wr = ds.wheels[1:, 1], ds.wheels[1:, 2]
    speed_wheels = smooth(vehicle.wheel_radius_m * (wl + wr) / 2)
    yaw_wheels = smooth(vehicle.wheel_radius_m * (wl - wr) / vehicle.rear_track_m)
    speed_truth = smooth(v_axle[:, 0])
    yaw_truth = smooth(w[:, 2])
    assert speed_truth.max() > 8.0
    assert np.abs(speed_wheels - speed_truth).max() < 4e-3  # m/s; a tick per window is 2 mm/s
    assert np.abs(yaw_wheels - yaw_truth).max() < 4e-3  # rad/s
    # Turning right (positive yaw rate) means the left wheel is the faster one.
    turning_right = yaw_truth > 0.2
    assert turning_right.any()
    assert (smooth(wl)[turning_right] > smooth(wr)[turning_right]).all()
    # DESIGN 4.3 at the IMU: v_x = V - w q, v_y = w p (plus the vertical lever arm's share).
    v_imu_y = w[:, 2] * vehicle.imu_forward_m - w[:, 0] * lever[2]
    np.testing.assert_allclose(v_body[:, 1], v_imu_y, atol=2e-3)


def test_wheel_radius_error_and_slip_show_in_the_wheel_speeds() -> None:
    errors = dataclasses.replace(
        SensorErrors.none(), wheel_radius_rel_std=0.005,
        slip_episodes=(SlipEpisode(start_s=100.0, duration_s=2.0, slip_ratio=0.1,
                                   wheel="left"),))
    run = simulate("ntu-loop", seed=2, errors=errors)
    clean = simulate("ntu-loop", seed=2, errors=SensorErrors.none())
    scale = clean.dataset.meta.vehicle.wheel_radius_m / run.drawn.wheel_radius_right_m
    assert scale != 1.0
    t = run.dataset.wheels[:, 0]
    quiet = (t > 70.0) & (t < 95.0)
    ratio = run.dataset.wheels[quiet, 2].sum() / clean.dataset.wheels[quiet, 2].sum()
    assert ratio == pytest.approx(scale, rel=2e-4)
    slip = (t > 100.5) & (t < 101.5)
    ratio_l = run.dataset.wheels[slip, 1].sum() / clean.dataset.wheels[slip, 1].sum()
    left_scale = clean.dataset.meta.vehicle.wheel_radius_m / run.drawn.wheel_radius_left_m
    assert ratio_l == pytest.approx(1.1 * left_scale, rel=2e-3)


def test_meta_holds_datasheet_values_never_the_drawn_ones(ntu: SimRun) -> None:
    meta = ntu.dataset.meta
    assert meta.vehicle == VehicleGeometry()  # nominal
    assert meta.vehicle.wheel_radius_m not in (ntu.drawn.wheel_radius_left_m,
                                               ntu.drawn.wheel_radius_right_m)
    defaults = SensorErrors()
    assert meta.sensors.gyro_bias_deg_h == defaults.gyro_bias_deg_h
    assert meta.sensors.gyro_arw_deg_sqrt_h == defaults.gyro_arw_deg_sqrt_h
    assert meta.sensors.yaw_gyro_arw_deg_sqrt_h == defaults.yaw_gyro_arw_deg_sqrt_h
    assert meta.sensors.wheel_radius_rel_std == defaults.wheel_radius_rel_std
    assert meta.scenario == "ntu-loop" and meta.seed == 11


def test_same_seed_same_files_other_seed_other_files(tmp_path: Path) -> None:
    paths = []
    for name, seed in (("a", 4), ("b", 4), ("c", 5)):
        write_dataset(tmp_path / name, simulate("straight", seed=seed).dataset)
        paths.append(tmp_path / name)
    names = ("imu.csv", "yaw_gyro.csv", "wheels.csv", "truth.csv", "meta.toml")
    for file in names:
        assert (paths[0] / file).read_bytes() == (paths[1] / file).read_bytes(), file
    assert (paths[0] / "imu.csv").read_bytes() != (paths[2] / "imu.csv").read_bytes()
    back = read_dataset(paths[0])
    assert back.truth is not None
    assert back.imu.shape[0] == back.truth.shape[0]


def test_straight_scenario_goes_straight() -> None:
    run = simulate("straight", seed=1)
    truth = run.dataset.truth
    assert truth is not None
    heading = np.radians(truth[0, 9])
    cross = -truth[:, 1] * np.sin(heading) + truth[:, 2] * np.cos(heading)
    assert np.abs(cross).max() < 0.05
    along = truth[-1, 1] * np.cos(heading) + truth[-1, 2] * np.sin(heading)
    assert along == pytest.approx(2000.0, abs=5.0)
    assert np.hypot(truth[:, 4], truth[:, 5]).max() == pytest.approx(15.0, rel=0.01)


def test_trajectory_must_start_stationary() -> None:
    base, _ = ntu_loop()
    moving = Trajectory(speed=SmoothSteps(np.array([0.0, 1.0]), np.array([1.0, 1.0])),
                        curvature=base.curvature, height=base.height, bank=base.bank,
                        heading0_rad=0.0, duration_s=1.0)
    with pytest.raises(ValueError, match="stationary"):
        ideal_outputs(moving, VehicleGeometry(), 0.36, 0.36, Origin(), 10, 0.005)


def test_parked_imu_senses_gravity_and_earth_rate_in_truth_attitude() -> None:
    """What an alignment relies on: at rest, f = -C_n^b g and w = C_n^b w_ie (at the truth
    attitude and latitude), so roll and pitch come from f and heading from gyrocompassing."""
    from fusion.earth import OMEGA_IE_RAD_S
    from fusion.sim_earth import gravity_mps2

    run = simulate("stationary", seed=1, errors=SensorErrors.none(), duration_s=5.0)
    truth = run.dataset.truth
    assert truth is not None
    meta = run.dataset.meta
    lat = np.radians(meta.origin.latitude_deg)
    c_bn = dcm_from_euler(np.radians(truth[:1, 7:10]))[0]
    g = gravity_mps2(lat, meta.origin.height_m)
    np.testing.assert_allclose(run.clean_imu[:, 1:4], np.tile(c_bn.T @ [0, 0, -g], (1001, 1)),
                               atol=1e-9)
    w_ie = OMEGA_IE_RAD_S * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    np.testing.assert_allclose(run.clean_imu[:, 4:7], np.tile(c_bn.T @ w_ie, (1001, 1)),
                               atol=1e-12)
    f = run.clean_imu[0, 1:4]
    assert np.degrees(np.arctan2(-f[1], -f[2])) == pytest.approx(truth[0, 7], abs=1e-7)
    assert np.degrees(np.arctan2(f[0], np.hypot(f[1], f[2]))) == pytest.approx(truth[0, 8],
                                                                               abs=1e-7)
    assert abs(truth[0, 7]) > 0.5 and abs(truth[0, 8]) > 1.0  # parked on a slope
