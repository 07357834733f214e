"""NavCore: the fusion thread's logic on the real pipeline with synthetic stationary samples."""

from __future__ import annotations

import itertools
import math
import threading
import time

import pytest

from daemon.config import Config, config_from_dict
from daemon.navcore import NavCore, make_pipeline
from daemon.notify import Notifier
from fusion.measurements import ImuSample, NavState, WheelSample, YawGyroSample


def _cfg(rate_hz: float = 50.0) -> Config:
    return config_from_dict({"version": 1, "fusion": {"alignment_s": 2.0,
                                                       "noise_reduction": "none"},
                             "zenoh": {"pose_rate_hz": rate_hz}})


def _run(core: NavCore, seconds: float, *, yaw: str = "ok", wheels: str = "ok",
         t0: float = 100.0) -> list[tuple[float, NavState, dict[str, str]]]:
    """Feed 200 Hz IMU and 100 Hz aiding; ``yaw``/``wheels``: ok, silent or invalid."""
    trace = []
    for k in range(int(seconds * 200)):
        t = t0 + k / 200
        core.push(ImuSample(t, 0.0, 0.0, -9.78, 0.0, 0.0, 0.0))
        if k % 2 == 0:
            if yaw != "silent":
                core.push(YawGyroSample(t, 0.0, yaw == "ok"))
            if wheels != "silent":
                core.push(WheelSample(t, 0.0, 0.0, wheels == "ok"))
        trace.append((t, core.state, dict(core.problems)))
    return trace


def test_states_align_navigate_degrade_recover() -> None:
    core = NavCore(_cfg(), make_pipeline(_cfg()))
    trace = _run(core, 4.0)
    # Initializing until the rest detector has judged its first one-second block, then aligning.
    assert trace[10][1] is NavState.INITIALIZING
    assert trace[300][1] is NavState.ALIGNING
    assert trace[-1][1] is NavState.NAVIGATING
    trace = _run(core, 1.5, wheels="silent", t0=104.0)
    assert trace[-1][1] is NavState.DEGRADED and trace[-1][2] == {"wheels": "silent"}
    # Not degraded within the first ~0.5 s of silence (the timeout), degraded after it.
    assert trace[20][1] is NavState.NAVIGATING
    trace = _run(core, 1.0, yaw="invalid", t0=105.0)
    assert trace[-1][1] is NavState.DEGRADED and trace[-1][2] == {"yaw_gyro": "invalid"}
    trace = _run(core, 1.0, t0=106.0)
    assert trace[-1][1] is NavState.NAVIGATING and trace[-1][2] == {}


def test_publication_rate_is_decimated_on_a_grid() -> None:
    core = NavCore(_cfg(50.0), make_pipeline(_cfg(50.0)))
    times = []
    for k in range(200 * 6):
        t = 100 + k / 200
        for est in core.push(ImuSample(t, 0.0, 0.0, -9.78, 0.0, 0.0, 0.0)):
            times.append(est.t)
        if k % 2 == 0:
            core.push(YawGyroSample(t, 0.0, True))
            core.push(WheelSample(t, 0.0, 0.0, True))
    assert times, "nothing published"
    span = times[-1] - times[0]
    assert abs((len(times) - 1) / span - 50.0) < 0.5
    # The first pose goes out at once (navigation starts when the data say so), the rest on
    # the 50 Hz grid.
    steps = {round(b - a, 6) for a, b in itertools.pairwise(times[1:])}
    assert steps == {0.02}
    assert 0.0 < times[1] - times[0] <= 0.02
    assert abs(times[1] / 0.02 - round(times[1] / 0.02)) < 1e-6


def test_same_input_same_output() -> None:
    outs = []
    for _ in range(2):
        core = NavCore(_cfg(0.0), make_pipeline(_cfg(0.0)))
        est = []
        for k in range(200 * 4):
            t = 50 + k / 200
            est += core.push(ImuSample(t, 0.01 * (k % 7), 0.0, -9.78, 1e-4 * (k % 3), 0.0, 0.0))
            if k % 2:
                est += core.push(WheelSample(t, 0.1, 0.1, True))
        outs.append(est)
    assert len(outs[0]) > 100
    assert outs[0] == outs[1]


