"""The running daemon: reader threads, one fusion thread, zenoh, recording, systemd.

Threads and what they own:

- one reader per device (``drivers`` transports): blocking reads with short time-outs; each
  batch of samples goes on a bounded queue (full: the batch is dropped and counted, never a
  block); raw bytes go straight to the recorder's queue. An IMU sample that begins a pose
  wakes the fusion thread at once, with those held since (``_PoseGrid``, at most 20 ms);
  the aiding sensors' batches wait in their own queue for its next wake-up, and their readers
  read every ``aiding_read_period_s`` (20 ms): the delayed filter uses them seconds later, and
  each wake-up of a thread costs more CPU than the samples it brings.
- the fusion thread: takes each IMU batch as it comes, after the aiding batches queued
  meanwhile, records them in that order (the order replay repeats),
  feeds :class:`daemon.navcore.NavCore`, publishes poses, sends WATCHDOG=1 while healthy,
  READY=1 once navigating, and judges the IMU's silence in wall time: *degraded* ("imu late")
  after ``imu_late_s``, *lost* after ``lost_after_s``.
- the status thread: 1 Hz status on zenoh, in the recording and as systemd STATUS=.
- zenoh's own threads run the callbacks (status queries, set_pose), which only copy data.

Bench and test options come from the command line (``aided-ins run --help``), never from the
environment: ``ServiceOptions.stall_on_sigusr1_s`` (a test hook: SIGUSR1 stalls the fusion loop
that long, to show the watchdog stops) and ``time_scale`` (:class:`daemon.timescale.TimeScale`,
the bench's speed factor; 1 on a truck).
"""

from __future__ import annotations

import functools
import json
import logging
import math
import queue
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import fusion
from daemon.config import Config
from daemon.messages import SetPose
from daemon.navcore import Sample, make_core
from daemon.notify import Notifier
from daemon.pose_outputs import PoseOutputs, foxglove_messages
from daemon.sample_codec import sample_json
from daemon.state_store import StateStore
from daemon.thread_names import name_this_thread
from daemon.timescale import TimeScale
from fusion.measurements import Estimate, NavState, WheelSample, YawGyroSample

log = logging.getLogger(__name__)



class DeviceConfigError(ValueError):
    """A device the configuration describes cannot be set up (e.g. an unreadable DBC)."""


class Reader(Protocol):
    def read(self, timeout: float = ...) -> list[Any]: ...
    def health(self) -> Any: ...
    def close(self) -> None: ...


def _utc_offset_s(time_scale: float = 1.0, origin_s: float = 0.0) -> float:
    """UTC minus device time, s, so that a pose's ``t + offset`` is its UTC. Device time is
    host monotonic time times the bench's time scale; on the bench this "UTC" starts at the
    wall clock's at ``origin_s`` (host monotonic) and runs as fast as the drive. The wall
    clock's own steps and slews (NTP) are followed in both cases."""
    return time.time() - time.monotonic() + origin_s * (1.0 - time_scale)


@dataclass(slots=True)
class ServiceOptions:
    # No IMU sample for imu_late_s of wall time: degraded ("imu late"; the host or the link
    # stalled, the last pose is getting old); for lost_after_s: lost. One stage only would
    # either call every scheduling hiccup of a loaded computer lost, or be slow to say so.
    imu_late_s: float = 0.2
    lost_after_s: float = 1.0
    status_period_s: float = 1.0
    # Bound of each hand-over queue: IMU samples waiting (10 s at 200 Hz), aiding batches
    # (one per read period: 40 s). Half of it waiting for the fusion thread stops the watchdog.
    queue_batches: int = 2000
    read_timeout_s: float = 0.05
    aiding_read_period_s: float = 0.02
    # How long a busy thread may hold the GIL before a waiting one gets it (Python's default
    # is 5 ms, which would then be the latency tail of a pose).
    switch_interval_s: float = 0.001
    watchdog_period_s: float | None = None  # None: from WATCHDOG_USEC, else 1 s
    # Test hook: SIGUSR1 stalls the fusion loop this long (0: no hook).
    stall_on_sigusr1_s: float = 0.0
    time_scale: TimeScale = field(default_factory=TimeScale)


