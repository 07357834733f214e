"""The simulator's scenarios: trajectories shaped like the paper's test runs.

- ``ntu-loop``: 60 s stationary (engine idling) for alignment, then a closed clockwise loop of
  about 1.63 km in about 4 minutes over undulating ground with 30 m of relief (the paper's NTU
  campus run: 1.6 km, ~4 min, heights 8-38 m below sea level), turns of 15-60 m radius with a
  chicane, a stop on a slope, grades up to ~10 % and banked curves; it ends stopped where it
  started, then stands 10 s.
- ``stationary``: parked on a slight slope with the engine idling (noise, Allan deviation).
- ``straight``: 30 s stationary, then a 2 km straight road over one hill at up to 15 m/s.
- ``figure-eight``: 30 s stationary, then three figure eights of two 20 m circles at 6 m/s.
- ``moving-start``: a drive of about 1.4 km over rolling ground whose data begin at 15 m/s in a
  long curve, slowing for traffic in it and for a corner later: the simulator starts from rest
  (it must), and the run is cut there (``sim.py``), so navigation has to start in motion.
- ``stop-and-go``: the ``ntu-loop`` course with 30 s of alignment and four stops on the way
  (5-12 s each, one on a slope), as in town.
"""

from __future__ import annotations

import numpy as np

from fusion.sim_trajectory import (
    Fourier,
    Segment,
    SmoothSteps,
    SpeedPlan,
    Straight,
    Trajectory,
    Turn,
    close_loop,
    curvature_knots,
)

NTU_ALIGNMENT_S = 60.0
NTU_RELIEF_M = 30.0
NTU_HEADING_DEG = 35.0


def _relief_scaled(period: float, harmonics: tuple[int, ...], amplitudes: tuple[float, ...],
                   phases: tuple[float, ...], relief_m: float) -> Fourier:
    """A periodic height profile scaled so that max - min is exactly ``relief_m``."""
    raw = Fourier(period, harmonics, amplitudes, phases)
    h = raw.evaluate(np.linspace(0.0, period, 20001))[0]
    k = relief_m / float(h.max() - h.min())
    return Fourier(period, harmonics, tuple(a * k for a in amplitudes), phases)


def ntu_loop() -> tuple[Trajectory, float]:
    """The loop and the end of its stationary alignment span."""
    heading0 = np.radians(NTU_HEADING_DEG)
    segments: list[Segment] = [
        Straight(150.0), Turn(90.0, 30.0, 12.0), Straight(200.0),
        Turn(-25.0, 60.0, 10.0), Turn(25.0, 60.0, 10.0),  # chicane
        Straight(100.0), Turn(90.0, 15.0, 8.0),  # tight corner
        Straight(400.0), Turn(120.0, 45.0, 15.0), Straight(380.0), Turn(60.0, 25.0, 10.0),
        Straight(60.0),
    ]
    segments = close_loop(segments, heading0, (7, 9))
    xs, ks, starts = curvature_knots(segments)
    length = starts[-1]
    height = _relief_scaled(length, (1, 2, 3, 5), (10.0, 5.0, 2.5, 1.0), (0.3, 2.0, 4.0, 1.0),
                            NTU_RELIEF_M)
    bank = Fourier(length, (3, 7, 11), (np.radians(1.0), np.radians(0.6), np.radians(0.3)),
                   (0.5, 1.5, 3.0))

    plan = SpeedPlan()
    plan.wait(NTU_ALIGNMENT_S)
    plan.ramp(7.5, 8.0)
    plan.ramp_arriving(5.0, 4.0, starts[6])  # slow for the 15 m corner
    plan.cruise_to(starts[7])
    plan.ramp(8.5, 6.0)
    plan.ramp_arriving(0.0, 7.0, starts[7] + 260.0)  # a stop on the long straight, on a slope
    plan.wait(6.0)
    plan.ramp(8.5, 9.0)
    plan.ramp_arriving(6.5, 4.0, starts[10])  # slow for the 25 m corner
    plan.cruise_to(starts[11])
    plan.ramp_arriving(0.0, 6.0, length)  # stop where it started
    plan.wait(10.0)
    speed = plan.build()
    traj = Trajectory(speed=speed, curvature=SmoothSteps(xs, ks), height=height, bank=bank,
                      heading0_rad=heading0, superelevation_m=np.radians(2.0) * 30.0,
                      duration_s=float(speed.x[-1]), loop_length_m=length)
    return traj, NTU_ALIGNMENT_S


def stationary(duration_s: float = 600.0) -> tuple[Trajectory, float]:
    """Parked with the engine idling; a 2 deg grade and 1 deg bank under the wheels."""
    speed = SmoothSteps(np.array([0.0, duration_s]), np.zeros(2))
    length = 1000.0
    # A constant grade from a pure first harmonic evaluated at its zero crossing: h'(0) = a k.
    grade = np.tan(np.radians(2.0))
    k = 2.0 * np.pi / length
    height = Fourier(length, (1,), (grade / k,), (0.0,))
    bank = Fourier(length, (1,), (np.radians(1.0),), (np.pi / 2.0,))
    traj = Trajectory(speed=speed, curvature=SmoothSteps(np.array([0.0, 1.0]), np.zeros(2)),
                      height=height, bank=bank, heading0_rad=np.radians(120.0),
                      duration_s=duration_s)
    return traj, duration_s


