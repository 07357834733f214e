"""sd_notify over a real unix datagram socket, path and abstract namespace."""

from __future__ import annotations

import os
import socket
import uuid
from pathlib import Path

import pytest

from daemon.notify import Notifier


def _receiver(address: str | bytes) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(address)
    sock.settimeout(2.0)
    return sock


def test_path_socket_receives_ready_status_watchdog(tmp_path: Path) -> None:
    path = str(tmp_path / "notify.sock")
    rx = _receiver(path)
    n = Notifier(path)
    assert n.enabled
    assert n.ready("navigating\nwith newline")
    assert rx.recv(4096) == b"READY=1\nSTATUS=navigating with newline"
    assert n.watchdog()
    assert rx.recv(4096) == b"WATCHDOG=1"
    assert n.status("degraded: wheels missing")
    assert rx.recv(4096) == b"STATUS=degraded: wheels missing"
    assert n.stopping()
    assert rx.recv(4096) == b"STOPPING=1"
    n.close()
    rx.close()


def test_abstract_namespace() -> None:
    name = f"aided-ins-test-{uuid.uuid4().hex}"
    rx = _receiver(b"\0" + name.encode())
    n = Notifier("@" + name)
    assert n.watchdog()
    assert rx.recv(4096) == b"WATCHDOG=1"
    n.close()
    rx.close()


def test_environment_variable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = str(tmp_path / "env.sock")
    rx = _receiver(path)
    monkeypatch.setenv("NOTIFY_SOCKET", path)
    n = Notifier()
    assert n.ready()
    assert rx.recv(4096) == b"READY=1"
    rx.close()


def test_without_socket_is_a_noop(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = Notifier()
    assert not n.enabled
    assert not n.ready()
    assert not n.watchdog()


def test_vanished_manager_does_not_raise(tmp_path: Path) -> None:
    path = str(tmp_path / "gone.sock")
    rx = _receiver(path)
    rx.close()
    os.unlink(path)
    n = Notifier(path)
    assert not n.watchdog()


def test_watchdog_interval(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WATCHDOG_USEC", "4000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert Notifier.watchdog_interval_s() == pytest.approx(2.0)
    monkeypatch.setenv("WATCHDOG_PID", "1")
    assert Notifier.watchdog_interval_s() is None
    monkeypatch.delenv("WATCHDOG_USEC")
    assert Notifier.watchdog_interval_s() is None
