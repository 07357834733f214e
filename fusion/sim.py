"""The truck simulator: the paper's test runs with ground truth and realistic sensor errors.

``simulate(scenario, seed, errors)`` returns a :class:`SimRun`:

- ``dataset``: what the truck's sensors would have produced (with every error) plus truth and
  a datasheet-only ``meta`` (nominal geometry, the one-sigma specs the error models draw from).
- ``clean_imu``: the same IMU samples without any error (kinematically exact).
- ``wheel_ticks``: cumulative, unwrapped encoder counts (for the fake CAN wheel node).
- ``drawn`` / ``imu_bias``: what was drawn (biases, true radii), for tests only.

Sampling conventions are in :mod:`fusion.sim_ideal` (IMU samples are interval averages
stamped at the interval's end), the error models in :mod:`fusion.sim_sensors`, the scenarios in
:mod:`fusion.sim_scenarios`. Everything is a deterministic function of (scenario, seed, errors).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from fusion.dataset import Dataset, DatasetMeta, FloatArray, Origin, SensorSpecs, VehicleGeometry
from fusion.sim_earth import ned_to_ned
from fusion.sim_ideal import ideal_outputs
from fusion.sim_scenarios import (
    figure_eight,
    moving_start,
    ntu_loop,
    stationary,
    stop_and_go,
    straight,
)
from fusion.sim_sensors import (
    DrawnValues,
    SensorErrors,
    SlipEpisode,
    draw_constants,
    imu_with_errors,
    slip_angle_rad,
    yaw_gyro_with_errors,
)
from fusion.sim_trajectory import Trajectory

__all__ = ["SCENARIOS", "DrawnValues", "SensorErrors", "SimRun", "SlipEpisode", "cut",
           "simulate"]

SCENARIOS = ("ntu-loop", "stationary", "straight", "figure-eight", "moving-start",
             "stop-and-go")

IMU_RATE_HZ = 200.0
DECIMATE = 2  # the KVH and the wheel node run at 100 Hz, every second IMU instant


@dataclass(slots=True)
class SimRun:
    """One simulated run. Arrays have ``t`` (s, from 0.0) first and are in time order."""

    dataset: Dataset
    clean_imu: FloatArray  # (n, 7) t, ax, ay, az, gx, gy, gz without any error
    wheel_ticks: FloatArray  # (m, 3) t, left_ticks, right_ticks cumulative, unwrapped
    drawn: DrawnValues
    imu_bias: FloatArray  # (n, 7) t, accel bias x, y, z, gyro bias x, y, z (turn-on + drift)
    trajectory: Trajectory = field(repr=False)


def _scenario(name: str, duration_s: float | None) -> tuple[Trajectory, float]:
    if name == "ntu-loop":
        return ntu_loop()
    if name == "stationary":
        return stationary(600.0 if duration_s is None else duration_s)
    if name == "straight":
        return straight()
    if name == "figure-eight":
        return figure_eight()
    if name == "moving-start":
        return moving_start()
    if name == "stop-and-go":
        return stop_and_go()
    raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")


def datasheet(errors: SensorErrors) -> SensorSpecs:
    """The specs a datasheet gives for sensors drawn from ``errors`` (the same one-sigmas)."""
    return SensorSpecs(
        imu_rate_hz=IMU_RATE_HZ,
        gyro_arw_deg_sqrt_h=errors.gyro_arw_deg_sqrt_h,
        gyro_bias_deg_h=errors.gyro_bias_deg_h,
        accel_vrw_mps_sqrt_h=errors.accel_vrw_mps_sqrt_h,
        accel_bias_mps2=errors.accel_bias_mps2,
        yaw_gyro_rate_hz=IMU_RATE_HZ / DECIMATE,
        yaw_gyro_arw_deg_sqrt_h=errors.yaw_gyro_arw_deg_sqrt_h,
        yaw_gyro_bias_deg_h=errors.yaw_gyro_bias_deg_h,
        wheel_rate_hz=IMU_RATE_HZ / DECIMATE,
        wheel_radius_rel_std=errors.wheel_radius_rel_std,
        gyro_bias_drift_deg_h=errors.gyro_drift_deg_h,
        gyro_bias_drift_tau_s=errors.gyro_drift_tau_s,
        accel_bias_drift_mps2=errors.accel_drift_mps2,
        accel_bias_drift_tau_s=errors.accel_drift_tau_s,
        wheel_radius_lr_rel_std=errors.wheel_radius_lr_rel_std,
    )


def simulate(scenario: str = "ntu-loop", seed: int = 0, errors: SensorErrors | None = None,
             *, duration_s: float | None = None,
             progress: Callable[[float], None] | None = None) -> SimRun:
    """Simulate ``scenario`` with sensor ``errors`` (default: the realistic models).

    ``duration_s`` only applies to ``stationary`` (default 600 s). ``progress`` is called with
    the completed fraction (0..1) between stages.
    """
    errors = SensorErrors() if errors is None else errors
    report = progress if progress is not None else (lambda _: None)
    traj, alignment_end = _scenario(scenario, duration_s)
    vehicle = VehicleGeometry()
    origin = Origin()
    dt = 1.0 / IMU_RATE_HZ
    n = int(np.floor(traj.duration_s * IMU_RATE_HZ + 1e-9)) + 1
    n -= (n - 1) % DECIMATE  # end on a 100 Hz instant
    drawn = draw_constants(errors, seed, vehicle.wheel_radius_m)
    report(0.05)

    ideal = ideal_outputs(traj, vehicle, drawn.wheel_radius_left_m, drawn.wheel_radius_right_m,
                          origin, n, dt)
    report(0.6)
    t = ideal.t
    clean_imu = np.column_stack([t, ideal.specific_force, ideal.rate])
    noisy = imu_with_errors(errors, drawn, seed, t, ideal.specific_force, ideal.rate,
                            ideal.speed_mps, vehicle.wheel_radius_m)
    imu = np.column_stack([t, noisy.specific_force, noisy.rate])
    report(0.8)

    # KVH: average rate over (t_j - 10 ms, t_j] = mean of two IMU interval averages; at t = 0
    # the vehicle has stood still, so the interval before equals sample 0.
    gz = ideal.rate[:, 2]
    kvh_clean = np.concatenate([gz[:1], 0.5 * (gz[1:-1:DECIMATE] + gz[2::DECIMATE])])
    t_slow = t[::DECIMATE]
    kvh = yaw_gyro_with_errors(errors, drawn, seed, kvh_clean, dt * DECIMATE)
    yaw_gyro = np.column_stack([t_slow, kvh])

    # Wheels: rotation angle -> counts; rad/s from count deltas over each 10 ms.
    ticks_per_rev = vehicle.ticks_per_rev
    counts = []
    for name, rolled, radius, offset in (
            ("left", ideal.rolled_left_m, drawn.wheel_radius_left_m, drawn.tick_offset[0]),
            ("right", ideal.rolled_right_m, drawn.wheel_radius_right_m, drawn.tick_offset[1])):
        angle = rolled / radius + slip_angle_rad(errors.slip_episodes, name, t, ideal.speed_mps,
                                                 radius)
        counts.append(np.floor(angle[::DECIMATE] * ticks_per_rev / (2.0 * np.pi) + offset))
    ticks = np.column_stack([t_slow, *counts])
    rates = np.diff(ticks[:, 1:], axis=0, prepend=ticks[:1, 1:]) * (
        2.0 * np.pi / (ticks_per_rev * dt * DECIMATE))
    wheels = np.column_stack([t_slow, rates])
    report(0.95)

    meta = DatasetMeta(
        origin=origin, initial_heading_deg=float(ideal.truth[0, 9]),
        alignment_start_s=0.0, alignment_end_s=float(alignment_end),
        vehicle=vehicle, sensors=datasheet(errors), scenario=scenario, seed=seed,
    )
    dataset = Dataset(imu=imu, yaw_gyro=yaw_gyro, wheels=wheels, meta=meta, truth=ideal.truth)
    report(1.0)
    run = SimRun(dataset=dataset, clean_imu=clean_imu, wheel_ticks=ticks, drawn=drawn,
                 imu_bias=np.column_stack([t, noisy.bias]), trajectory=traj)
    # moving-start: the simulator starts from rest, its data at the scenario's cut.
    return cut(run, alignment_end) if scenario == "moving-start" else run


def cut(run: SimRun, t_cut: float) -> SimRun:
    """The run as if its recording began at ``t_cut``: every stream from there on, the origin
    and the initial heading where the truck is then (as a surveyed start would give them),
    the truth about that origin, no stationary span in the metadata."""
    ds = run.dataset
    assert ds.truth is not None
    truth = ds.truth
    i = int(np.searchsorted(truth[:, 0], t_cut))
    o = ds.meta.origin
    lat0, lon0 = np.radians(o.latitude_deg), np.radians(o.longitude_deg)
    new_ned, (lat, lon, h) = ned_to_ned(truth[:, 1:4], lat0, lon0, o.height_m, i)
    new_truth = truth.copy()
    new_truth[:, 1:4] = new_ned
    meta = replace(ds.meta, origin=Origin(float(np.degrees(lat)), float(np.degrees(lon)),
                                          float(h)),
                   initial_heading_deg=float(truth[i, 9]), alignment_start_s=0.0,
                   alignment_end_s=0.0)

    def after(a: FloatArray) -> FloatArray:
        return a[a[:, 0] >= t_cut]

    dataset = Dataset(imu=after(ds.imu), yaw_gyro=after(ds.yaw_gyro), wheels=after(ds.wheels),
                      meta=meta, truth=after(new_truth))
    return SimRun(dataset=dataset, clean_imu=after(run.clean_imu),
                  wheel_ticks=after(run.wheel_ticks), drawn=run.drawn,
                  imu_bias=after(run.imu_bias), trajectory=run.trajectory)
