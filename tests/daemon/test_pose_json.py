"""The pose JSON (version 2) against its shipped JSON Schema; version 1 for old recordings."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from daemon.pose_json import PoseFrame, encode_pose, pose_dict, pose_schema, pose_schema_text
from fusion.measurements import Estimate, NavState

jsonschema = pytest.importorskip("jsonschema", reason="validates against the schema")


def _estimate() -> Estimate:
    return Estimate(t=12.5, north_m=10.25, east_m=-3.5, down_m=0.75,
                    latitude_rad=math.radians(1.3484), longitude_rad=math.radians(103.683),
                    height_m=-20.75, vn=1.5, ve=-0.25, vd=0.01, qw=1.0, qx=0.0, qy=0.0, qz=0.0,
                    roll_rad=0.0, pitch_rad=0.0, yaw_rad=-0.5, std_north_m=0.3, std_east_m=0.4,
                    std_down_m=0.5, std_vn=0.01, std_ve=0.02, std_vd=0.03, std_roll_rad=1e-3,
                    std_pitch_rad=2e-3, std_yaw_rad=3e-3, state=NavState.DEGRADED)


def test_pose_validates_against_the_shipped_schema() -> None:
    schema = pose_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    frame = PoseFrame(1.3483, 103.6831, -20.0)
    obj = json.loads(encode_pose(_estimate(), 7, 1.8e9, frame, "in motion at 15.0 m/s, "
                                 "heading from the saved state"))
    jsonschema.validate(obj, schema, cls=jsonschema.Draft202012Validator)
    assert obj["version"] == 3 and next(iter(obj)) == "version"
    assert obj["start"].startswith("in motion")
    assert obj["frames"] == {"nav": "NED", "body": "FRD"}
    assert obj["origin"] == {"lat_deg": 1.3483, "lon_deg": 103.6831, "height_m": -20.0}
    # Every property says what it is; the height says which reference it is above.
    for name, prop in schema["properties"].items():
        assert prop.get("description"), name
    assert "ellipsoid" in schema["properties"]["height_m"]["description"]
    # The schema catches what it should: a pose without the origin is not version 3.
    del obj["origin"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(obj, schema, cls=jsonschema.Draft202012Validator)


def test_older_versions_are_the_newest_without_its_new_keys() -> None:
    est = _estimate()
    v1 = json.loads(encode_pose(est, 3, 0.0, PoseFrame(version=1), "stationary"))
    v2 = json.loads(encode_pose(est, 3, 0.0, PoseFrame(version=2), "stationary"))
    v3 = json.loads(encode_pose(est, 3, 0.0, PoseFrame(), "stationary"))
    assert "version" not in v1 and "frames" not in v1 and "origin" not in v1
    assert {k: v for k, v in v2.items() if k not in ("version", "frames", "origin")} == v1
    assert v2["version"] == 2 and "start" not in v2
    assert {k: v for k, v in v3.items() if k != "start"} == {**v2, "version": 3}


def test_schema_is_package_data() -> None:
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    data = tomllib.loads((root / "pyproject.toml").read_text())
    assert "data/*.json" in data["tool"]["setuptools"]["package-data"]["daemon"]
    assert json.loads(pose_schema_text())["title"] == "aided_ins.Pose"


_FLOAT_FIELDS = [f.name for f in dataclasses.fields(Estimate) if f.name != "state"]
# Times about the present (datetime's range), anything else anywhere, non-finite included.
_estimates = st.builds(
    lambda t, values, state: Estimate(t=t, state=state,
                                      **dict(zip(_FLOAT_FIELDS[1:], values, strict=True))),
    st.floats(-1e9, 1e9),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=len(_FLOAT_FIELDS) - 1,
             max_size=len(_FLOAT_FIELDS) - 1),
    st.sampled_from(list(NavState)))


@settings(max_examples=300, deadline=None)
@given(_estimates, st.integers(0, 2**40), st.floats(0.0, 2e9), st.text(),
       st.builds(PoseFrame, st.floats(-90, 90), st.floats(-180, 180), st.floats(-1e3, 1e4)))
def test_encoded_pose_is_what_json_dumps_writes(est: Estimate, seq: int, utc_offset_s: float,
                                                start: str, frame: PoseFrame) -> None:
    # encode_pose writes the text itself (speed); json.dumps of the pose object is the oracle.
    oracle = json.dumps(pose_dict(est, seq, utc_offset_s, frame, start), separators=(",", ":"),
                        allow_nan=True).encode()
    assert encode_pose(est, seq, utc_offset_s, frame, start) == oracle