def straight() -> tuple[Trajectory, float]:
    """30 s stationary, then 2 km of straight road over one 12 m hill."""
    alignment = 30.0
    length = 2000.0
    plan = SpeedPlan()
    plan.wait(alignment)
    plan.ramp(15.0, 15.0)
    plan.ramp_arriving(0.0, 15.0, length)
    plan.wait(10.0)
    speed = plan.build()
    height = Fourier(length, (1,), (-6.0,), (np.pi / 2.0,))
    bank = Fourier(length, (2,), (np.radians(0.5),), (0.0,))
    traj = Trajectory(speed=speed, curvature=SmoothSteps(np.array([0.0, length]), np.zeros(2)),
                      height=height, bank=bank, heading0_rad=np.radians(60.0),
                      duration_s=float(speed.x[-1]), loop_length_m=length)
    return traj, alignment


def figure_eight(laps: int = 3) -> tuple[Trajectory, float]:
    """30 s stationary, then ``laps`` figure eights of two 20 m circles at 6 m/s, gently
    rolling ground (1.5 m per lap); yaw rate swings between +-0.3 rad/s (heading and gyro
    scale observability)."""
    alignment = 30.0
    heading0 = np.radians(45.0)
    lap: list[Segment] = [Straight(30.0), Turn(270.0, 20.0, 10.0), Straight(30.0),
                          Turn(-270.0, 20.0, 10.0)]
    lap = close_loop(lap, heading0, (0, 2))
    xs, ks, starts = curvature_knots(lap * laps)
    length = starts[-1]
    plan = SpeedPlan()
    plan.wait(alignment)
    plan.ramp(6.0, 6.0)
    plan.ramp_arriving(0.0, 6.0, length)
    plan.wait(10.0)
    speed = plan.build()
    height = Fourier(length, (laps,), (0.75,), (0.0,))
    bank = Fourier(length, (2 * laps,), (np.radians(0.5),), (0.0,))
    traj = Trajectory(speed=speed, curvature=SmoothSteps(xs, ks), height=height, bank=bank,
                      heading0_rad=heading0, superelevation_m=np.radians(1.0) * 20.0,
                      duration_s=float(speed.x[-1]), loop_length_m=length)
    return traj, alignment


# moving-start: where the data begin (s after the simulated standstill), in the first curve.
MOVING_START_CUT_S = 35.0


def moving_start() -> tuple[Trajectory, float]:
    """The drive and the time its data begin (the cut, inside the first curve at 15 m/s)."""
    heading0 = np.radians(20.0)
    segments: list[Segment] = [
        Straight(260.0), Turn(120.0, 150.0, 40.0),  # accelerate to 15 m/s, a long curve
        Straight(250.0), Turn(-60.0, 80.0, 25.0), Straight(200.0), Turn(90.0, 40.0, 15.0),
        Straight(350.0), Turn(-45.0, 100.0, 20.0), Straight(120.0),
    ]
    xs, ks, starts = curvature_knots(segments)
    length = starts[-1]
    height = Fourier(length, (1, 2, 4), (6.0, 3.0, 1.0), (0.5, 1.7, 3.1))
    bank = Fourier(length, (3, 5), (np.radians(0.8), np.radians(0.4)), (0.2, 1.1))
    plan = SpeedPlan()
    plan.wait(5.0)  # the simulator starts from rest; the data begin after the cut
    plan.ramp(15.0, 14.0)
    plan.cruise_to(starts[1] + 250.0)
    plan.ramp(10.0, 5.0)  # traffic ahead, in the curve
    plan.ramp(15.0, 6.0)
    plan.cruise_to(starts[4])
    plan.ramp_arriving(9.0, 5.0, starts[5])  # slow for the 40 m corner
    plan.ramp(13.0, 8.0)
    plan.ramp_arriving(0.0, 9.0, length)
    plan.wait(8.0)
    speed = plan.build()
    traj = Trajectory(speed=speed, curvature=SmoothSteps(xs, ks), height=height, bank=bank,
                      heading0_rad=heading0, superelevation_m=np.radians(2.0) * 60.0,
                      duration_s=float(speed.x[-1]), loop_length_m=length)
    return traj, MOVING_START_CUT_S


def stop_and_go() -> tuple[Trajectory, float]:
    """The ntu-loop course, 30 s of alignment, four stops on the way."""
    heading0 = np.radians(NTU_HEADING_DEG)
    base, _ = ntu_loop()
    length = base.loop_length_m
    assert length is not None
    plan = SpeedPlan()
    plan.wait(30.0)
    for stop_at, wait_s, cruise in ((250.0, 8.0, 8.0), (600.0, 5.0, 7.0), (900.0, 12.0, 8.5),
                                    (1300.0, 6.0, 7.5)):
        plan.ramp(cruise, 8.0)
        plan.ramp_arriving(0.0, 7.0, stop_at)
        plan.wait(wait_s)
    plan.ramp(7.0, 8.0)
    plan.ramp_arriving(0.0, 7.0, length)
    plan.wait(10.0)
    speed = plan.build()
    traj = Trajectory(speed=speed, curvature=base.curvature, height=base.height, bank=base.bank,
                      heading0_rad=heading0, superelevation_m=base.superelevation_m,
                      duration_s=float(speed.x[-1]), loop_length_m=length)
    return traj, 30.0
