"""The saved navigation state: written atomically, read back only when it is fresh, in the same
mode and sound; anything else is ignored with its reason (never fatal, never half-trusted)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from daemon.state_store import FILE_NAME, StateStore
from fusion.navstate import SavedState


def _state(**kw: object) -> SavedState:
    n = 18
    cov = [[(0.01 if i == j else 0.0) for j in range(n)] for i in range(n)]
    base = SavedState(
        t=1000.0, utc=1.8e9, mode="extended", at_rest=True, latitude_rad=math.radians(1.35),
        longitude_rad=math.radians(103.7), height_m=12.0, quaternion=(1.0, 0.0, 0.0, 0.0),
        velocity_ned_mps=(0.0, 0.0, 0.0), gyro_bias_rad_s=(1e-6, -2e-6, 3e-6),
        accel_bias_mps2=(1e-3, 0.0, -1e-3), kvh_bias_rad_s=2e-6, odometer_scale=0.004,
        yaw_rate_rad_s=0.0, covariance=cov, left_ticks=10, right_ticks=20, tick_modulus=65536)
    return replace(base, **kw)  # type: ignore[arg-type]


def _store(tmp_path: Path, **kw: float) -> StateStore:
    return StateStore(tmp_path / "state", kw.get("moving", 30.0), kw.get("parked", 86400.0))


def test_round_trip_is_atomic_and_exact(tmp_path: Path) -> None:
    store = _store(tmp_path)
    assert store.write(_state())
    assert store.write(_state(t=1001.0))
    assert sorted(p.name for p in (tmp_path / "state").iterdir()) == [FILE_NAME]  # no .tmp left
    prior = _store(tmp_path).read("extended", now_t=1003.0, now_utc=1.8e9 + 3)
    assert prior is not None
    assert prior.state == _state(t=1001.0)
    assert prior.elapsed_s == pytest.approx(2.0)


@pytest.mark.parametrize("state, now_t, why", [
    (_state(at_rest=False, velocity_ned_mps=(10.0, 0.0, 0.0)), 1031.0, "old while moving"),
    (_state(), 1000.0 + 86401.0, "old while parked"),
    (_state(), 990.0, "in the future"),
    (_state(mode="paper", covariance=[[0.01 * (i == j) for j in range(9)] for i in range(9)]),
     1001.0, "saved in paper mode"),
])
def test_stale_or_foreign_states_are_ignored(tmp_path: Path, state: SavedState, now_t: float,
                                             why: str) -> None:
    _store(tmp_path).write(state)
    reader = _store(tmp_path)
    assert reader.read("extended", now_t=now_t, now_utc=1.8e9) is None
    assert why in reader.read_result


def test_a_moving_state_fresh_enough_is_a_prior(tmp_path: Path) -> None:
    _store(tmp_path).write(_state(at_rest=False, velocity_ned_mps=(10.0, 0.0, 0.0)))
    reader = _store(tmp_path)
    prior = reader.read("extended", now_t=1020.0, now_utc=1.8e9)
    assert prior is not None and prior.elapsed_s == pytest.approx(20.0)
    assert "saved moving" in reader.read_result


def test_another_boot_keeps_only_a_parked_state_by_the_wall_clock(tmp_path: Path) -> None:
    store = _store(tmp_path)
    store.write(_state())
    store.write(_state(at_rest=False, velocity_ned_mps=(10.0, 0.0, 0.0)))
    path = tmp_path / "state" / FILE_NAME
    obj = json.loads(path.read_text())
    obj["boot_id"] = "another boot"
    path.write_text(json.dumps(obj))
    reader = _store(tmp_path)
    assert reader.read("extended", now_t=5.0, now_utc=1.8e9 + 10) is None
    assert "moving on another boot" in reader.read_result
    obj["state"]["at_rest"] = True
    obj["state"]["velocity_ned_mps"] = [0.0, 0.0, 0.0]
    path.write_text(json.dumps(obj))
    prior = reader.read("extended", now_t=5.0, now_utc=1.8e9 + 10)
    assert prior is not None and prior.elapsed_s is None  # the time parked: not on this clock
    assert reader.read("extended", now_t=5.0, now_utc=1.8e9 + 90000) is None


@pytest.mark.parametrize("content, why", [
    (b"", "not JSON"),
    (b'{"boot_id": "x", "state": {"kind": "aided-ins navigation state"', "not JSON"),
    (b"\xff\xfe", "not JSON"),
    (b'{"hello": 1}', "not an aided-ins state file"),
    (b'{"boot_id": "x", "state": {"kind": "something else"}}', "not an aided-ins"),
    (b"x" * (1 << 21), "larger than"),
])
def test_damaged_files_are_ignored_with_the_reason(tmp_path: Path, content: bytes, why: str
                                                   ) -> None:
    (tmp_path / "state").mkdir()
    (tmp_path / "state" / FILE_NAME).write_bytes(content)
    reader = _store(tmp_path)
    assert reader.read("extended", now_t=1001.0, now_utc=1.8e9) is None
    assert why in reader.read_result


@pytest.mark.parametrize("key, value, why", [
    ("quaternion", [1.0, 1.0, 0.0, 0.0], "unit quaternion"),
    ("latitude_rad", float("nan"), "finite"),
    ("covariance", [[0.0] * 18] * 17, "18 x 18"),
    ("left_ticks", 70000, "modulus"),
    ("velocity_ned_mps", [200.0, 0.0, 0.0], "velocity"),
    ("odometer_scale", 3.0, "per cent"),
    ("unseen_heading_var_rad2", -0.1, "negative"),
])
def test_a_state_failing_its_own_checks_is_ignored(tmp_path: Path, key: str, value: object,
                                                   why: str) -> None:
    store = _store(tmp_path)
    store.write(_state())
    path = tmp_path / "state" / FILE_NAME
    obj = json.loads(path.read_text())
    obj["state"][key] = value
    path.write_text(json.dumps(obj))
    reader = _store(tmp_path)
    assert reader.read("extended", now_t=1001.0, now_utc=1.8e9) is None
    assert why in reader.read_result


def test_an_unwritable_directory_is_an_error_in_the_status_not_a_crash(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    store = StateStore(blocker / "state", 30.0, 86400.0)
    assert not store.write(_state())
    assert store.error is not None and "cannot save" in store.error
    assert store.writes == 0


def test_a_state_written_before_the_unseen_heading_reads_as_none_unseen(tmp_path: Path) -> None:
    store = _store(tmp_path)
    store.write(_state(unseen_heading_var_rad2=0.04))
    path = tmp_path / "state" / FILE_NAME
    obj = json.loads(path.read_text())
    assert obj["state"]["unseen_heading_var_rad2"] == 0.04
    del obj["state"]["unseen_heading_var_rad2"]
    path.write_text(json.dumps(obj))
    prior = _store(tmp_path).read("extended", now_t=1001.0, now_utc=1.8e9)
    assert prior is not None and prior.state.unseen_heading_var_rad2 == 0.0
