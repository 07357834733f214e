"""The running daemon: reader threads, one fusion thread, zenoh, recording, systemd.

Threads and what they own:

- one reader per device (``drivers`` transports): blocking reads with short time-outs; each
  batch of samples goes on a bounded queue (full: the batch is dropped and counted, never a
  block); raw bytes go straight to the recorder's queue. IMU batches wake the fusion thread;
  the aiding sensors' batches wait in their own queue for its next wake-up, and their readers
  read every ``aiding_read_period_s`` (20 ms): the delayed filter uses them seconds later, and
  each wake-up of a thread costs more CPU than the samples it brings.
- the fusion thread: takes each IMU batch as it comes, then the aiding batches queued
  meanwhile, records them in that order (the order replay repeats),
  feeds :class:`daemon.navcore.NavCore`, publishes poses, sends WATCHDOG=1 while healthy,
  READY=1 once navigating, and judges *lost* (no IMU sample for ``lost_after_s`` of wall time).
- the status thread: 1 Hz status on zenoh, in the recording and as systemd STATUS=.
- zenoh's own threads run the callbacks (status queries, set_pose), which only copy data.

Test hook (documented, off unless ``AIDED_INS_TEST_HOOKS=1``): SIGUSR1 stalls the fusion loop
for ``AIDED_INS_STALL_S`` seconds (default 5), to show the watchdog stops.

Bench time scale (``AIDED_INS_BENCH_SPEED``, default 1; with ``AIDED_INS_BENCH_EPOCH``, host
monotonic s): when the fake devices run ``speed`` times faster than real time, the readers'
counter clocks run at ``speed`` times the device rates and every sample time becomes
``epoch + (t - epoch) * speed``, so the fusion sees device time (the INS integrates with the
device's sample interval) and ``t - epoch`` is simulator time. Never set on a truck.
"""

from __future__ import annotations

import json
import logging
import math
import os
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
from daemon.pose_json import encode_pose
from daemon.sample_codec import encode_sample
from daemon.thread_names import name_this_thread
from fusion.measurements import Estimate, NavState, WheelSample, YawGyroSample

log = logging.getLogger(__name__)



class DeviceConfigError(ValueError):
    """A device the configuration describes cannot be set up (e.g. an unreadable DBC)."""


class Reader(Protocol):
    def read(self, timeout: float = ...) -> list[Any]: ...
    def health(self) -> Any: ...
    def close(self) -> None: ...


def _utc_offset_s() -> float:
    return time.time() - time.monotonic()


@dataclass(slots=True)
class ServiceOptions:
    lost_after_s: float = 0.2
    status_period_s: float = 1.0
    queue_batches: int = 2000
    read_timeout_s: float = 0.05
    aiding_read_period_s: float = 0.02
    # How long a busy thread may hold the GIL before a waiting one gets it (Python's default
    # is 5 ms, which would then be the latency tail of a pose).
    switch_interval_s: float = field(default_factory=lambda: float(
        os.environ.get("AIDED_INS_SWITCH_INTERVAL_S", "0.001")))
    watchdog_period_s: float | None = None  # None: from WATCHDOG_USEC, else 1 s
    test_hooks: bool = field(default_factory=lambda: os.environ.get("AIDED_INS_TEST_HOOKS") == "1")
    stall_s: float = field(default_factory=lambda: float(os.environ.get("AIDED_INS_STALL_S", "5")))
    time_scale: float = field(
        default_factory=lambda: float(os.environ.get("AIDED_INS_BENCH_SPEED", "1")))
    time_epoch: float | None = field(default_factory=lambda: (
        float(os.environ["AIDED_INS_BENCH_EPOCH"]) if "AIDED_INS_BENCH_EPOCH" in os.environ
        else None))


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


def _pipeline_counters(pipeline: Any) -> dict[str, Any]:
    counters = getattr(pipeline, "counters", None)
    as_dict = getattr(counters, "as_dict", None)
    return dict(as_dict()) if callable(as_dict) else {}


