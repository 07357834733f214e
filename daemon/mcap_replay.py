"""Replay an aided-ins MCAP recording through the pipeline, and check it against the poses the
daemon published.

The recording holds the samples in the order the fusion thread took them (``/samples/imu``,
``/samples/yaw_gyro``, ``/samples/wheels`` as JSON; one binary ``/samples`` channel in older
recordings), the
other inputs of that thread in place (``/clock``: the UTC offset, ``/set_pose``), the pipeline
configuration (metadata ``config``) and the published poses. Feeding the same inputs in the
same order to a :class:`daemon.navcore.NavCore` built from the same configuration gives the
same poses, byte for byte, UTC included. A pose the service published out of band (the
"imu late" and ``lost`` notices, which depend on the wall clock: the last pose again, with the
state it has now) only advances the sequence number.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from daemon.config import Config, config_from_dict
from daemon.exit_codes import EX_CANTCREAT, EX_DATAERR
from daemon.mcap_read import read_recording
from daemon.messages import parse_set_pose
from daemon.navcore import NavCore, make_core
from daemon.pose_json import PoseFrame, encode_pose
from daemon.sample_codec import SAMPLE_TOPICS, decode_sample, decode_sample_json
from daemon.timescale import TimeScale
from fusion.measurements import Estimate
from fusion.navstate import Prior, SavedState


class RecordingError(ValueError):
    """Not an aided-ins recording, or one without what replay needs."""


@dataclass(slots=True)
class ReplayResult:
    estimates: list[Estimate] = field(default_factory=list)
    poses: list[bytes] = field(default_factory=list)  # the JSON replay produced
    recorded: list[bytes] = field(default_factory=list)  # the JSON the daemon published
    samples: int = 0
    complete: bool = True  # every file ended with its footer
    same_code: bool = True  # the fusion sources are the ones that made the recording

    @property
    def identical(self) -> bool:
        return self.poses == self.recorded

    def first_difference(self) -> int | None:
        for i, (a, b) in enumerate(zip(self.poses, self.recorded, strict=False)):
            if a != b:
                return i
        if len(self.poses) != len(self.recorded):
            return min(len(self.poses), len(self.recorded))
        return None


def code_fingerprint() -> str:
    """SHA-1 of the fusion package's sources: a replay with other code need not match. (The
    build record is left out: compiled and interpreted runs give the same bits.)"""
    import hashlib

    import fusion

    h = hashlib.sha1()
    for path in sorted(Path(fusion.__file__).parent.glob("*.py")):
        if path.name == "_compiled_sources.py":
            continue
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def recording_files(paths: Sequence[Path]) -> list[Path]:
    """Files in recording order: a directory means every ``*.mcap`` in it, sorted by name."""
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out.extend(sorted(p.glob("*.mcap")))
        else:
            out.append(p)
    if not out:
        raise RecordingError("no .mcap files given")
    return out


def config_of(metadata: dict[str, str], source: str) -> Config:
    text = metadata.get("config")
    if text is None:
        raise RecordingError(f"{source}: no aided-ins configuration in the metadata")
    try:
        return config_from_dict(tomllib.loads(text), f"{source} (recorded configuration)",
                                drop_removed=True)
    except tomllib.TOMLDecodeError as exc:
        raise RecordingError(f"{source}: recorded configuration is not TOML: {exc}") from exc


def prior_of(metadata: dict[str, str], source: str) -> Prior | None:
    """The saved state the recorded run started from (metadata ``prior``; none recorded before
    the state store existed), so the replay starts the same way."""
    text = metadata.get("prior", "")
    if not text:
        return None
    try:
        state = SavedState.from_dict(json.loads(text))
        text = metadata.get("prior_elapsed_s", "None")
        elapsed = None if text == "None" else float(text)
        if elapsed is not None and not 0.0 <= elapsed < math.inf:
            raise ValueError(f"prior_elapsed_s {text}")
        return Prior(state, elapsed)
    except (json.JSONDecodeError, ValueError) as exc:
        raise RecordingError(f"{source}: recorded prior state is unreadable: {exc}") from exc


def replay_recording(paths: Iterable[Path]) -> ReplayResult:
    files = recording_files(list(paths))
    result = ReplayResult()
    core: NavCore | None = None
    prefix = ""
    seq = 0
    utc_offset = 0.0
    frame = PoseFrame()
    last_t: float | None = None  # the last recorded pose's time
    sample_topics = set(SAMPLE_TOPICS.values())
    for path in files:
        rec = read_recording(path)
        result.complete &= rec.complete
        if core is None:
            cfg = config_of(rec.metadata, str(path))
            recorded_code = rec.metadata.get("fusion_sha1")
            result.same_code = recorded_code is None or recorded_code == code_fingerprint()
            core = make_core(cfg, TimeScale(float(rec.metadata.get("time_scale", "1"))),
                             prior_of(rec.metadata, str(path)))
            prefix = cfg.zenoh.prefix.rstrip("/")
            p = cfg.initial_pose
            # The pose format the recording has (1: before the version key existed).
            frame = PoseFrame(p.latitude_deg, p.longitude_deg, p.height_m,
                              int(rec.metadata.get("pose_version", "1")))
        pose_topic = f"{prefix}/pose"
        for m in rec.messages:
            if m.topic in sample_topics or m.topic == "/samples":
                result.samples += 1
                sample = (decode_sample(m.data) if m.topic == "/samples"
                          else decode_sample_json(m.topic, m.data))
                for est in core.push(sample):
                    result.estimates.append(est)
                    result.poses.append(encode_pose(est, seq, utc_offset, frame,
                                                    core.start_words))
                    seq += 1
            elif m.topic == "/clock":
                utc_offset = float(json.loads(m.data)["utc_offset_s"])
            elif m.topic == "/set_pose":
                core.set_pose(parse_set_pose(m.data))
            elif m.topic == pose_topic:
                pose = json.loads(m.data)
                t_mono = pose.get("t_mono")
                if pose.get("state") == "lost" or (t_mono is not None and t_mono == last_t):
                    seq += 1  # an out-of-band notice: the last pose again, its state now
                else:
                    result.recorded.append(m.data)
                last_t = t_mono
    if not rec.complete and len(result.poses) > len(result.recorded):
        # A torn file: the last poses computed may not have reached the disk.
        del result.poses[len(result.recorded):]
        del result.estimates[len(result.recorded):]
    return result


def run_replay_command(inputs: Sequence[Path], out: Path, quiet: bool = False) -> int:
    """``aided-ins replay FILE.mcap... --out OUT``: poses.csv of the replayed poses, and whether
    they are identical to the published ones. Exit 0 identical, 65 bad or different data."""
    import sys

    import numpy as np

    from daemon.dataset_files import write_csv
    from fusion.dataset import POSES_COLUMNS
    from fusion.pose import estimate_row

    try:
        result = replay_recording(inputs)
    except (RecordingError, OSError, ValueError) as exc:
        print(f"aided-ins replay: {exc}", file=sys.stderr)
        return EX_DATAERR
    rows = np.asarray([estimate_row(e) for e in result.estimates],
                      dtype=np.float64).reshape(-1, len(POSES_COLUMNS))
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / "poses.csv", POSES_COLUMNS, rows)
    except OSError as exc:
        print(f"aided-ins replay: cannot write {out}: {exc}", file=sys.stderr)
        return EX_CANTCREAT
    torn = "" if result.complete else " (recording cut short: compared up to its end)"
    if result.identical:
        print(f"{out / 'poses.csv'}: {len(result.poses)} poses from {result.samples} samples, "
              f"identical to the {len(result.recorded)} published{torn}")
        return 0
    i = result.first_difference()
    code = "" if result.same_code else " (the fusion code differs from the recording's)"
    print(f"aided-ins replay: {len(result.poses)} replayed vs {len(result.recorded)} published "
          f"poses; first difference at pose {i}{torn}{code}", file=sys.stderr)
    return EX_DATAERR
