"""The deployment files: systemd unit (verify, security score), udev rules, networkd file."""

from __future__ import annotations

import gzip
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SYSTEMD = Path(__file__).resolve().parents[2] / "systemd"
UNIT = SYSTEMD / "aided-ins.service"
EXEC = "/opt/aided-ins/venv/bin/aided-ins"

needs_analyze = pytest.mark.skipif(shutil.which("systemd-analyze") is None,
                                   reason="systemd-analyze is not installed")


def _unit_with_existing_exec(tmp_path: Path) -> Path:
    # verify checks that ExecStart exists; point it at this checkout's interpreter instead.
    text = UNIT.read_text()
    assert EXEC in text
    copy = tmp_path / "aided-ins.service"
    copy.write_text(text.replace(EXEC, sys.executable + " -m daemon"))
    return copy


def _unit_keys(text: str) -> dict[str, list[str]]:
    keys: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith(("#", ";", "[")):
            key, _, value = line.partition("=")
            keys.setdefault(key, []).append(value)
    return keys


@needs_analyze
def test_verify_prints_nothing(tmp_path: Path) -> None:
    unit = _unit_with_existing_exec(tmp_path)
    result = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True,
                            text=True, cwd=tmp_path, timeout=60)
    assert result.stdout + result.stderr == ""
    assert result.returncode == 0


@needs_analyze
def test_verify_catches_an_unknown_key(tmp_path: Path) -> None:
    # The check above is only worth something if verify does complain about a bad unit.
    unit = _unit_with_existing_exec(tmp_path)
    unit.write_text(unit.read_text().replace("[Service]\n", "[Service]\nNoSuchKey=1\n"))
    result = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True,
                            text=True, cwd=tmp_path, timeout=60)
    assert "NoSuchKey" in result.stdout + result.stderr


@needs_analyze
def test_security_exposure_at_most_2() -> None:
    result = subprocess.run(["systemd-analyze", "security", "--offline=true", str(UNIT)],
                            capture_output=True, text=True, timeout=60)
    match = re.search(r"Overall exposure level for \S+: (\d+(?:\.\d+)?)", result.stdout)
    assert match, result.stdout + result.stderr
    assert float(match.group(1)) <= 2.0


def test_unit_contract() -> None:
    keys = _unit_keys(UNIT.read_text())
    assert keys["Type"] == ["notify"]
    assert keys["ExecStart"] == [f"{EXEC} run --config /etc/aided-ins/aided-ins.toml"]
    assert keys["Restart"] == ["on-failure"]
    assert "78" in keys["RestartPreventExitStatus"][0].split()
    assert keys["DynamicUser"] == ["yes"]
    assert "dialout" in keys["SupplementaryGroups"][0].split()
    assert keys["StateDirectory"] == ["aided-ins"]
    assert any(v.startswith("/dev/dmars") for v in keys["DeviceAllow"])
    assert any(v.startswith("/dev/kvh") for v in keys["DeviceAllow"])
    assert keys["WatchdogSec"]


def _man_page(name: str) -> str:
    for base in (Path("/usr/share/man/man5"), Path("/usr/share/man/man7")):
        path = base / f"{name}.gz"
        if path.exists():
            return gzip.decompress(path.read_bytes()).decode("utf-8", "replace")
    pytest.skip(f"man page {name} is not installed")


def test_network_file_keys_are_documented() -> None:
    man = _man_page("systemd.network.5")
    section = ""
    seen: dict[str, str] = {}
    for line in (SYSTEMD / "80-can0.network").read_text().splitlines():
        line = line.strip()
        if line.startswith("["):
            section = line
        elif line and not line.startswith("#"):
            key, _, value = line.partition("=")
            assert f"{key}=" in man, f"{section} {key} is not a networkd key"
            seen[f"{section}{key}"] = value
    assert seen["[Match]Name"] == "can0"
    assert seen["[CAN]BitRate"]
    assert seen["[CAN]RestartSec"]  # bus-off restart


_RULE_TOKEN = re.compile(r'\s*([A-Z_]+)(?:\{([^}]+)\})?\s*(==|!=|\+=|-=|:=|=)\s*"([^"]*)"\s*(,|$)')
_MATCH_KEYS = {"SUBSYSTEM", "ENV", "KERNEL", "KERNELS", "ATTR", "ATTRS", "DRIVERS", "ACTION"}
_ASSIGN_KEYS = {"SYMLINK", "GROUP", "MODE", "ENV", "ATTR", "OWNER", "TAG"}


def test_udev_rules_parse_and_name_both_devices() -> None:
    symlinks: list[str] = []
    for line in (SYSTEMD / "99-aided-ins.rules").read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        pos = 0
        while pos < len(line):
            m = _RULE_TOKEN.match(line, pos)
            assert m, f"cannot parse udev rule at {line[pos:]!r}"
            key, _attr, op, value, _sep = m.groups()
            allowed = _MATCH_KEYS if op in ("==", "!=") else _ASSIGN_KEYS
            assert key in allowed, f"{key}{op} is not a udev key"
            if key == "SYMLINK":
                symlinks.append(value)
            pos = m.end()
    assert sorted(symlinks) == ["dmars", "kvh"]
