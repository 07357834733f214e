"""The IMU reader thread's hand-over to the fusion thread (``daemon.service``): a sample that
begins a pose goes at once, the others wait in small batches; none is lost or reordered."""

from __future__ import annotations

import math
import time

import pytest

from daemon.config import config_from_dict
from daemon.service import Service, ServiceOptions
from daemon.timescale import TimeScale
from fusion.measurements import ImuSample


class _Scripted:
    """A reader that returns the scripted reads in turn (``[]`` is a time-out), then stops the
    service."""

    def __init__(self, service: Service, reads: list[list[ImuSample]]) -> None:
        self.service, self.reads = service, list(reads)

    def read(self, timeout: float = 0.05) -> list[ImuSample]:
        if not self.reads:
            self.service.stop_event.set()
            return []
        return self.reads.pop(0)


# Sample times on a whole second (a tick of the pose grid), well in the past.
T0 = math.floor(time.monotonic()) - 1000.0


def _imu(t: float) -> ImuSample:
    return ImuSample(T0 + t, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0)


def _handed_over(reads: list[list[ImuSample]], rate_hz: float,
                 factor: float = 1.0) -> list[list[ImuSample]]:
    cfg = config_from_dict({"version": 1, "state": {"enabled": False},
                            "zenoh": {"pose_rate_hz": rate_hz}})
    service = Service(cfg, options=ServiceOptions(time_scale=TimeScale(factor)))
    service._read_loop("imu", _Scripted(service, reads))
    batches = []
    while not service._batches.empty():
        name, samples = service._batches.get_nowait()
        assert name == "imu"
        batches.append(samples)
    # The backlog the watchdog and the queue bound judge counts samples, not batches.
    assert service._imu_waiting() == sum(map(len, batches))
    return batches


def _begins_pose(s: ImuSample, prev: ImuSample | None, rate_hz: float, factor: float) -> bool:
    # The pipeline's rule (fusion.pipeline.Pipeline._publish) on the device clock.
    def tick(x: ImuSample) -> float:
        return math.floor(x.t * factor * rate_hz + 1e-6)
    return prev is None or tick(s) != tick(prev)


@pytest.mark.parametrize("factor", [1.0, 3.0])
def test_a_pose_sample_is_handed_over_at_once_and_the_rest_in_batches(factor: float) -> None:
    samples = [_imu(k / (200.0 * factor)) for k in range(800)]
    reads: list[list[ImuSample]] = [[s] for s in samples]
    reads.insert(403, [])  # a read that timed out: what is held goes then
    reads[600:602] = [[samples[599], samples[600]]]  # two frames in one read
    batches = _handed_over(reads, 50.0, factor)
    # Nothing lost, nothing reordered, nothing twice.
    assert [s for b in batches for s in b] == samples
    # Every sample that begins a pose is the last of its batch: its pose is not kept waiting.
    last = {id(b[-1]) for b in batches}
    for prev, s in zip([None, *samples[:-1]], samples, strict=True):
        if _begins_pose(s, prev, 50.0, factor):
            assert id(s) in last, f"the sample at {s.t} begins a pose but was held"
    # About one wake-up of the fusion thread per pose, not one per sample; none holds a
    # sample longer than the hold time.
    assert len(batches) <= 800 // 4 + 3
    assert all(b[-1].t - b[0].t <= 0.02 + 1e-9 for b in batches)


def test_a_time_out_hands_over_what_is_held() -> None:
    samples = [_imu(k / 200.0) for k in range(6)]  # T0 begins a tick
    batches = _handed_over([[samples[0]], [samples[1]], [samples[2]], []], 50.0)
    assert batches == [[samples[0]], [samples[1], samples[2]]]


def test_without_a_pose_grid_every_sample_goes_at_once() -> None:
    samples = [_imu(k / 200.0) for k in range(10)]
    assert _handed_over([[s] for s in samples], 0.0) == [[s] for s in samples]


def test_a_slow_pose_rate_still_wakes_the_fusion_thread_every_hold_time() -> None:
    samples = [_imu(k / 200.0) for k in range(400)]
    batches = _handed_over([[s] for s in samples], 1.0)
    assert [s for b in batches for s in b] == samples
    # Handed over once the held samples span the hold time (20 ms): 5 or 6 samples at 200 Hz.
    assert len(batches) >= 400 // 6
    assert all(b[-1].t - b[0].t <= 0.02 + 1 / 200 + 1e-9 for b in batches)