def test_set_pose_position_and_heading_reach_the_published_pose() -> None:
    from daemon.messages import SetPose

    core = NavCore(_cfg(0.0), make_pipeline(_cfg(0.0)))
    assert core.set_pose(SetPose(latitude_deg=1.35, longitude_deg=103.7, height_m=12.0,
                                 heading_deg=30.0))
    _run(core, 3.0)
    est = core.last_estimate
    assert est is not None and est.state is NavState.NAVIGATING
    assert math.degrees(est.latitude_rad) == pytest.approx(1.35, abs=1e-7)
    assert math.degrees(est.longitude_rad) == pytest.approx(103.7, abs=1e-7)
    assert est.height_m == pytest.approx(12.0, abs=0.01)
    assert math.degrees(est.yaw_rad) == pytest.approx(30.0, abs=0.01)
    # Afterwards: a correction of the height alone moves only the height.
    assert core.set_pose(SetPose(height_m=20.0))
    _run(core, 0.5, t0=103.0)
    moved = core.last_estimate
    assert moved is not None and moved.height_m == pytest.approx(20.0, abs=0.01)
    assert math.degrees(moved.latitude_rad) == pytest.approx(1.35, abs=1e-7)


class _Sent(Notifier):
    def __init__(self) -> None:
        super().__init__(None)
        self.sent: list[str] = []

    def send(self, *fields: str) -> bool:
        self.sent.extend(fields)
        return True


def test_one_failed_fusion_step_pauses_the_watchdog_briefly() -> None:
    from daemon.service import Service, ServiceOptions

    notifier = _Sent()
    service = Service(_cfg(), options=ServiceOptions(watchdog_period_s=0.5), notifier=notifier)
    service._judge(time.monotonic())
    assert notifier.sent.count("WATCHDOG=1") == 1

    def failing(_name: str, _samples: object) -> None:
        raise ZeroDivisionError("a bug in one step")

    service._process = failing  # type: ignore[method-assign,assignment]
    service._batches.put(("imu", [ImuSample(100.0, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0)]))
    threading.Timer(0.1, service.stop_event.set).start()
    service._fusion_loop()  # the step fails once: counted and reported, the loop goes on
    assert service._fusion_errors == 1 and "a bug in one step" in service.status_words()
    t = service._fusion_error_t
    service._judge(t + 0.2)  # within half a period of the failure: no watchdog
    assert notifier.sent.count("WATCHDOG=1") == 1
    service._judge(t + 0.6)  # later, and a period since the last one: the watchdog resumes
    assert notifier.sent.count("WATCHDOG=1") == 2


def test_a_heading_lost_over_an_outage_is_named_as_the_problem() -> None:
    core = NavCore(_cfg(), make_pipeline(_cfg()))
    trace = _run(core, 4.0)
    assert trace[-1][1] is NavState.NAVIGATING
    nav = core.pipeline.filter.nav
    # What a bridge across a bend leaves (fusion.unseen_heading): 10° no aid sees.
    core.pipeline.filter.unseen.add(math.radians(10.0) ** 2, nav.lat, nav.lon, nav.h)
    trace = _run(core, 0.5, t0=104.0)
    assert trace[-1][1] is NavState.DEGRADED
    assert trace[-1][2] == {"heading": "unknown"}
    assert math.degrees(core.last_estimate.std_yaw_rad) > 10.0
    core.pipeline.set_pose(0.0)
    trace = _run(core, 0.5, t0=104.5)
    assert trace[-1][1] is NavState.NAVIGATING and trace[-1][2] == {}


def test_an_imu_outage_is_named_as_the_problem_until_the_prediction_is_past_it() -> None:
    core = NavCore(_cfg(), make_pipeline(_cfg()))
    trace = _run(core, 4.0)
    assert trace[-1][1] is NavState.NAVIGATING
    # 3 s without IMU samples (the aiding goes on meanwhile), then the IMU again: the pose
    # bridges the gap by dead reckoning until the filter has passed it.
    for k in range(300):
        t = 104.0 + k / 100
        core.push(YawGyroSample(t, 0.0, True))
        core.push(WheelSample(t, 0.0, 0.0, True))
    trace = _run(core, 0.05, t0=107.0)
    assert trace[-1][1] is NavState.DEGRADED
    assert trace[-1][2] == {"imu": "outage bridged by dead reckoning"}
    trace = _run(core, 2.0, t0=107.05)  # the filter past the gap: navigating, nothing named
    assert trace[-1][1] is NavState.NAVIGATING and trace[-1][2] == {}


def test_the_daemons_initial_pose_is_where_the_truck_parks_not_a_pose_on_the_road() -> None:
    """fusion.start: an in-motion start of the daemon with nothing restored and no set_pose
    starts with its position and heading unknown (a dataset's pose holds in motion)."""
    assert make_pipeline(_cfg()).config.start_pose_in_motion is False
