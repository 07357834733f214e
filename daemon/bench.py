"""The hardware-in-loop bench: simulator -> three fake devices -> the daemon -> zenoh -> truth.

Every part runs as its own process, as on the truck: the fakes (``aided-ins fake``) on
pseudo-terminals fed by one simulator run, the daemon (``aided-ins run``) on their ports with a
generated configuration, and this process as a zenoh subscriber that collects the poses and
status and compares the poses with the simulator's truth (:mod:`fusion.metrics`).

Order: the daemon first; once it says it is up (its liveliness token) the fakes start, all
on one schedule that puts simulator time 0 at a shared host instant, the epoch (a fake that
gets going late starts where the schedule is, like a device that was already running). With
``daemon_delay_s`` the fakes start first and the daemon that much simulator time later, like
a daemon that comes up after the truck has been switched on; :meth:`Bench.kill_daemon` and
:meth:`Bench.start_daemon` kill it (SIGKILL, as a crash) and start it again mid-run, where it
finds the state it saved.

Accuracy: :func:`verdict` holds the results to a stated bound (:data:`BOUND`), the one the
demo and the end-to-end tests exit on.

Time: the fakes run ``speed`` times faster than real time; the daemon is told the same factor
(``aided-ins run --bench-time-scale``, :class:`daemon.timescale.TimeScale`), and its sample
times are host time times the factor, so a pose's ``t_mono - epoch × speed`` is simulator
time, whichever daemon process published it.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from fusion.dataset import DatasetMeta, FloatArray

log = logging.getLogger(__name__)

DEVICES = ("dmars", "kvh", "wheels")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def to_toml(tables: dict[str, Any]) -> str:
    """The generated configuration as TOML (the one writer, :func:`daemon.schema.dumps_toml`)."""
    from daemon.schema import dumps_toml

    return dumps_toml(tables)


@dataclass(slots=True)
class BenchOptions:
    scenario: str = "ntu-loop"
    seed: int = 1
    speed: float = 4.0
    duration_s: float | None = None  # simulator seconds to run; None: the whole scenario
    pose_rate_hz: float = 20.0
    mode: str = "extended"
    mcra: bool = True
    record: bool = True
    zenoh_mode: str = "peer"  # "client": the daemon connects to a router this bench starts
    prefix: str = "truck/nav"
    workdir: Path | None = None
    # Per fake: its `aided-ins fake` fault options, dashes as underscores (garbage_per_s, ...).
    fake_faults: dict[str, dict[str, float]] = field(default_factory=dict)
    loop: bool = False  # loop the fakes' streams (runs longer than the scenario)
    fake_tick_s: float = 0.02
    daemon_debug: bool = False  # -vv: debug log (thread ids, every state change)
    # More configuration, table by table (merged into the generated one), e.g.
    # {"foxglove": {"enabled": True, "port": 0}, "zenoh": {"ros2": {"enabled": True}}}.
    config_tables: dict[str, dict[str, Any]] = field(default_factory=dict)
    # Alignment the daemon is told to do (simulator s); None: the scenario's stationary span.
    alignment_s: float | None = None
    extra_env: dict[str, str] = field(default_factory=dict)  # e.g. NOTIFY_SOCKET
    # The daemon starts this many simulator seconds after the fakes (0: before them).
    daemon_delay_s: float = 0.0
    daemon_args: list[str] = field(default_factory=list)  # more `aided-ins run` options


@dataclass(slots=True)
class Received:
    t_recv: float  # host monotonic at arrival
    payload: bytes


class Bench:
    """Start with :meth:`start`, watch :attr:`poses` / :attr:`statuses`, end with :meth:`stop`."""

    def __init__(self, opts: BenchOptions) -> None:
        self.opts = opts
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if opts.workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="aided-ins-bench-")
            self.dir = Path(self._tmp.name)
        else:
            self.dir = Path(opts.workdir).resolve()  # the daemon runs with cwd here
            self.dir.mkdir(parents=True, exist_ok=True)
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router_endpoint = f"tcp/127.0.0.1:{free_port()}"
        # Where each fake puts its pty, and where the daemon is told to read it: the same,
        # unless a test puts something of its own between them (a proxy that damages a line).
        self.links = {d: str(self.dir / d) for d in DEVICES}
        self.daemon_links = dict(self.links)
        self.recordings = self.dir / "recordings"
        self.config_path = self.dir / "aided-ins.toml"
        self.data_path = self.dir / "sim.npz"
        self.fakes: dict[str, subprocess.Popen[bytes]] = {}
        self.daemon: subprocess.Popen[bytes] | None = None
        self.daemon_log = self.dir / "daemon.log"
        self.poses: list[Received] = []
        self.statuses: list[Received] = []
        self._lock = threading.Lock()
        self._router: Any = None
        self._session: Any = None
        self._subs: list[Any] = []
        self.epoch = math.nan
        self.truth: FloatArray = np.zeros((0, 10))
        self.meta = DatasetMeta()
        self.end_s = 0.0

    # ---- set-up ----------------------------------------------------------------------------
    def simulate(self) -> None:
        from fusion.sim import simulate

        run = simulate(self.opts.scenario, self.opts.seed)
        ds = run.dataset
        np.savez(self.data_path, imu=ds.imu, yaw=ds.yaw_gyro, ticks=run.wheel_ticks)
        assert ds.truth is not None
        self.truth = np.asarray(ds.truth)
        self.meta = ds.meta
        end = float(ds.imu[-1, 0])
        self.end_s = min(end, self.opts.duration_s) if self.opts.duration_s else end

    def config_dict(self) -> dict[str, Any]:
        m = self.meta
        o = self.opts
        zenoh: dict[str, Any] = {"mode": o.zenoh_mode, "prefix": o.prefix,
                                 "pose_rate_hz": o.pose_rate_hz}
        if o.zenoh_mode == "client":
            zenoh["connect"] = [self.router_endpoint]
        else:
            zenoh["listen"] = [self.endpoint]
        cfg: dict[str, Any] = {
            "version": 1,
            "devices": {
                "imu": {"port": self.daemon_links["dmars"]},
                "yaw_gyro": {"port": self.daemon_links["kvh"]},
                "wheels": {"interface": "slcan", "channel": self.daemon_links["wheels"]},
            },
            "vehicle": {f.name: getattr(m.vehicle, f.name) for f in fields(m.vehicle)},
            "sensors": {f.name: getattr(m.sensors, f.name) for f in fields(m.sensors)},
            "fusion": {"mode": o.mode,
                       "alignment_s": (o.alignment_s if o.alignment_s is not None
                                       else max(1.0, m.alignment_end_s - 1.0)),
                       "noise_reduction": "mcra" if o.mcra else "none"},
            "initial_pose": {"latitude_deg": m.origin.latitude_deg,
                             "longitude_deg": m.origin.longitude_deg,
                             "height_m": m.origin.height_m,
                             "heading_deg": float(m.initial_heading_deg)},
            "zenoh": zenoh,
            "recording": {"enabled": o.record, "directory": str(self.recordings)},
            "state": {"directory": str(self.dir / "state")},
        }
        for table, values in o.config_tables.items():
            cfg.setdefault(table, {}).update(values)
        return cfg

    def write_config(self) -> None:
        self.config_path.write_text(to_toml(self.config_dict()))

    def start(self, timeout_s: float = 60.0) -> None:
        """Simulate, start the daemon, subscribe, wait until the daemon is up, then start the
        fakes in step."""
        self.simulate()
        self.write_config()
        if self.opts.zenoh_mode == "client":
            from daemon.zenoh_io import open_session

            self._router = open_session("router", listen=[self.router_endpoint])
        try:
            self.subscribe()
            if self.opts.daemon_delay_s > 0.0:
                self.start_fakes()
                self.sleep_until(self.opts.daemon_delay_s)
                self.start_daemon()
                self.wait_daemon_up(timeout_s)
            else:
                self.start_daemon()
                self.wait_daemon_up(timeout_s)
                self.start_fakes()
        except BaseException:
            self.stop()
            raise

    def sim_now(self) -> float:
        """Simulator time now (the fakes' schedule; NaN before they start)."""
        return (time.monotonic() - self.epoch) * self.opts.speed

    def sleep_until(self, t_sim: float) -> None:
        """Until the fakes' schedule reaches simulator time ``t_sim``."""
        delay = self.epoch + t_sim / self.opts.speed - time.monotonic()
        if delay > 0.0:
            time.sleep(delay)

    def kill_daemon(self, sig: int = signal.SIGKILL) -> int | None:
        """Kill the daemon (a crash: SIGKILL leaves it no time to save or clean up); its exit
        status, the negative signal number."""
        d = self.daemon
        if d is None:
            return None
        if d.poll() is None:
            d.send_signal(sig)
        return d.wait(15)

    def wait_daemon_up(self, timeout_s: float = 60.0) -> None:
        """Until the daemon's liveliness token is there (RuntimeError if it never comes)."""
        if not self.wait_for(self.daemon_alive, timeout_s):
            raise RuntimeError(f"daemon did not come up; see {self.daemon_log}\n"
                               + self.daemon_log.read_text()[-2000:])

    def start_fakes(self, lead_s: float = 0.5) -> None:
        """The three fakes on one schedule whose simulator time 0 is ``lead_s`` from now (the
        epoch; a fake slower to start than that starts where the schedule has got to)."""
        self.epoch = time.monotonic() + lead_s
        for name in DEVICES:
            self.start_fake(name)

    def _python(self) -> list[str]:
        return [sys.executable]

    def start_daemon(self) -> None:
        env = {**os.environ, **self.opts.extra_env}
        logf = self.daemon_log.open("ab")
        self.daemon = subprocess.Popen(
            [*self._python(), "-m", "daemon", *(["-vv"] if self.opts.daemon_debug else []),
             "run", "--config", str(self.config_path),
             "--bench-time-scale", repr(self.opts.speed), *self.opts.daemon_args],
            stdout=logf, stderr=subprocess.STDOUT, env=env, cwd=str(self.dir))
        logf.close()

    def start_fake(self, name: str) -> None:
        faults = self.opts.fake_faults.get(name, {})
        cmd = [*self._python(), "-m", "daemon", "fake", name, "--data", str(self.data_path),
               "--link", self.links[name], "--speed", repr(self.opts.speed),
               "--start-at", repr(self.epoch), "--seed", str(self.opts.seed),
               "--tick", repr(self.opts.fake_tick_s)]
        if not self.opts.loop:
            cmd += ["--no-loop", "--stay"]  # a device that stops sending, still plugged in
        for key, value in faults.items():
            cmd += [f"--{key.replace('_', '-')}", repr(value)]
        logf = (self.dir / f"fake-{name}.log").open("ab")
        self.fakes[name] = subprocess.Popen(cmd, stdout=logf, stderr=subprocess.STDOUT)
        logf.close()

    def kill_fake(self, name: str) -> None:
        p = self.fakes.pop(name, None)
        if p is not None:
            p.kill()
            p.wait(5)

    def pause_fake(self, name: str, paused: bool = True) -> None:
        """SIGSTOP/SIGCONT: the device stays attached and goes silent."""
        p = self.fakes[name]
        p.send_signal(signal.SIGSTOP if paused else signal.SIGCONT)

    def subscribe(self) -> None:
        from daemon.zenoh_io import open_session

        connect = self.router_endpoint if self.opts.zenoh_mode == "client" else self.endpoint
        # A peer keeps retrying an endpoint that is not up yet; a client would give up.
        self._session = open_session("peer", connect=[connect])
        prefix = self.opts.prefix

        def on_pose(sample: Any) -> None:
            r = Received(time.monotonic(), sample.payload.to_bytes())
            with self._lock:
                self.poses.append(r)

        def on_status(sample: Any) -> None:
            r = Received(time.monotonic(), sample.payload.to_bytes())
            with self._lock:
                self.statuses.append(r)

        self._subs = [self._session.declare_subscriber(f"{prefix}/pose", on_pose),
                      self._session.declare_subscriber(f"{prefix}/status", on_status)]

    # ---- observation -----------------------------------------------------------------------
    def put(self, key: str, payload: bytes) -> None:
        """Publish on the bench's zenoh session (e.g. a set_pose request)."""
        self._session.put(key, payload)

    def collect(self, key: str) -> list[bytes]:
        """Start collecting the payloads published on ``key``; the list fills as they come."""
        got: list[bytes] = []
        self._subs.append(self._session.declare_subscriber(
            key, lambda sample: got.append(sample.payload.to_bytes())))
        return got

    def daemon_alive(self) -> bool:
        if self._session is None:
            return False
        replies = self._session.liveliness().get(f"{self.opts.prefix}/alive", timeout=1.0)
        return any(r.ok is not None for r in replies)

    def query_status(self) -> dict[str, Any] | None:
        from daemon.zenoh_io import status_from_reply

        return status_from_reply(self._session.get(f"{self.opts.prefix}/status", timeout=2.0))

    def poll_status(self, cond: Any, timeout_s: float, period_s: float = 0.05
                    ) -> tuple[float, dict[str, Any]] | None:
        """Query the status until ``cond(status)``; (host time, status) or None on time-out."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            status = self.query_status()
            if status is not None and cond(status):
                return time.monotonic(), status
            time.sleep(period_s)
        return None

    def latest_status(self) -> dict[str, Any] | None:
        with self._lock:
            last = self.statuses[-1] if self.statuses else None
        return json.loads(last.payload) if last is not None else None

    def pose_objects(self) -> list[dict[str, Any]]:
        with self._lock:
            items = list(self.poses)
        return [json.loads(r.payload) for r in items]

    def sim_time(self, pose: dict[str, Any]) -> float:
        return float(pose["t_mono"]) - self.epoch * self.opts.speed

    def wait_for(self, cond: Any, timeout_s: float, poll_s: float = 0.1) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if cond():
                return True
            if self.daemon is not None and self.daemon.poll() is not None:
                return False
            time.sleep(poll_s)
        return False

    def wait_state(self, states: set[str], timeout_s: float) -> dict[str, Any] | None:
        """The first status (published after now) in one of ``states``."""
        start = time.monotonic()
        found: list[dict[str, Any]] = []

        def check() -> bool:
            with self._lock:
                recent = [r for r in self.statuses if r.t_recv >= start]
            for r in recent:
                s = json.loads(r.payload)
                if s["state"] in states:
                    found.append(s)
                    return True
            return False

        return found[0] if self.wait_for(check, timeout_s) else None

    # ---- results ---------------------------------------------------------------------------
    def pose_rows(self) -> FloatArray:
        """(n, 19) POSES_COLUMNS rows in simulator time (navigating and degraded poses)."""
        rows = []
        for p in self.pose_objects():
            if p["state"] not in ("navigating", "degraded"):
                continue
            s = p["std"]
            rows.append([self.sim_time(p), *p["ned_m"], *p["vel_ned_mps"], *p["rpy_deg"],
                         *s["ned_m"], *s["vel_ned_mps"], *s["rpy_deg"]])
        return np.asarray(rows, dtype=np.float64).reshape(-1, 19)

    def metrics(self) -> Any:
        from fusion.metrics import compute_metrics

        rows = self.pose_rows()
        if rows.shape[0] < 2:
            raise RuntimeError("fewer than two navigating poses arrived")
        return compute_metrics(rows[np.argsort(rows[:, 0], kind="stable")], self.truth)

    def truth_at(self, t_sim: float) -> FloatArray:
        tr = self.truth
        return np.array([np.interp(t_sim, tr[:, 0], tr[:, j]) for j in range(tr.shape[1])])

    def stop(self) -> int | None:
        """SIGTERM the daemon (its exit status is returned), stop the fakes, close zenoh."""
        rc = None
        if self.daemon is not None and self.daemon.poll() is None:
            self.daemon.send_signal(signal.SIGTERM)
            try:
                rc = self.daemon.wait(15)
            except subprocess.TimeoutExpired:
                self.daemon.kill()
                rc = self.daemon.wait(5)
        elif self.daemon is not None:
            rc = self.daemon.returncode
        for name in list(self.fakes):
            p = self.fakes.pop(name)
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.terminate()
                try:
                    p.wait(5)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
        for s in self._subs:
            try:
                s.undeclare()
            except Exception as exc:
                log.debug("undeclare: %s", exc)
        self._subs = []
        if self._session is not None:
            self._session.close()
            self._session = None
        if self._router is not None:
            self._router.close()
            self._router = None
        return rc

    def cleanup(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None


@dataclass(frozen=True, slots=True)
class AccuracyBound:
    """What a bench run must reach to pass (the demo's exit status, the e2e tests)."""

    # Final and RMS horizontal error: at most this share of the distance travelled, plus a
    # floor for short runs (the paper's extended results are well under 0.1 %).
    percent_of_distance: float = 0.5
    floor_m: float = 1.0
    # The published sigma is a promise: the worst component's error inside 3 sigma this share
    # of the time, from the first navigating pose.
    inside_3sigma: tuple[tuple[str, float], ...] = (("extended", 0.99), ("paper", 0.95))

    def limit_m(self, distance_m: float) -> float:
        return self.floor_m + self.percent_of_distance / 100.0 * distance_m

    def consistency_needed(self, mode: str) -> float:
        return dict(self.inside_3sigma)[mode]

    def describe(self, mode: str) -> str:
        return (f"final and RMS horizontal error <= {self.floor_m:g} m + "
                f"{self.percent_of_distance:g} % of the distance; errors inside 3 sigma >= "
                f"{100 * self.consistency_needed(mode):g} % of the time ({mode} mode)")


BOUND = AccuracyBound()


def verdict(bench: Bench, values: dict[str, float], bound: AccuracyBound = BOUND
            ) -> tuple[float, list[str]]:
    """The share of time inside 3 sigma (worst component) and what fails ``bound``
    (empty: the run passes)."""
    from fusion.metrics import consistency

    rows = bench.pose_rows()
    rows = rows[np.argsort(rows[:, 0], kind="stable")]
    inside = min(consistency(rows, bench.truth).values())
    limit = bound.limit_m(values["distance_m"])
    failures = [f"{label} {values[key]:.2f} m > {limit:.2f} m"
                for key, label in (("final_horizontal_m", "final horizontal error"),
                                   ("rms_horizontal_m", "RMS horizontal error"))
                if not values[key] <= limit]
    needed = bound.consistency_needed(bench.opts.mode)
    if not inside >= needed:
        failures.append(f"errors inside 3 sigma {100 * inside:.1f} % of the time < "
                        f"{100 * needed:g} %")
    return inside, failures


def write_results(bench: Bench, out: Path) -> dict[str, float]:
    """poses.csv, truth.csv, metrics.json and the figures in ``out``; returns the metrics."""
    from daemon.dataset_files import write_csv
    from fusion.dataset import POSES_COLUMNS, TRUTH_COLUMNS

    out.mkdir(parents=True, exist_ok=True)
    rows = bench.pose_rows()
    write_csv(out / "poses.csv", POSES_COLUMNS, rows)
    write_csv(out / "truth.csv", TRUTH_COLUMNS, bench.truth)
    values = bench.metrics().as_dict()
    (out / "metrics.json").write_text(json.dumps(
        {"metrics": values, "options": {k: (str(v) if isinstance(v, Path) else v)
                                        for k, v in asdict(bench.opts).items()}}, indent=2))
    write_figures(bench, rows, out)
    return values


def write_figures(bench: Bench, rows: FloatArray, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fusion.metrics import interpolate_to, wrap_deg

    tr = bench.truth
    paths = []
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.plot(tr[:, 2], tr[:, 1], "k-", lw=1, label="truth")
    ax.plot(rows[:, 2], rows[:, 1], "r-", lw=1, label="published pose (zenoh)")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    ax.set_title(f"aided-ins bench: {bench.opts.scenario}, seed {bench.opts.seed}, "
                 f"x{bench.opts.speed:g}")
    paths.append(out / "trajectory.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    plt.close(fig)

    inside = (tr[:, 0] >= rows[0, 0]) & (tr[:, 0] <= rows[-1, 0])
    ref = tr[inside]
    est = interpolate_to(ref[:, 0], rows[np.argsort(rows[:, 0], kind="stable")])
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(ref[:, 0], np.hypot(est[:, 1] - ref[:, 1], est[:, 2] - ref[:, 2]), "b-")
    axes[0].set_ylabel("horizontal error (m)")
    axes[1].plot(ref[:, 0], est[:, 3] - ref[:, 3], "g-")
    axes[1].set_ylabel("down error (m)")
    axes[2].plot(ref[:, 0], wrap_deg(est[:, 9] - ref[:, 9]), "m-")
    axes[2].set_ylabel("heading error (deg)")
    axes[2].set_xlabel("simulator time (s)")
    for a in axes:
        a.grid(True, alpha=0.3)
    paths.append(out / "errors.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    plt.close(fig)
    return paths
