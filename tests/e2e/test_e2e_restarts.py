"""The daemon killed with SIGKILL (a crash, as ``Restart=on-failure`` would then restart it) and
started again over the bench, parked and at speed: separate processes, real pseudo-terminals,
the state file the first daemon left. Real time (speed 1): the restart's delays are the
truck's, not a scaled bench's."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from typing import Any

import pytest

from daemon.bench import Bench

from .conftest import ALIGN_S, daemon_log, wait_navigating

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

SPEED = 1.0


def _poses_after(bench: Bench, t_wall: float) -> list[dict[str, Any]]:
    with bench._lock:
        items = [r for r in bench.poses if r.t_recv >= t_wall]
    return [json.loads(r.payload) for r in items]


def _first_navigating_after(bench: Bench, t_wall: float, timeout_s: float
                            ) -> tuple[float, dict[str, Any]] | None:
    """(arrival wall time, pose) of the first navigating or degraded pose after ``t_wall``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with bench._lock:
            items = [r for r in bench.poses if r.t_recv >= t_wall]
        for r in items:
            p = json.loads(r.payload)
            if p["state"] in ("navigating", "degraded"):
                return r.t_recv, p
        time.sleep(0.02)
    return None


def _error_m(bench: Bench, pose: dict[str, Any]) -> float:
    truth = bench.truth_at(bench.sim_time(pose))
    return math.hypot(pose["ned_m"][0] - truth[1], pose["ned_m"][1] - truth[2])


def _restart(bench: Bench) -> tuple[float, float]:
    """SIGKILL the daemon and start it again; the simulator time of the kill and the wall time
    from which poses are the new process's (the old one's last ones in flight have landed)."""
    sim_kill = bench.sim_now()
    assert bench.kill_daemon() == -9
    time.sleep(0.3)
    t_new = time.monotonic()
    bench.start_daemon()
    return sim_kill, t_new


def test_a_restart_at_speed_continues_from_the_saved_state(make_bench: Callable[..., Bench]
                                                          ) -> None:
    # The client mode keeps the subscriber's router up while the daemon is down, so the first
    # pose of the new process is not lost to a reconnection.
    bench = make_bench(speed=SPEED, alignment_s=ALIGN_S, mcra=True, zenoh_mode="client")
    wait_navigating(bench, 60.0)
    bench.sleep_until(55.0)  # at 15 m/s on the straight road since 45 s
    before = bench.query_status()
    assert before is not None and before["state"] == "navigating", before
    assert before["saved_state"]["writes"] > 0 and before["saved_state"]["error"] is None
    sim_kill, t_kill = _restart(bench)

    hit = _first_navigating_after(bench, t_kill, 20.0)
    assert hit is not None, daemon_log(bench)
    t_first, first = hit
    err = _error_m(bench, first)
    delay_s = bench.sim_time(first) - sim_kill
    print(f"\nmoving restart: first pose {delay_s:.2f} s after the kill "
          f"({t_first - t_kill:.2f} s wall), {err:.2f} m from the truth; start: {first['start']}")
    assert delay_s <= 10.0
    assert err <= 1.0, (err, first)
    assert "restored" in first["start"] and "moving" in first["start"], first["start"]
    # The status says so too (the pipeline's part of it is taken five times a second).
    hit2 = bench.poll_status(lambda s: s["pipeline"]["start"]["way"] != "", 2.0)
    assert hit2 is not None, daemon_log(bench)
    status = hit2[1]
    assert "moving" in status["saved_state"]["at_start"], status["saved_state"]
    assert status["pipeline"]["start"]["way"] == "restored-moving", status["pipeline"]["start"]
    # And it goes on navigating: ten seconds later still within a metre, inside its sigma.
    bench.sleep_until(bench.sim_now() + 10.0)
    later = _poses_after(bench, time.monotonic() - 0.5)
    assert later and later[-1]["state"] in ("navigating", "degraded"), later[-1:]
    err = _error_m(bench, later[-1])
    sigma = math.hypot(*later[-1]["std"]["ned_m"][:2])
    assert err <= 1.0 and err <= 3.0 * sigma + 0.05, (err, sigma)
    assert bench.stop() == 0


def test_a_parked_restart_navigates_at_once_with_the_saved_heading(
        make_bench: Callable[..., Bench]) -> None:
    bench = make_bench(speed=SPEED, alignment_s=ALIGN_S, mcra=True, zenoh_mode="client")
    wait_navigating(bench, 40.0)
    time.sleep(2.0)  # a state saved at rest (once a second)
    last = _poses_after(bench, time.monotonic() - 0.5)[-1]
    assert bench.sim_now() < 20.0  # parked until 30 s
    _, t_kill = _restart(bench)
    bench.wait_daemon_up(30.0)
    t_up = time.monotonic()

    hit = _first_navigating_after(bench, t_kill, 10.0)
    assert hit is not None, daemon_log(bench)
    t_first, first = hit
    print(f"\nparked restart: navigating {t_first - t_up:.2f} s after the daemon was up "
          f"({t_first - t_kill:.2f} s after the kill); start: {first['start']}")
    assert t_first - t_up <= 2.0
    assert "restored" in first["start"] and "parked" in first["start"], first["start"]
    assert "heading from the saved state" in first["start"]
    assert abs((first["rpy_deg"][2] - last["rpy_deg"][2] + 180.0) % 360.0 - 180.0) < 0.05
    assert bench.sim_time(first) < 30.0  # still parked: no stationary alignment was needed
    assert _error_m(bench, first) < 0.2
    assert bench.stop() == 0
