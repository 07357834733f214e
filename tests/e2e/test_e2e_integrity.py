"""Three faults on the bench, from outside the daemon's code path: the IMU fake is killed for
3 s while the truck drives; the wheel adapter's port overruns (a pty of this test's between the
fake and the daemon holds 40 frames and loses 311 after them, 19 whole wraps of the node's
4-bit counter and 7, as the seed-2 truck is about to brake); one KVH line is damaged on its way
to the daemon (another such pty changes one character: a reading 50 °/s off that keeps the
documented line shape, so the codec passes it and the pipeline must catch it). The loop must
still end within 2 m of the truth, with the error inside the published 3 sigma."""

from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from pathlib import Path

import pytest
import serial

from daemon.bench import BOUND, Bench, BenchOptions, verdict
from daemon.mcap_replay import replay_recording

from .conftest import daemon_log

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(400)]

SPEED = 3.0


class PtyProxy:
    """Passes a fake's bytes on to a pty of its own (the daemon's port) and the daemon's
    commands back, a line (ending in ``eol``) at a time through ``_pass``."""

    eol = b"\n"

    def __init__(self, bench: Bench, source: str, link: str, at_s: float) -> None:
        self.bench, self.source, self.at_s = bench, source, at_s
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.symlink(os.ttyname(self.slave), link)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _pass(self, lines: list[bytes]) -> list[bytes]:
        raise NotImplementedError

    def _run(self) -> None:
        while not os.path.exists(self.source) and not self.stop.is_set():
            time.sleep(0.01)
        port = serial.Serial(self.source, 38400, timeout=0.02)
        os.set_blocking(self.master, False)
        buf = b""
        while not self.stop.is_set():
            try:
                commands = os.read(self.master, 256)
                port.write(commands)
            except BlockingIOError:
                pass
            try:
                buf += port.read(4096)
            except serial.SerialException:  # the fake has gone (the end of the run)
                break
            *lines, buf = buf.split(self.eol)
            out = self._pass([line + self.eol for line in lines])
            if out:
                self._write_all(b"".join(out))
        port.close()

    def _write_all(self, data: bytes) -> None:
        # The master is non-blocking (for the reads above): when the daemon stalls (a loaded
        # host) the pty's buffer fills and a write takes part of the bytes or none. Wait for
        # room, so every line this proxy passes on (a damaged one above all) reaches the
        # daemon whole; meanwhile the fake's own link fills and drops, as a real line would.
        while data and not self.stop.is_set():
            try:
                data = data[os.write(self.master, data):]
            except BlockingIOError:
                select.select([], [self.master], [], 0.05)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        os.close(self.master)
        os.close(self.slave)


class LineDamager(PtyProxy):
    """Damages the first non-negative KVH rate line after simulator time ``at_s``: the tens
    digit of its value becomes 5."""

    damaged: tuple[bytes, bytes] | None = None

    def _pass(self, lines: list[bytes]) -> list[bytes]:
        out = []
        for line in lines:
            dot = line.find(b".")
            if (self.damaged is None and self.bench.sim_now() >= self.at_s and dot >= 2
                    and len(line) == 21 and line[dot - 2:dot - 1] == b" " and b"-" not in line):
                bad = line[:dot - 2] + b"5" + line[dot - 1:]
                self.damaged = (line, bad)
                line = bad
            out.append(line)
        return out


class FrameDropper(PtyProxy):
    """The wheel adapter's port overruns while the host stalls: after simulator time ``at_s``
    the next ``held`` slcan frames wait here, the ``lost`` after them never arrive, then the
    held ones come at once. 311 = 19 wraps of the node's 4-bit counter and 7: the counter
    steps by 8, and the daemon sees 7 frames lost, not 311."""

    eol = b"\r"

    def __init__(self, bench: Bench, source: str, link: str, at_s: float, held: int = 40,
                 lost: int = 311) -> None:
        self.held, self.lost = held, lost
        self._held: list[bytes] = []
        self.dropped = 0
        super().__init__(bench, source, link, at_s)

    def _pass(self, lines: list[bytes]) -> list[bytes]:
        out = []
        for line in lines:
            frame = line[:1] in (b"t", b"T")
            if frame and self.dropped < self.lost and self.bench.sim_now() >= self.at_s:
                if len(self._held) < self.held:
                    self._held.append(line)
                    continue
                self.dropped += 1
                if self.dropped == self.lost:
                    out.extend(self._held)
                continue
            out.append(line)
        return out


def test_imu_killed_wheel_frames_lost_and_one_kvh_line_damaged(tmp_path: Path) -> None:
    bench = Bench(BenchOptions(scenario="ntu-loop", seed=2, speed=SPEED, mcra=True,
                               workdir=tmp_path / "bench"))
    proxy_link = str(bench.dir / "kvh-daemon")
    raw = bench.links["kvh"]
    bench.daemon_links["kvh"] = proxy_link
    damager = LineDamager(bench, raw, proxy_link, at_s=140.0)
    wheels_link = str(bench.dir / "wheels-daemon")
    # 135 s: the frames lost until 138.5 s, the truck braking from 138.5 s to 141.5 s (seed 2)
    dropper = FrameDropper(bench, bench.links["wheels"], wheels_link, at_s=135.0)
    bench.daemon_links["wheels"] = wheels_link
    try:
        bench.start()
        bench.sleep_until(110.0)  # driving the loop since 60 s
        assert bench.query_status() is not None, daemon_log(bench)
        bench.kill_fake("dmars")
        t_kill = bench.sim_now()
        bench.sleep_until(t_kill + 3.0)
        bench.start_fake("dmars")
        bench.sleep_until(bench.end_s + 1.0)
        status = bench.query_status()
        assert status is not None, daemon_log(bench)
        rc = bench.stop()
    finally:
        damager.close()
        dropper.close()
        bench.stop()
    assert rc == 0, daemon_log(bench)
    assert damager.damaged is not None, "no line was damaged"
    assert dropper.dropped == dropper.lost, f"{dropper.dropped} wheel frames dropped"
    good, bad = damager.damaged
    print(f"\nKVH line {good!r} -> {bad!r}")
    values = bench.metrics().as_dict()
    inside, failures = verdict(bench, values)
    pipeline = status["pipeline"]
    counters = pipeline["counters"]
    outage = [line for line in daemon_log(bench).splitlines() if "IMU outage" in line]
    print(f"final horizontal error {values['final_horizontal_m']:.2f} m over "
          f"{values['distance_m']:.0f} m, inside 3 sigma {100 * inside:.2f} % of the time; "
          f"resets {counters['resets']}, KVH samples implausible {counters['yaw_implausible']}; "
          f"{outage[-1:] or 'no outage line'}; "
          f"heading source {pipeline['sources'].get('heading')}")
    assert counters["imu_gaps"] >= 1  # the outage reached the pipeline
    assert counters["yaw_implausible"] >= 1  # and the damaged line, which it did not fuse
    assert values["final_horizontal_m"] <= 2.0, values
    assert inside >= BOUND.consistency_needed("extended"), failures
    assert not failures, failures
    assert math.isfinite(values["rms_horizontal_m"])
    # The recording replays to the very poses published, the wall clock's "imu late" and
    # "lost" notices (the last pose again, in its new state) told apart from the poses.
    replayed = replay_recording([bench.dir / "recordings"])
    assert replayed.identical, f"replay differs at pose {replayed.first_difference()}"
