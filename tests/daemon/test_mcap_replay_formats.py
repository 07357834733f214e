"""Replay of a recording in the format before the JSON sample channels and pose version 2 (one
binary ``/samples`` channel, poses without version, frames, origin): still identical."""

from __future__ import annotations

from pathlib import Path

from mcap.writer import CompressionType, Writer

from daemon.config import config_from_dict
from daemon.mcap_replay import replay_recording
from daemon.navcore import make_core
from daemon.pose_json import PoseFrame, encode_pose
from daemon.sample_codec import encode_sample
from daemon.schema import dumps_toml
from fusion.measurements import ImuSample, WheelSample, YawGyroSample

CONFIG = {"version": 1, "fusion": {"alignment_s": 2.0, "noise_reduction": "none"},
          "zenoh": {"pose_rate_hz": 50.0}}


def _samples() -> list[ImuSample | YawGyroSample | WheelSample]:
    out: list[ImuSample | YawGyroSample | WheelSample] = []
    for k in range(200 * 4):
        t = 100 + k / 200
        out.append(ImuSample(t, 0.01 * (k % 5), 0.0, -9.78, 1e-4 * (k % 3), 0.0, 0.0))
        if k % 2 == 0:
            out.append(YawGyroSample(t, 0.0, True))
            out.append(WheelSample(t, 0.0, 0.0, True))
    return out


def _old_recording(path: Path) -> int:
    cfg = config_from_dict(dict(CONFIG))
    core = make_core(cfg)
    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="aided-ins")
        w.add_metadata("aided-ins", {"config": dumps_toml(CONFIG), "format": "aided-ins 1"})
        samples = w.register_channel("/samples", "aided-ins.samples", 0)
        poses = w.register_channel("truck/nav/pose", "json", 0)
        n = 0
        for i, s in enumerate(_samples()):
            w.add_message(samples, log_time=i, publish_time=i, data=encode_sample(s))
            for est in core.push(s):
                w.add_message(poses, log_time=i, publish_time=i,
                              data=encode_pose(est, n, 0.0, PoseFrame(version=1)))
                n += 1
        w.finish()
    return n


def test_an_old_recording_replays_identically(tmp_path: Path) -> None:
    n = _old_recording(tmp_path / "old.mcap")
    assert n > 50
    result = replay_recording([tmp_path / "old.mcap"])
    assert result.samples == len(_samples())
    assert len(result.poses) == n and result.identical
    assert b'"version"' not in result.poses[0]  # replayed in the recording's own format
