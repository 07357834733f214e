"""The pose JSON (version 2) against its shipped JSON Schema; version 1 for old recordings."""

from __future__ import annotations

import json
import math

import pytest

from daemon.pose_json import PoseFrame, encode_pose, pose_schema, pose_schema_text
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
