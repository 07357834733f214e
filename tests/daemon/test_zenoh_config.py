"""The [zenoh] table as zenoh configuration entries: scouting interface, TLS, access rules."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import zenoh

from daemon.config import ZenohAccess, config_from_dict
from daemon.zenoh_config import access_control, scouting_unavailable, session_settings
from daemon.zenoh_io import make_config


def _z(**zenoh_table: object):  # type: ignore[no-untyped-def]
    return config_from_dict({"version": 1, "zenoh": zenoh_table}).zenoh


def test_multicast_scouting_is_bound_to_the_listen_address() -> None:
    z = _z(listen=["tcp/192.168.10.2:7447"], multicast_scouting=True)
    assert session_settings(z)["scouting/multicast/interface"] == "192.168.10.2"
    z = _z(listen=["tcp/0.0.0.0:7447"], multicast_scouting=True, multicast_interface="eth1")
    assert session_settings(z)["scouting/multicast/interface"] == "eth1"
    assert "scouting/multicast/interface" not in session_settings(_z())  # scouting off


def test_scouting_on_an_interface_this_host_lacks_is_unavailable(tmp_path: Path) -> None:
    # Valid configuration, so check-config passes it; zenoh would scout on nothing without a
    # word, so run refuses it with 69 (unavailable), naming the key.
    assert scouting_unavailable(_z(listen=["tcp/127.0.0.1:7447"], multicast_scouting=True)) is None
    assert scouting_unavailable(_z(listen=["tcp/127.0.0.1:7447"], multicast_scouting=True,
                                   multicast_interface="lo")) is None
    assert scouting_unavailable(_z(listen=["tcp/192.0.2.7:7447"])) is None  # scouting off
    missing = scouting_unavailable(_z(listen=["tcp/127.0.0.1:7447"], multicast_scouting=True,
                                      multicast_interface="nosuchif0"))
    assert missing is not None and "zenoh.multicast_interface" in missing and "lo" in missing
    absent = scouting_unavailable(_z(listen=["tcp/192.0.2.7:7447"], multicast_scouting=True))
    assert absent is not None and absent.startswith("zenoh.listen:")
    cfg = tmp_path / "scout.toml"
    cfg.write_text("version = 1\n[zenoh]\nlisten = ['tcp/127.0.0.1:0']\n"
                   "multicast_scouting = true\nmulticast_interface = 'nosuchif0'\n"
                   "[state]\nenabled = false\n[recording]\nenabled = false\n")
    proc = subprocess.run([sys.executable, "-m", "daemon", "run", "--config", str(cfg)],
                          cwd=Path(__file__).resolve().parents[2], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 69, proc.stderr
    assert "zenoh.multicast_interface" in proc.stderr


def test_settings_are_accepted_by_zenoh() -> None:
    z = _z(listen=["tcp/127.0.0.1:7447"], multicast_scouting=True,
           access={"enabled": True})
    cfg = make_config(z.mode, z.listen, z.connect, z.multicast_scouting, session_settings(z))
    assert '"default_permission":"deny"' in cfg.get_json("access_control").replace(" ", "")
    assert isinstance(cfg, zenoh.Config)


def test_access_rules_follow_the_prefix_and_keep_pose_to_the_daemon() -> None:
    acl = access_control("fleet/t7", ["odom", "tf"],
                         ZenohAccess(enabled=True, set_pose_cert_common_names=["ops"],
                                     set_pose_usernames=["op2"]))
    assert acl["default_permission"] == "deny"
    ingress_puts = [r for r in acl["rules"] if "put" in r["messages"]
                    and "ingress" in r["flows"]]
    # The only put anyone else may make is set_pose, and only the listed subjects.
    assert [r["key_exprs"] for r in ingress_puts] == [["fleet/t7/set_pose"]]
    policy = next(p for p in acl["policies"] if ingress_puts[0]["id"] in p["rules"])
    subjects = {s["id"]: s for s in acl["subjects"]}
    assert [subjects[s] for s in policy["subjects"]] == [
        {"id": "set-pose-certificates", "cert_common_names": ["ops"]},
        {"id": "set-pose-users", "usernames": ["op2"]}]
    egress_puts = [r for r in acl["rules"] if "put" in r["messages"] and "egress" in r["flows"]]
    assert egress_puts[0]["key_exprs"] == ["fleet/t7/pose", "fleet/t7/status", "odom", "tf"]


def test_no_listed_subject_means_nobody_sets_the_pose() -> None:
    acl = access_control("truck/nav", [], ZenohAccess(enabled=True))
    assert not any("put" in r["messages"] and "ingress" in r["flows"] for r in acl["rules"])