def make_readers(cfg: Config, raw_sink: Callable[[str, float, bytes], None] | None,
                 can_sink: Callable[[float, int, bytes], None] | None) -> dict[str, Reader]:
    """The transports of the enabled devices, keyed imu / yaw_gyro / wheels."""
    from drivers.can_transport import WheelReader
    from drivers.mounting import Mounting
    from drivers.serial_transport import DmarsReader, KvhReader
    from drivers.wheels_can import WheelSignals

    d = cfg.devices
    readers: dict[str, Reader] = {}

    def sink(name: str) -> Callable[[float, bytes], None] | None:
        if raw_sink is None:
            return None
        return lambda t, data: raw_sink(name, t, data)

    if d.imu.enabled:
        readers["imu"] = DmarsReader(d.imu.port, d.imu.baudrate, d.imu.preset,
                                     Mounting(*d.imu.mounting_rpy_deg), raw_sink=sink("imu"))
    if d.yaw_gyro.enabled:
        mount = Mounting(roll_deg=180.0 if d.yaw_gyro.axis_sign < 0 else 0.0)
        readers["yaw_gyro"] = KvhReader(d.yaw_gyro.port, d.yaw_gyro.baudrate, d.yaw_gyro.preset,
                                        d.yaw_gyro.mode, mount, raw_sink=sink("yaw_gyro"),
                                        range_deg_s=cfg.sensors.yaw_gyro_range_deg_s)
    if d.wheels.enabled:
        w = d.wheels
        signals = WheelSignals(message=w.message, left_ticks=w.left_signal,
                               right_ticks=w.right_signal)
        readers["wheels"] = WheelReader(w.interface, w.channel, w.bitrate, w.dbc or None,
                                        signals, cfg.vehicle.ticks_per_rev,
                                        wheel_radius_m=cfg.vehicle.wheel_radius_m,
                                        max_speed_mps=cfg.vehicle.max_speed_mps,
                                        raw_sink=can_sink)
    return readers


# An IMU sample that begins no pose waits in its reader for at most this long (host s) before
# the fusion thread is woken for it; see ``_PoseGrid``.
_HOLD_S = 0.02


class _PoseGrid:
    """Which IMU samples begin a pose: the first of each tick of the publication grid on the
    device clock, the rule of the pipeline's (``fusion.pipeline``) and ``fusion.replay.on_grid``.

    The IMU reader hands over a sample that begins one at once (its pose is then published as
    soon as it can be) and holds the others until the held span reaches ``_HOLD_S`` of sample
    time or a read times out: at 200 Hz and 50 poses a second the fusion thread wakes 50 times
    a second instead of 200, and each wake-up of a thread costs more than the sample it brings.
    The fusion thread takes the aiding queued meanwhile first, so the larger batches leave no
    aiding behind the filter's horizon; the recording keeps the order the fusion thread took
    the samples in, which replay repeats. At a pose rate of 0 (a pose for every sample) every
    sample is due. Where the pipeline refuses the first sample of a tick (not finite, out of
    order) its pose comes from the next one, which may then wait up to the hold time."""

    def __init__(self, rate_hz: float, time_scale: TimeScale) -> None:
        self.rate_hz = rate_hz
        self.factor = time_scale.factor
        self.tick = -math.inf

    def due(self, samples: list[Sample]) -> bool:
        """Whether one of ``samples`` (host times) begins a pose."""
        rate = self.rate_hz
        if rate <= 0.0:
            return True
        due = False
        for s in samples:
            x = s.t * self.factor * rate + 1e-6
            if not math.isfinite(x):  # the pipeline refuses it; nothing to hold it for
                return True
            tick = math.floor(x)
            if tick != self.tick:
                self.tick, due = tick, True
        return due


def _pipeline_status(pipeline: Any) -> dict[str, Any]:
    """The pipeline's own health (start, per-source tests, counters, biases), or its counters
    alone for a pipeline without one."""
    status = getattr(pipeline, "status", None)
    if callable(status):
        return dict(status())
    counters = getattr(pipeline, "counters", None)
    as_dict = getattr(counters, "as_dict", None)
    return {"counters": dict(as_dict())} if callable(as_dict) else {}


def _scale_clocks(readers: dict[str, Reader], scale: TimeScale) -> None:
    """The readers' counter clocks at the device rates in host time (the bench's speed)."""
    from drivers.timing import CounterClock

    for reader in readers.values():
        c = getattr(reader, "clock", None)
        if isinstance(c, CounterClock):
            reader.clock = c.rescaled(scale.factor)  # type: ignore[attr-defined]