def _scale_clocks(readers: dict[str, Reader], scale: float) -> None:
    from drivers.timing import CounterClock

    for reader in readers.values():
        c = getattr(reader, "clock", None)
        if isinstance(c, CounterClock):
            reader.clock = CounterClock(  # type: ignore[attr-defined]
                c.nominal_rate_hz * scale, window_s=c.window_s, latency_s=c.latency_s,
                learn_rate=c.learn_rate, rate_window_s=c.rate_window_s)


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
        self.core = make_core(cfg, self.opts.time_scale)
        self.state = NavState.INITIALIZING
        self._lock = threading.Lock()
        self._status_json = b"{}"
        self._seq = 0
        self._utc_offset = _utc_offset_s()
        self._last_imu_wall = -math.inf
        self._started = time.monotonic()
        self._epoch = self.opts.time_epoch if self.opts.time_epoch is not None else self._started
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
        from daemon.zenoh_io import NavZenoh, open_session

        sys.setswitchinterval(self.opts.switch_interval_s)

        z = self.cfg.zenoh
        self._session = open_session(z.mode, z.listen, z.connect, z.multicast_scouting)
        self.zenoh = NavZenoh(self._session, z.prefix, self.status_bytes, self._set_pose.put,
                              z.ros2_odometry_key)
        if self.cfg.recording.enabled:
            from daemon.mcap_replay import code_fingerprint
            from daemon.recorder import Recorder

            rc = self.cfg.recording
            self.recorder = Recorder(Path(rc.directory), int(rc.max_file_mb * 1e6),
                                     rc.flush_interval_s,
                                     {"config": self.config_text, "format": "aided-ins 1",
                                      "time_scale": repr(self.opts.time_scale),
                                      "fusion_sha1": code_fingerprint()},
                                     prefix=z.prefix)
        rec = self.recorder
        raw_sink = (lambda name, t, data: rec.raw(name, round(t * 1e9), data)) if rec else None
        can_sink = ((lambda t, aid, data: rec.can(round(t * 1e9), aid, data))
                    if rec else None)
        try:
            self.readers = make_readers(self.cfg, raw_sink, can_sink)
        except Exception as exc:  # cantools and the codecs raise many kinds for a bad file
            raise DeviceConfigError(f"devices: {type(exc).__name__}: {exc}") from exc
        if self.opts.time_scale != 1.0:
            _scale_clocks(self.readers, self.opts.time_scale)
            log.warning("bench time scale %.3g: sample times are device time",
                        self.opts.time_scale)
        for name, reader in self.readers.items():
            self._spawn(f"read-{name}", self._read_loop, name, reader)
        self._spawn("fusion", self._fusion_loop)
        self._spawn("status", self._status_loop)
        if self.opts.test_hooks:
            signal.signal(signal.SIGUSR1, self._on_stall_signal)
        self.notifier.status("initializing: waiting for the IMU")
        log.info("aided-ins running: zenoh %s %s, prefix %s", z.mode,
                 z.listen if z.mode != "client" else z.connect, z.prefix)
        compiled = fusion.compiled_modules()
        if compiled:
            log.info("fusion hot path compiled: %s", ", ".join(compiled))
        else:  # correct, but about twice the CPU: say so
            log.warning("fusion runs uncompiled (no mypyc build): install with pip to compile")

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
        for reader in self.readers.values():
            try:
                reader.close()
            except Exception as exc:
                log.debug("close reader: %s", exc)
        if self.zenoh is not None:
            self.zenoh.close()
        if self._session is not None:
            self._session.close()
        if self.recorder is not None:
            self.recorder.close()
        self.notifier.close()

    def _on_stall_signal(self, _signum: int, _frame: object) -> None:
        log.warning("test hook: stalling the fusion loop for %.1f s", self.opts.stall_s)
        self._stall_until = time.monotonic() + self.opts.stall_s

    # ---- threads ---------------------------------------------------------------------------
    def _read_loop(self, name: str, reader: Reader) -> None:
        log.debug("reader %s: thread %d", name, threading.get_native_id())
        timeout = self.opts.read_timeout_s
        imu = name == "imu"
        while not self.stop_event.is_set():
            try:
                samples = reader.read(timeout)
            except Exception:
                # A transport is meant to swallow its I/O trouble; anything else is a bug, but
                # one device must not take navigation down.
                log.exception("%s reader failed; retrying", name)
                time.sleep(0.2)
                continue
            if not samples:
                continue
            if imu:
                if self._batches.qsize() >= self.opts.queue_batches:
                    self.dropped_batches += 1
                else:
                    self._batches.put((name, samples))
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
                    self._utc_offset = _utc_offset_s()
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
                if samples:
                    self._process(name, samples)
                aiding = self._aiding
                while aiding:
                    self._process(*aiding.popleft())
                self._judge(time.monotonic())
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
        if self.opts.time_scale != 1.0:
            samples = self._to_device_time(name, samples)
        for s in samples:
            if rec is not None:
                rec.samples(t_ns, encode_sample(s))
            for est in self.core.push(s):
                self._publish(est)

    def _to_device_time(self, name: str, samples: list[Sample]) -> list[Sample]:
        """Bench time scale: host times to device times; rates the transports formed from
        host intervals (wheel ticks, KVH angle modes) back to device rates."""
        scale = self.opts.time_scale
        e = self._epoch
        if name == "wheels":
            return [replace(s, t=e + (s.t - e) * scale, left_rad_s=s.left_rad_s / scale,
                            right_rad_s=s.right_rad_s / scale)
                    for s in samples if isinstance(s, WheelSample)]
        if name == "yaw_gyro" and self.cfg.devices.yaw_gyro.mode != "R":
            return [replace(s, t=e + (s.t - e) * scale, rate_rad_s=s.rate_rad_s / scale)
                    for s in samples if isinstance(s, YawGyroSample)]
        return [replace(s, t=e + (s.t - e) * scale) for s in samples]

    def _publish(self, est: Estimate) -> None:
        payload = encode_pose(est, self._seq, self._utc_offset)
        self._seq += 1
        self.zenoh.publish_pose(payload)
        if self.cfg.zenoh.ros2_odometry_key:
            from daemon.ros2_cdr import odometry_cdr

            self.zenoh.publish_odometry(odometry_cdr(est, est.t + self._utc_offset))
        if self.recorder is not None:
            self.recorder.pose(time.monotonic_ns(), payload)

    def _judge(self, now: float) -> None:
        """State, READY=1 and the watchdog, from the fusion thread only."""
        prev = self.state
        if now - self._last_imu_wall > self.opts.lost_after_s:
            state = NavState.LOST if self.core.counters.imu else NavState.INITIALIZING
        else:
            state = self.core.state
        self.state = state
        if state is not prev:
            log.info("state %s -> %s%s", prev, state, self._reasons_text())
            if state is NavState.LOST and self.core.last_estimate is not None:
                # Tell pose subscribers that the last pose is no longer a solution.
                self._publish(replace(self.core.last_estimate, state=NavState.LOST))
        if not self._ready_sent and state in (NavState.NAVIGATING, NavState.DEGRADED):
            self._ready_sent = True
            self.notifier.ready(self.status_words())
        backlog = self._batches.qsize()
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
                payload = self._make_status()
                with self._lock:
                    self._status_json = payload
                self.zenoh.publish_status(payload)
                if self.recorder is not None:
                    self.recorder.status(time.monotonic_ns(), payload)
                self.notifier.status(self.status_words())
            except Exception:
                log.exception("status failed")

    # ---- status ----------------------------------------------------------------------------
    def _reasons_text(self) -> str:
        p = self.core.problems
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
            "degraded": self.core.problems if self.state is NavState.DEGRADED else {},
            "problems": dict(self.core.problems),
            "sensors": sensors,
            "fusion": {
                "imu": c.imu, "yaw_gyro": c.yaw_gyro, "wheels": c.wheels,
                "estimates": c.estimates, "published": c.published,
                "out_of_order": c.out_of_order, "set_pose": c.set_pose,
                "dropped_batches": self.dropped_batches,
                "queue": self._batches.qsize() + len(self._aiding),
                "error": self._fusion_error, "errors": self._fusion_errors,
                "std_horizontal_m": (math.hypot(est.std_north_m, est.std_east_m)
                                     if est is not None else None),
                "std_yaw_deg": math.degrees(est.std_yaw_rad) if est is not None else None,
            },
            "pipeline": _pipeline_counters(self.core.pipeline),
            "recording": {
                "enabled": rec is not None,
                "active": bool(rec is not None and rec.active),
                "error": rec.error if rec is not None else None,
                "file": str(rec.paths[-1]) if rec is not None and rec.paths else None,
                "messages": rec.stats.messages if rec is not None else 0,
                "dropped": rec.stats.dropped if rec is not None else 0,
            },
            "set_pose_rejected": self.zenoh.set_pose_rejected if self.zenoh else 0,
        }
        if self.opts.time_scale != 1.0:
            status["bench"] = {"time_scale": self.opts.time_scale, "epoch": self._epoch}
        return json.dumps(status, default=str).encode()
