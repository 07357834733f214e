"""The fusion thread's work without the thread: samples in, poses to publish out.

``NavCore`` is deterministic: the same sequence of calls gives the same poses, bit for bit. The
service calls it from its fusion thread; replay calls it with the samples a recording holds in
the order the fusion thread took them, and so reproduces the published poses exactly.

Health is judged on the *data* clock (the newest IMU sample time), not the wall clock, so it
replays too: an aiding sensor that has given nothing for ``aiding_timeout_s`` of IMU time, or
only invalid samples, makes a navigating solution *degraded* and the status names it. ``lost``
(no IMU at all) needs the wall clock and is the service's call.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from daemon.config import Config
from daemon.messages import SetPose
from daemon.timescale import TimeScale
from fusion.measurements import Estimate, ImuSample, NavState, WheelSample, YawGyroSample
from fusion.navstate import Prior
from fusion.pipeline import (
    DEGRADED_HEADING_UNSEEN,
    DEGRADED_IMU_OUTAGE,
    DEGRADED_NOT_FUSED,
    DEGRADED_POSITION_UNKNOWN,
)

log = logging.getLogger(__name__)

# The pipeline's reasons for a degraded pose as the status names them (problem, words).
_PIPELINE_PROBLEMS = {
    DEGRADED_IMU_OUTAGE: ("imu", "outage bridged by dead reckoning"),
    DEGRADED_NOT_FUSED: ("aiding", "not fused"),
    DEGRADED_POSITION_UNKNOWN: ("position", "unknown"),
    DEGRADED_HEADING_UNSEEN: ("heading", "unknown"),
}

Sample = ImuSample | YawGyroSample | WheelSample

# An aiding sensor silent (or invalid) this long in device time makes the solution degraded.
AIDING_TIMEOUT_S = 0.5

# Pipeline counters whose every increment may make the published pose jump (a filter reset):
# with the accepted set_pose requests they are :attr:`NavCore.corrections`, which ROS's
# map -> odom takes up (daemon.ros_frames). Name a new kind of jump here.
CORRECTION_COUNTERS: tuple[str, ...] = ("resets",)


class PipelineLike(Protocol):
    def push_imu(self, sample: ImuSample) -> Any: ...
    def push_yaw_gyro(self, sample: YawGyroSample) -> Any: ...
    def push_wheels(self, sample: WheelSample) -> Any: ...


def make_pipeline(cfg: Config, time_scale: TimeScale | None = None,
                  prior: Prior | None = None) -> PipelineLike:
    """The INS pipeline (fusion.pipeline) configured from the daemon configuration."""
    from daemon.pipeline_factory import pipeline_from_config

    return pipeline_from_config(cfg, time_scale, prior)


def make_core(cfg: Config, time_scale: TimeScale | None = None,
              prior: Prior | None = None) -> NavCore:
    """The core the service runs, and replay rebuilds (same configuration, same scale, same
    saved state to start from)."""
    ts = time_scale if time_scale is not None else TimeScale()
    return NavCore(cfg, make_pipeline(cfg, ts, prior),
                   aiding_timeout_s=ts.device_duration(AIDING_TIMEOUT_S))


def _estimates(out: Any) -> list[Estimate]:
    # The pipeline returns an Estimate, None, or a sequence of them.
    if out is None:
        return []
    if isinstance(out, Estimate):
        return [out]
    return list(out)


@dataclass(slots=True)
class AidingHealth:
    """One aiding sensor as the fusion thread sees it."""

    name: str
    enabled: bool
    timeout_s: float
    last_t: float = -math.inf
    last_valid_t: float = -math.inf
    samples: int = 0
    invalid: int = 0

    def problem(self, now_t: float) -> str | None:
        if not self.enabled:
            return None
        if now_t - self.last_t > self.timeout_s:
            return "silent"
        if now_t - self.last_valid_t > self.timeout_s:
            return "invalid"
        return None


@dataclass(slots=True)
class CoreCounters:
    imu: int = 0
    yaw_gyro: int = 0
    wheels: int = 0
    estimates: int = 0
    published: int = 0
    out_of_order: int = 0
    set_pose: int = 0


@dataclass(slots=True)
class NavCore:
    cfg: Config
    pipeline: PipelineLike
    aiding_timeout_s: float = AIDING_TIMEOUT_S
    counters: CoreCounters = field(default_factory=CoreCounters)
    state: NavState = NavState.INITIALIZING
    problems: dict[str, str] = field(default_factory=dict)
    last_estimate: Estimate | None = None
    last_imu_t: float = -math.inf
    set_pose_applied: int = 0
    _yaw: AidingHealth = field(init=False)
    _wheels: AidingHealth = field(init=False)
    _rate_hz: float = field(init=False)
    _pub_tick: float = field(init=False, default=-math.inf)
    _start_of: object = field(init=False, default=None)
    _start_words: str = field(init=False, default="")

    def __post_init__(self) -> None:
        d = self.cfg.devices
        self._yaw = AidingHealth("yaw_gyro", d.yaw_gyro.enabled, self.aiding_timeout_s)
        self._wheels = AidingHealth("wheels", d.wheels.enabled, self.aiding_timeout_s)
        self._rate_hz = self.cfg.zenoh.pose_rate_hz

    # ---- inputs ----------------------------------------------------------------------------
    def push(self, sample: Sample) -> list[Estimate]:
        """Feed one sample; returns the estimates to publish now (state filled in)."""
        if isinstance(sample, ImuSample):
            return self._imu(sample)
        if isinstance(sample, YawGyroSample):
            self.counters.yaw_gyro += 1
            self._note(self._yaw, sample.t, sample.valid)
            return self._publishable(_estimates(self.pipeline.push_yaw_gyro(sample)))
        self.counters.wheels += 1
        self._note(self._wheels, sample.t, sample.valid)
        return self._publishable(_estimates(self.pipeline.push_wheels(sample)))

    def push_many(self, samples: Iterable[Sample]) -> list[Estimate]:
        out: list[Estimate] = []
        for s in samples:
            out.extend(self.push(s))
        return out

    def set_pose(self, request: SetPose) -> bool:
        """Hand a set_pose request to the pipeline; False if it cannot take one."""
        self.counters.set_pose += 1
        set_heading = getattr(self.pipeline, "set_pose", None)
        set_position = getattr(self.pipeline, "set_position", None)
        if set_heading is None or set_position is None:
            log.warning("the pipeline does not take set_pose; ignored")
            return False
        r = request
        if r == SetPose():
            log.warning("set_pose without any value; ignored")
            return False
        # The heading first: turning the delayed filter turns the motion the published pose
        # made since, which would move a position set before it (52 m at 15 m/s over the
        # 3.5 s of MCRA's delay, turned by 100°: 80 m).
        if r.heading_deg is not None:
            set_heading(math.radians(r.heading_deg))
        if r.latitude_deg is not None or r.longitude_deg is not None or r.height_m is not None:
            set_position(None if r.latitude_deg is None else math.radians(r.latitude_deg),
                         None if r.longitude_deg is None else math.radians(r.longitude_deg),
                         r.height_m)
        self.set_pose_applied += 1
        return True

    @property
    def corrections(self) -> int:
        """Announced jumps of the published pose so far: accepted set_pose requests and the
        pipeline's :data:`CORRECTION_COUNTERS`. A pose made after it changed may have jumped."""
        counters = getattr(self.pipeline, "counters", None)
        return self.set_pose_applied + sum(int(getattr(counters, name, 0))
                                           for name in CORRECTION_COUNTERS)

    @property
    def start_words(self) -> str:
        """How navigation started, in words, for the pose ("" before it has). The pipeline's
        start record is replaced at each start, so its words are made once per start."""
        info = getattr(self.pipeline, "start_info", None)
        if info is not self._start_of:
            self._start_of = info
            words = getattr(info, "words", None)
            started = bool(getattr(info, "way", ""))
            self._start_words = str(words()) if callable(words) and started else ""
        return self._start_words

    # ---- internals -------------------------------------------------------------------------
    def _note(self, h: AidingHealth, t: float, valid: bool) -> None:
        h.samples += 1
        h.last_t = max(h.last_t, t)
        if valid:
            h.last_valid_t = max(h.last_valid_t, t)
        else:
            h.invalid += 1

    def _imu(self, sample: ImuSample) -> list[Estimate]:
        self.counters.imu += 1
        if sample.t < self.last_imu_t:
            self.counters.out_of_order += 1
        self.last_imu_t = max(self.last_imu_t, sample.t)
        now = self.last_imu_t
        problems = {}
        for h in (self._yaw, self._wheels):
            p = h.problem(now)
            if p is not None:
                problems[h.name] = p
        self.problems = problems
        out = self._publishable(_estimates(self.pipeline.push_imu(sample)))
        if not out:
            # Between poses (the pipeline makes them on the publication grid only), or none
            # yet: the state as of this sample, from the pipeline's and the aiding's.
            state = NavState(getattr(self.pipeline, "state", NavState.INITIALIZING))
            if state is NavState.NAVIGATING and self.problems:
                state = NavState.DEGRADED
            elif state is NavState.DEGRADED and not self.problems:
                self.problems = self._pipeline_problem()
            self.state = state
        return out

    def _pipeline_problem(self) -> dict[str, str]:
        """The pipeline's own judgement when the aiding streams are fine: the pose bridges an
        IMU outage, samples arrive but none could be fused, or the position or the heading is
        unknown (an in-motion start away from the start pose, an outage no aid saw)."""
        reason = str(getattr(self.pipeline, "degraded_reason", ""))
        name, words = _PIPELINE_PROBLEMS.get(reason, ("fusion", reason or "degraded"))
        return {name: words}

    def _publishable(self, estimates: list[Estimate]) -> list[Estimate]:
        out: list[Estimate] = []
        for est in estimates:
            self.counters.estimates += 1
            state = est.state
            if state is NavState.NAVIGATING and self.problems:
                state = NavState.DEGRADED
            elif state is NavState.DEGRADED and not self.problems:
                self.problems = self._pipeline_problem()
            if state is not est.state:
                est = replace(est, state=state)
            self.state = state
            self.last_estimate = est
            rate = self._rate_hz
            if rate > 0.0:
                # The first estimate in each tick of a fixed grid, so the rate does not creep
                # with sample jitter (the pipeline makes only those: fusion.replay.on_grid's
                # rule, also here for a pipeline that makes more).
                tick = float(math.floor(est.t * rate + 1e-6))
                if tick == self._pub_tick:
                    continue
                self._pub_tick = tick
            out.append(est)
        self.counters.published += len(out)
        return out