class Service:
    """``start()``, then ``wait()`` until ``stop()`` (signals call it), then ``close()``."""

    def __init__(self, cfg: Config, config_text: str = "",
                 options: ServiceOptions | None = None,
                 notifier: Notifier | None = None) -> None:
        self.cfg = cfg
        self.config_text = config_text
        self.opts = options or ServiceOptions()
        self.notifier = notifier or Notifier()
        self.stop_event = threading.Event()
        # SimpleQueue: its get/put are C, where Queue's are Python code around a Condition (a
        # fresh lock per wait), 200 times a second. The bound is checked by the one producer.
        self._batches: queue.SimpleQueue[tuple[str, list[Sample]]] = queue.SimpleQueue()
        # deque append/popleft are atomic; the bound is checked before appending (approximate
        # with two aiding readers, which is all a bound against a stalled fusion thread needs).
        self._aiding: deque[tuple[str, list[Sample]]] = deque()
        self._set_pose: queue.SimpleQueue[SetPose] = queue.SimpleQueue()
        self.dropped_batches = 0
        # IMU samples handed over and taken: one writer each (the IMU reader, the fusion
        # thread), so the difference is what waits, in samples whatever the batches hold.
        self._imu_queued = 0
        self._imu_taken = 0
        # The saved navigation state, read once: the prior of this start (and recorded, so a
        # replay starts from it too).
        self.state_store: StateStore | None = None
        prior = None
        if cfg.state.enabled:
            st = cfg.state
            self.state_store = StateStore(Path(st.directory), st.max_moving_age_s,
                                          st.max_parked_age_s)
            prior = self.state_store.read(cfg.fusion.mode,
                                          self.opts.time_scale.device_time(time.monotonic()),
                                          time.time())
        self._prior_json = json.dumps(prior.state.as_dict()) if prior is not None else ""
        self._prior_elapsed = prior.elapsed_s if prior is not None else None
        self.core = make_core(cfg, self.opts.time_scale, prior)
        self._snapshot: Any = None  # the fusion thread's latest, for the status thread to save
        self._last_snapshot_t = -math.inf
        # The pipeline's status, taken by the fusion thread (the only one that may read the
        # filter) a few times a second, for the status thread.
        self._pipeline_status: dict[str, Any] = _pipeline_status(self.core.pipeline)
        self._last_pipeline_status_t = -math.inf
        self.state = NavState.INITIALIZING
        self._imu_late = False  # degraded only because no IMU sample came for imu_late_s
        self._lock = threading.Lock()
        self._status_json = b"{}"
        self._seq = 0
        self._clock_origin = time.monotonic()
        self._utc_offset = _utc_offset_s(self.opts.time_scale.factor, self._clock_origin)
        self.outputs = PoseOutputs.from_config(cfg)  # JSON, ROS 2, Foxglove forms of a pose
        self.foxglove: Any = None
        self._last_imu_wall = -math.inf
        self._started = time.monotonic()
        self._ready_sent = False
        self._last_watchdog = -math.inf
        self._stall_until = 0.0
        self._fusion_beat = time.monotonic()
        self._fusion_error: str | None = None  # the last one, kept for the status
        self._fusion_errors = 0
        self._fusion_error_t = -math.inf
        self.recorder: Any = None
        self.zenoh: Any = None
        self._session: Any = None
        self.readers: dict[str, Reader] = {}
        self._threads: list[threading.Thread] = []
        wd = self.opts.watchdog_period_s
        self._watchdog_period = wd if wd is not None else (Notifier.watchdog_interval_s() or 1.0)

    # ---- life cycle ------------------------------------------------------------------------
    def start(self) -> None:
        from daemon.zenoh_config import ros2_keys
        from daemon.zenoh_io import NavZenoh, open_configured

        sys.setswitchinterval(self.opts.switch_interval_s)

        z = self.cfg.zenoh
        self._session = open_configured(z)
        self.zenoh = NavZenoh(self._session, z.prefix, self.status_bytes, self._set_pose.put,
                              ros2_keys(z))
        if self.cfg.foxglove.enabled:
            from daemon.foxglove_live import FoxgloveLive

            fc = self.cfg.foxglove
            self.foxglove = FoxgloveLive(fc.host, fc.port, z.prefix)
        if self.cfg.recording.enabled:
            from daemon.mcap_replay import code_fingerprint
            from daemon.pose_json import POSE_VERSION
            from daemon.recorder import Recorder

            rc = self.cfg.recording
            self.recorder = Recorder(Path(rc.directory), int(rc.max_file_mb * 1e6),
                                     rc.flush_interval_s,
                                     {"config": self.config_text, "format": "aided-ins 1",
                                      "time_scale": repr(self.opts.time_scale.factor),
                                      "prior": self._prior_json,
                                      "prior_elapsed_s": repr(self._prior_elapsed),
                                      "pose_version": str(POSE_VERSION),
                                      "fusion_sha1": code_fingerprint()},
                                     prefix=z.prefix, time_scale=self.opts.time_scale.factor,
                                     utc_offset_ns=round(self._utc_offset * 1e9))
        if self.recorder is not None or self.foxglove is not None:
            # The Foxglove messages of each pose, imported now rather than by the first pose
            # (in the fusion thread with the live view, else in the recorder's): 6-8 ms here,
            # and that pose was up to 21 ms late on the bench (the old build's worst was 3 ms).
            foxglove_messages()
        rec = self.recorder
        raw_sink = (lambda name, t, data: rec.raw(name, round(t * 1e9), data)) if rec else None
        can_sink = ((lambda t, aid, data: rec.can(round(t * 1e9), aid, data))
                    if rec else None)
        try:
            self.readers = make_readers(self.cfg, raw_sink, can_sink)
        except Exception as exc:  # cantools and the codecs raise many kinds for a bad file
            raise DeviceConfigError(f"devices: {type(exc).__name__}: {exc}") from exc
        if not self.opts.time_scale.real_time:
            _scale_clocks(self.readers, self.opts.time_scale)
            log.warning("bench time scale %.3g: sample times are device time",
                        self.opts.time_scale.factor)
        for name, reader in self.readers.items():
            self._spawn(f"read-{name}", self._read_loop, name, reader)
        self._spawn("fusion", self._fusion_loop)
        self._spawn("status", self._status_loop)
        if self.opts.stall_on_sigusr1_s > 0:
            signal.signal(signal.SIGUSR1, self._on_stall_signal)
        self.notifier.status("initializing: waiting for the IMU")
        log.info("aided-ins running: zenoh %s %s, prefix %s", z.mode,
                 z.listen if z.mode != "client" else z.connect, z.prefix)
        compiled = fusion.compiled_modules()
        if compiled:
            log.info("fusion hot path compiled: %s", ", ".join(compiled))
        else:  # correct, but about twice the CPU: say so (fusion's own warning says why)
            log.warning("fusion runs uncompiled (about twice the CPU): a pip install compiles it")

    def _spawn(self, name: str, target: Callable[..., None], *args: Any) -> None:
        def run(*a: Any) -> None:
            name_this_thread(name)
            target(*a)

        t = threading.Thread(target=run, args=args, name=name, daemon=True)
        self._threads.append(t)
        t.start()

    def stop(self) -> None:
        self.stop_event.set()

    def wait(self, timeout: float | None = None) -> bool:
        return self.stop_event.wait(timeout)

    def close(self) -> None:
        self.stop_event.set()
        self.notifier.stopping("stopping")
        for t in self._threads:
            t.join(2.0)
        # The state once more at stop, from this thread now the fusion thread is done.
        self._take_snapshot(math.inf)
        self._save_state()
        for reader in self.readers.values():
            try:
                reader.close()
            except Exception as exc:
                log.debug("close reader: %s", exc)
        if self.foxglove is not None:
            self.foxglove.close()
        if self.zenoh is not None:
            self.zenoh.close()
        if self._session is not None:
            self._session.close()
        if self.recorder is not None:
            self.recorder.close()
        self.notifier.close()

    def _imu_waiting(self) -> int:
        """IMU samples handed over that the fusion thread has not taken yet."""
        return self._imu_queued - self._imu_taken

    def _take_snapshot(self, now: float) -> None:
        """In the fusion thread (the only one that may read the filter): the pipeline's status
        five times a second and, once a second, the state to save, for the status thread."""
        if now - self._last_pipeline_status_t >= 0.2:
            self._last_pipeline_status_t = now
            self._pipeline_status = _pipeline_status(self.core.pipeline)
        if self.state_store is None or now - self._last_snapshot_t < 1.0:
            return
        self._last_snapshot_t = now
        snapshot = getattr(self.core.pipeline, "snapshot", None)
        if callable(snapshot):
            self._snapshot = snapshot(time.time())

    def _save_state(self) -> None:
        state, self._snapshot = self._snapshot, None
        if state is not None and self.state_store is not None:
            self.state_store.write(state)

    def _on_stall_signal(self, _signum: int, _frame: object) -> None:
        log.warning("test hook: stalling the fusion loop for %.1f s",
                    self.opts.stall_on_sigusr1_s)
        self._stall_until = time.monotonic() + self.opts.stall_on_sigusr1_s

    # ---- threads ---------------------------------------------------------------------------
    def _read_loop(self, name: str, reader: Reader) -> None:
        log.debug("reader %s: thread %d", name, threading.get_native_id())
        timeout = self.opts.read_timeout_s
        imu = name == "imu"
        held: list[Sample] = []  # IMU samples not handed over yet (no pose begins with them)
        grid = _PoseGrid(self.cfg.zenoh.pose_rate_hz, self.opts.time_scale)
        while not self.stop_event.is_set():
            try:
                samples = reader.read(timeout)
            except Exception:
                # A transport is meant to swallow its I/O trouble; anything else is a bug, but
                # one device must not take navigation down.
                log.exception("%s reader failed; retrying", name)
                time.sleep(0.2)
                continue
            if imu:
                if samples:
                    held += samples
                    if not grid.due(samples) and held[-1].t - held[0].t < _HOLD_S:
                        continue
                elif not held:
                    continue
                if self._imu_waiting() >= self.opts.queue_batches:
                    self.dropped_batches += 1
                else:
                    self._imu_queued += len(held)  # this thread's count, the fusion its own
                    self._batches.put((name, held))
                held = []
                continue
            if not samples:
                continue
            if len(self._aiding) >= self.opts.queue_batches:
                self.dropped_batches += 1
            else:
                self._aiding.append((name, samples))
            time.sleep(self.opts.aiding_read_period_s)  # C, unlike Event.wait

    def _fusion_loop(self) -> None:
        log.debug("fusion: thread %d", threading.get_native_id())
        last_clock = -math.inf
        while not self.stop_event.is_set():
            now = time.monotonic()
            self._fusion_beat = now
            if now < self._stall_until:
                time.sleep(0.05)
                continue
            try:
                name, samples = self._batches.get(timeout=0.02)
            except queue.Empty:
                name, samples = "", []
            try:
                if now - last_clock >= 1.0:
                    # UTC offset refreshed once a second and recorded, so replay uses the same.
                    last_clock = now
                    self._utc_offset = _utc_offset_s(self.opts.time_scale.factor,
                                                     self._clock_origin)
                    if self.recorder is not None:
                        self.recorder.event("clock", time.monotonic_ns(), json.dumps(
                            {"utc_offset_s": self._utc_offset}).encode())
                while True:
                    try:
                        request = self._set_pose.get_nowait()
                    except queue.Empty:
                        break
                    if self.recorder is not None:
                        self.recorder.event("set_pose", time.monotonic_ns(), json.dumps({
                            k: v for k, v in (("lat_deg", request.latitude_deg),
                                              ("lon_deg", request.longitude_deg),
                                              ("height_m", request.height_m),
                                              ("heading_deg", request.heading_deg))
                            if v is not None}).encode())
                    self.core.set_pose(request)
                # The aiding queued meanwhile first: the IMU batch moves the filter's horizon
                # on by up to the hold time, which without MCRA would leave aiding samples
                # behind the reorder window (50 ms), late and unused.
                aiding = self._aiding
                while aiding:
                    self._process(*aiding.popleft())
                if samples:
                    self._imu_taken += len(samples)
                    self._process(name, samples)
                mono = time.monotonic()
                self._judge(mono)
                self._take_snapshot(mono)
            except Exception as exc:
                self._fusion_error = f"{type(exc).__name__}: {exc}"
                self._fusion_errors += 1
                self._fusion_error_t = time.monotonic()
                log.exception("fusion step failed")
                time.sleep(0.1)

    def _process(self, name: str, samples: list[Sample]) -> None:
        rec = self.recorder
        t_ns = time.monotonic_ns()
        if name == "imu":
            self._last_imu_wall = time.monotonic()
        if not self.opts.time_scale.real_time:
            samples = self._to_device_time(name, samples)
        live = self.foxglove
        for s in samples:
            encoded = None
            if live is not None:
                encoded = sample_json(s)
                live.log(encoded[0], round((s.t + self._utc_offset) * 1e9), encoded[1])
            if rec is not None:  # encoded in the recorder's thread unless done here already
                rec.sample(t_ns, s, encoded)
            for est in self.core.push(s):
                self._publish(est)

    def _to_device_time(self, name: str, samples: list[Sample]) -> list[Sample]:
        """Bench time scale: host times to device times; rates the transports formed from
        host intervals (wheel ticks, KVH angle modes) back to device rates."""
        ts = self.opts.time_scale
        t, rate = ts.device_time, ts.device_rate
        if name == "wheels":
            return [replace(s, t=t(s.t), left_rad_s=rate(s.left_rad_s),
                            right_rad_s=rate(s.right_rad_s))
                    for s in samples if isinstance(s, WheelSample)]
        if name == "yaw_gyro" and self.cfg.devices.yaw_gyro.mode != "R":
            return [replace(s, t=t(s.t), rate_rad_s=rate(s.rate_rad_s))
                    for s in samples if isinstance(s, YawGyroSample)]
        return [replace(s, t=t(s.t)) for s in samples]

    def _publish(self, est: Estimate) -> None:
        rec, live = self.recorder, self.foxglove
        outputs = self.outputs
        forms = outputs.make(est, self._seq, self._utc_offset, self.core.corrections,
                             ros=self.cfg.zenoh.ros2.enabled, start=self.core.start_words)
        self._seq += 1
        self.zenoh.publish_pose(forms.json)
        self.zenoh.publish_ros2(forms.odometry, forms.tf)  # nothing when ROS 2 is off
        if rec is None and live is None:
            return
        t_ns, log_ns = time.monotonic_ns(), forms.views.stamp_ns
        if live is not None:
            pose_topic = f"{self.cfg.zenoh.prefix.rstrip('/')}/pose"
            for topic, data in [(pose_topic, forms.json), *outputs.recorded(forms)]:
                live.log(topic, log_ns, data)
                if rec is not None:
                    rec.message(topic, t_ns, data, log_ns)
        elif rec is not None:
            # The recording's other forms are made in its writer thread, off this one.
            rec.pose(t_ns, forms.json, log_ns)
            rec.later(t_ns, log_ns, functools.partial(outputs.recorded, forms))

    def _judge(self, now: float) -> None:
        """State, READY=1 and the watchdog, from the fusion thread only."""
        prev = self.state
        silent_s = now - self._last_imu_wall
        self._imu_late = False
        if silent_s > self.opts.lost_after_s:
            state = NavState.LOST if self.core.counters.imu else NavState.INITIALIZING
        else:
            state = self.core.state
            if silent_s > self.opts.imu_late_s and state in (NavState.NAVIGATING,
                                                              NavState.DEGRADED):
                state, self._imu_late = NavState.DEGRADED, True
        self.state = state
        if state is not prev:
            log.info("state %s -> %s%s", prev, state, self._reasons_text())
            if ((self._imu_late or state is NavState.LOST)
                    and self.core.last_estimate is not None):
                # Tell pose subscribers what the last pose is worth now: no new one comes
                # until the IMU does.
                self._publish(replace(self.core.last_estimate, state=state))
        if not self._ready_sent and state in (NavState.NAVIGATING, NavState.DEGRADED):
            self._ready_sent = True
            self.notifier.ready(self.status_words())
        backlog = self._imu_waiting()
        # Healthy: no step failed for half a watchdog period (the period is half of systemd's
        # WatchdogSec, so one bad step delays a ping by less than that; a loop that keeps
        # failing stops the watchdog and systemd restarts the daemon).
        healthy = (now - self._fusion_error_t > 0.5 * self._watchdog_period
                   and backlog < self.opts.queue_batches // 2)
        if healthy and now - self._last_watchdog >= self._watchdog_period:
            self._last_watchdog = now
            self.notifier.watchdog()

    def _status_loop(self) -> None:
        log.debug("status: thread %d", threading.get_native_id())
        while not self.stop_event.wait(self.opts.status_period_s):
            try:
                self.zenoh.log_rejections(time.monotonic())
                self._save_state()
                payload = self._make_status()
                with self._lock:
                    self._status_json = payload
                self.zenoh.publish_status(payload)
                if self.recorder is not None:
                    self.recorder.status(time.monotonic_ns(), payload)
                if self.foxglove is not None:
                    now_utc = (time.monotonic() * self.opts.time_scale.factor
                               + self._utc_offset)  # on the device clock, as the poses
                    self.foxglove.log(f"{self.cfg.zenoh.prefix.rstrip('/')}/status",
                                      round(now_utc * 1e9), payload)
                self.notifier.status(self.status_words())
            except Exception:
                log.exception("status failed")

    # ---- status ----------------------------------------------------------------------------
    def _problems(self) -> dict[str, str]:
        p = dict(self.core.problems)
        if self._imu_late:
            p["imu"] = "late"
        return p

    def _reasons_text(self) -> str:
        p = self._problems()
        return (": " + ", ".join(f"{k} {v}" for k, v in sorted(p.items()))) if p else ""

    def status_words(self) -> str:
        words = str(self.state)
        if self.state is NavState.DEGRADED:
            words += self._reasons_text()
        elif self.state is NavState.LOST:
            words += ": no IMU data"
        if self.recorder is not None and self.recorder.error:
            words += f"; {self.recorder.error}"
        if self._fusion_error:
            words += f"; fusion errors {self._fusion_errors}, last {self._fusion_error}"
        return words

    def status_bytes(self) -> bytes:
        """A fresh status for a query (the 1 Hz publication is the same, once a second)."""
        try:
            return self._make_status()
        except Exception:
            log.exception("status query failed; answering the last published status")
            with self._lock:
                return self._status_json

    def _make_status(self) -> bytes:
        now = time.monotonic()
        sensors = {}
        for name, reader in self.readers.items():
            try:
                sensors[name] = reader.health().as_dict()
            except Exception as exc:
                sensors[name] = {"error": str(exc)}
        c = self.core.counters
        est = self.core.last_estimate
        rec = self.recorder
        status = {
            "t_mono": now,
            "uptime_s": now - self._started,
            "state": str(self.state),
            "words": self.status_words(),
            "degraded": self._problems() if self.state is NavState.DEGRADED else {},
            "problems": self._problems(),
            "sensors": sensors,
            "fusion": {
                "imu": c.imu, "yaw_gyro": c.yaw_gyro, "wheels": c.wheels,
                "estimates": c.estimates, "published": c.published,
                "out_of_order": c.out_of_order, "set_pose": c.set_pose,
                "dropped_batches": self.dropped_batches,
                "queue": self._imu_waiting() + len(self._aiding),
                "error": self._fusion_error, "errors": self._fusion_errors,
                "std_horizontal_m": (math.hypot(est.std_north_m, est.std_east_m)
                                     if est is not None else None),
                "std_yaw_deg": math.degrees(est.std_yaw_rad) if est is not None else None,
            },
            "pipeline": self._pipeline_status,
            "saved_state": ({"enabled": False} if self.state_store is None else {
                "enabled": True, "file": str(self.state_store.path),
                "at_start": self.state_store.read_result, "writes": self.state_store.writes,
                "error": self.state_store.error}),
            "recording": {
                "enabled": rec is not None,
                "active": bool(rec is not None and rec.active),
                "error": rec.error if rec is not None else None,
                "file": str(rec.paths[-1]) if rec is not None and rec.paths else None,
                "messages": rec.stats.messages if rec is not None else 0,
                "dropped": rec.stats.dropped if rec is not None else 0,
            },
            "set_pose_rejected": self.zenoh.set_pose_rejected if self.zenoh else 0,
            "zenoh": {"set_pose": (self.zenoh.set_pose_inbox.counters.as_dict()
                                   if self.zenoh else {})},
        }
        if not self.opts.time_scale.real_time:
            status["bench"] = {"time_scale": self.opts.time_scale.factor}
        return json.dumps(status, default=str).encode()
