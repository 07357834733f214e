"""The daemon's zenoh face under mutual TLS and access control, certificates made in the test.

Two (or more) zenoh sessions on loopback: the daemon's (``NavZenoh`` with a fake set_pose
callback, opened from a validated ``[zenoh]`` table) and clients with certificates the test
signs. Only a client whose certificate carries an authorised common name can set the pose;
nobody else's ``pose`` reaches a subscriber; a certificate from another CA cannot connect.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh

from daemon.config import ZenohAuth, ZenohSection, ZenohTls, check_files, config_from_dict
from daemon.messages import SetPose
from daemon.zenoh_io import NavZenoh, open_configured
from tests.daemon.tls_certs import Leaf, TestCa  # cryptography, from the test extra

PREFIX = "truck/nav"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(cond: Callable[[], bool], timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


@dataclass
class Daemon:
    nav: NavZenoh
    endpoint: str
    ca: TestCa
    set_poses: list[SetPose]


@dataclass
class Certs:
    ca: TestCa
    daemon: Leaf
    ops: Leaf
    visitor: Leaf
    stranger: Leaf


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Certs:
    d = tmp_path_factory.mktemp("certs")
    ca = TestCa(d)
    stranger_ca = TestCa(d / "stranger", "stranger CA")
    return Certs(ca, ca.leaf("aided-ins"), ca.leaf("ops"), ca.leaf("visitor"),
                 stranger_ca.leaf("ops"))


def _daemon_table(certs: Certs, endpoint: str) -> dict[str, object]:
    return {"version": 1, "zenoh": {
        "listen": [endpoint],
        "tls": {"root_ca_certificate": str(certs.ca.ca), "certificate": str(certs.daemon.cert),
                "private_key": str(certs.daemon.key), "mutual": True},
        "access": {"enabled": True, "set_pose_cert_common_names": ["ops"]}}}


@pytest.fixture
def daemon(certs: Certs) -> Iterator[Daemon]:
    endpoint = f"tls/127.0.0.1:{_free_port()}"
    cfg = config_from_dict(_daemon_table(certs, endpoint), "test")  # the real validation
    check_files(cfg, "test")
    session = open_configured(cfg.zenoh)
    got: list[SetPose] = []
    nav = NavZenoh(session, PREFIX, lambda: b'{"state": "navigating"}', got.append)
    yield Daemon(nav, endpoint, certs.ca, got)
    nav.close()
    session.close()


def _client(certs: Certs, d: Daemon, leaf: Leaf | None) -> object:
    # Connect by name: the daemon's certificate is for localhost (verify_name_on_connect).
    tls = ZenohTls(root_ca_certificate=str(certs.ca.ca),
                   certificate=str(leaf.cert) if leaf else "",
                   private_key=str(leaf.key) if leaf else "", mutual=leaf is not None)
    z = ZenohSection(mode="client", listen=[], connect=[d.endpoint.replace("127.0.0.1",
                                                                            "localhost")],
                     tls=tls)
    return open_configured(z, with_access=False)


def test_authorised_client_sets_the_pose(certs: Certs, daemon: Daemon) -> None:
    ops = _client(certs, daemon, certs.ops)
    try:
        ops.put(f"{PREFIX}/set_pose", json.dumps({"heading_deg": 12.5}))  # type: ignore[attr-defined]
        assert _wait(lambda: daemon.set_poses == [SetPose(heading_deg=12.5)])
    finally:
        ops.close()  # type: ignore[attr-defined]


def test_other_certificate_cannot_set_pose_or_publish_pose(certs: Certs, daemon: Daemon) -> None:
    visitor = _client(certs, daemon, certs.visitor)
    observer = _client(certs, daemon, certs.visitor)
    ops = _client(certs, daemon, certs.ops)
    seen: list[bytes] = []
    lock = threading.Lock()

    def keep(sample: object) -> None:
        with lock:
            seen.append(sample.payload.to_bytes())  # type: ignore[attr-defined]

    sub = observer.declare_subscriber(f"{PREFIX}/pose", keep)  # type: ignore[attr-defined]
    try:
        # The subscription has reached the daemon once its own poses arrive.
        assert _wait(lambda: (daemon.nav.publish_pose(b'"real"'), b'"real"' in seen)[1])
        visitor.put(f"{PREFIX}/set_pose", json.dumps({"heading_deg": 99.0}))  # type: ignore[attr-defined]
        visitor.put(f"{PREFIX}/pose", b'"fake"')  # type: ignore[attr-defined]
        # An authorised message sent after the refused ones: when it is in, they would be.
        time.sleep(0.2)
        ops.put(f"{PREFIX}/set_pose", json.dumps({"heading_deg": 1.0}))  # type: ignore[attr-defined]
        daemon.nav.publish_pose(b'"real-2"')
        assert _wait(lambda: SetPose(heading_deg=1.0) in daemon.set_poses)
        assert _wait(lambda: b'"real-2"' in seen)
        time.sleep(0.3)
        assert daemon.set_poses == [SetPose(heading_deg=1.0)]
        assert b'"fake"' not in seen
        # Dropped by zenoh before the daemon's code: not even counted as received.
        assert daemon.nav.set_pose_inbox.counters.received == 1
    finally:
        sub.undeclare()
        for s in (visitor, observer, ops):
            s.close()  # type: ignore[attr-defined]


def test_certificate_of_another_ca_cannot_connect(certs: Certs, daemon: Daemon) -> None:
    with pytest.raises(zenoh.ZError):
        _client(certs, daemon, certs.stranger)


def test_client_without_certificate_cannot_connect(certs: Certs, daemon: Daemon) -> None:
    with pytest.raises(zenoh.ZError):
        _client(certs, daemon, None)


def test_user_password_and_access_by_user_name(tmp_path: Path) -> None:
    users = tmp_path / "users.txt"
    users.write_text("ops:s3cret\nviewer:look\n")
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    cfg = config_from_dict({"version": 1, "zenoh": {
        "listen": [endpoint], "auth": {"dictionary_file": str(users)},
        "access": {"enabled": True, "set_pose_usernames": ["ops"]}}}, "test")
    check_files(cfg, "test")
    session = open_configured(cfg.zenoh)
    got: list[SetPose] = []
    nav = NavZenoh(session, PREFIX, lambda: b"{}", got.append)

    def client(user: str, password: str) -> object:
        pw = tmp_path / f"{user}.pw"
        pw.write_text(password + "\n")
        return open_configured(ZenohSection(mode="client", listen=[], connect=[endpoint],
                                            auth=ZenohAuth(user=user, password_file=str(pw))),
                               with_access=False)

    try:
        with pytest.raises(zenoh.ZError):
            client("ops", "wrong")
        viewer, ops = client("viewer", "look"), client("ops", "s3cret")
        viewer.put(f"{PREFIX}/set_pose", json.dumps({"heading_deg": 5.0}))  # type: ignore[attr-defined]
        time.sleep(0.2)
        ops.put(f"{PREFIX}/set_pose", json.dumps({"heading_deg": 6.0}))  # type: ignore[attr-defined]
        assert _wait(lambda: bool(got))
        time.sleep(0.3)
        assert got == [SetPose(heading_deg=6.0)]
        viewer.close()  # type: ignore[attr-defined]
        ops.close()  # type: ignore[attr-defined]
    finally:
        nav.close()
        session.close()
