"""The command line's rules (daemon/cli.py), one test per rule: usage errors exit 64 with the
usage line, --version, each fake device has only its own options, one meaning each for --mode,
--duration and --seed, replay defaults to what run uses, a closed pipe is no traceback, the
progress line fits the terminal."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from daemon.cli import EXIT_BROKEN_PIPE, build_parser, main
from daemon.config import FusionSection
from daemon.progress import Progress

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args: str, stdout: int | None = subprocess.PIPE, timeout: float = 60
         ) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run([sys.executable, "-m", "daemon", *args], cwd=ROOT, text=True,
                          stdout=stdout, stderr=subprocess.PIPE, timeout=timeout)
    # A tree edited since the last build says once that fusion runs interpreted: that line is
    # the edit loop's, not the command's.
    proc.stderr = "".join(line for line in proc.stderr.splitlines(keepends=True)
                          if "fusion runs interpreted" not in line)
    return proc


def _exit_code(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(args)  # argparse's own errors too: main returns the status
    return code, capsys.readouterr().err


@pytest.mark.parametrize("args", [
    ["no-such-command"],
    ["replay"],  # missing arguments
    ["replay", "d", "--out", "o", "--mode", "fast"],  # not a choice
    ["replay", "d", "--out", "o", "--pose-rate-hz", "-1"],  # out of range
    ["demo", "--speed", "nan"],
    ["demo", "--seed", "-1"],
    ["simulate", "--out", "o", "--duration", "0"],
    ["simulate", "--out", "o", "--scenario", "mars"],  # the command's own check
    ["accuracy", "--seeds", "0"],
    ["listen", "--count", "x"],
    ["listen", "--connect", "tcp/nowhere"],  # the command's own check of the endpoint
    ["fake", "kvh", "--link", "x", "--bogus"],
    ["evaluate", "p.csv"],
])
def test_usage_errors_exit_64_with_the_usage_line(args: list[str],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _exit_code(args, capsys)
    assert code == 64, err
    assert err.startswith("usage: aided-ins"), err
    assert "error:" in err


def test_usage_error_exit_status_of_the_process() -> None:
    proc = _cli("replay", "--no-such-option")
    assert proc.returncode == 64
    assert proc.stderr.startswith("usage: aided-ins replay")


def test_replay_of_a_recording_refuses_the_filter_options(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # A recording replays with the configuration it recorded; dropping the options silently
    # would let a user believe the poses were made another way.
    for flags in (["--mode", "paper"], ["--no-mcra"], ["--free"], ["--pose-rate-hz", "10"]):
        code = main(["replay", str(tmp_path / "run.mcap"), "--out", str(tmp_path / "o"), *flags])
        err = capsys.readouterr().err
        assert code == 64, flags
        assert flags[0] in err and "recording" in err, err
    assert not (tmp_path / "o").exists()


def test_version() -> None:
    from importlib.metadata import version

    proc = _cli("--version")
    assert proc.returncode == 0
    assert proc.stdout.strip() == f"aided-ins {version('aided-ins')}"


OWN = {"dmars": {"--preset", "--mounting", "--counter-jump"},
       "kvh": {"--preset", "--output-mode", "--mounting"},
       "wheels": {"--dbc"}}


@pytest.mark.parametrize("device", sorted(OWN))
def test_each_fake_shows_only_its_own_options(device: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fake", device, "--help"]) == 0
    shown = capsys.readouterr().out
    others = set().union(*(o for d, o in OWN.items() if d != device)) - OWN[device]
    for option in OWN[device]:
        assert option in shown
    for option in others:
        assert f"{option} " not in shown, option
    assert "--link" in shown and "--corrupt-rate" in shown  # what they all have


@pytest.mark.parametrize(("device", "foreign"), [
    ("kvh", ["--dbc", "foo.dbc"]), ("wheels", ["--preset", "dsp-ascii"]),
    ("dmars", ["--output-mode", "A"]), ("wheels", ["--mounting", "0,0,0"]),
    ("kvh", ["--counter-jump", "5"]), ("dmars", ["--preset", "dsp-binary"]),
])
def test_each_fake_accepts_only_its_own_options(device: str, foreign: list[str],
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _exit_code(["fake", device, "--link", "x", *foreign], capsys)
    assert code == 64
    assert f"usage: aided-ins fake {device}" in err


def _options(command: list[str]) -> dict[str, object]:
    """Option string -> argparse action of a (sub)command."""
    import argparse

    parser: argparse.ArgumentParser = build_parser()
    for name in command:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    return {s: a for a in parser._actions for s in a.option_strings}


COMMANDS = [["demo"], ["replay"], ["simulate"], ["accuracy"], ["listen"], ["run"],
            ["fake", "dmars"], ["fake", "kvh"], ["fake", "wheels"], ["evaluate"],
            ["check-config"], ["plot", "mcra"], ["plot", "run"]]


def test_mode_is_the_filter_mode_everywhere_and_replay_defaults_to_runs() -> None:
    with_mode = []
    for command in COMMANDS:
        mode = _options(command).get("--mode")
        if mode is None:
            continue
        with_mode.append(command[0])
        assert tuple(mode.choices) == ("paper", "extended"), command  # type: ignore[attr-defined]
        # The default is what `aided-ins run` uses: the configuration's.
        assert mode.default == FusionSection().mode == "extended", command  # type: ignore[attr-defined]
    assert {"demo", "replay"} <= set(with_mode)
    args = build_parser().parse_args(["replay", "DIR", "--out", "OUT"])
    assert args.mode == "extended"
    # Other modes have their own names.
    assert "--zenoh-mode" in _options(["listen"])
    assert "--output-mode" in _options(["fake", "kvh"])


def test_duration_and_seed_have_one_form_everywhere() -> None:
    for command in COMMANDS:
        opts = _options(command)
        for name in ("--duration", "--seed"):
            action = opts.get(name)
            if action is None:
                continue
            metavar = {"--duration": "S", "--seed": "N"}[name]
            assert action.metavar == metavar, (command, name)  # type: ignore[attr-defined]
            assert action.type("1") == 1, (command, name)  # type: ignore[attr-defined]
            with pytest.raises(Exception):  # noqa: B017 (argparse's ArgumentTypeError)
                action.type("-1")  # type: ignore[attr-defined]
        if "--duration" in opts:
            help_text = opts["--duration"].help  # type: ignore[attr-defined]
            assert "S seconds" in help_text, command


def test_simulate_duration_is_the_first_seconds_of_any_scenario(tmp_path: Path) -> None:
    assert main(["simulate", "--scenario", "straight", "--duration", "42.5", "--quiet",
                 "--out", str(tmp_path / "d")]) == 0
    for name in ("imu.csv", "wheels.csv", "yaw_gyro.csv", "truth.csv"):
        t = np.loadtxt(tmp_path / "d" / name, delimiter=",", skiprows=1, usecols=0)
        assert t[-1] - t[0] == pytest.approx(42.5, abs=0.011), name
    # Inside the 30 s the truck stands for its alignment, the run would never navigate.
    assert main(["simulate", "--scenario", "straight", "--duration", "12.5", "--quiet",
                 "--out", str(tmp_path / "e")]) == 64
    assert not (tmp_path / "e").exists()


def test_fake_duration_is_device_time(tmp_path: Path) -> None:
    t0 = time.monotonic()
    proc = _cli("fake", "kvh", "--synthetic", "--link", str(tmp_path / "kvh"), "--speed", "10",
                "--duration", "20", timeout=60)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr
    assert wall < 12.0  # 20 s of device time at x10 is 2 s of wall time (plus start-up)


def _poses_and_truth(tmp_path: Path) -> tuple[Path, Path]:
    from daemon.dataset_files import write_csv
    from fusion.dataset import POSES_COLUMNS, TRUTH_COLUMNS

    t = np.arange(0.0, 20.0, 0.1)
    truth = np.zeros((t.size, len(TRUTH_COLUMNS)))
    truth[:, 0], truth[:, 1] = t, 2.0 * t
    poses = np.zeros((t.size, len(POSES_COLUMNS)))
    poses[:, : len(TRUTH_COLUMNS)] = truth
    poses[:, 2] += 0.5
    write_csv(tmp_path / "truth.csv", TRUTH_COLUMNS, truth)
    write_csv(tmp_path / "poses.csv", POSES_COLUMNS, poses)
    return tmp_path / "poses.csv", tmp_path / "truth.csv"


def test_closed_pipe_is_no_traceback(tmp_path: Path) -> None:
    poses, truth = _poses_and_truth(tmp_path)
    # A pipe whose reader is gone before the first byte: every write fails, deterministically.
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = _cli("evaluate", str(poses), str(truth), "--json", stdout=write_end)
        assert proc.returncode == EXIT_BROKEN_PIPE, proc.stderr
        assert proc.stderr == "", proc.stderr
        for args in (["--help"], ["fake", "dmars", "--help"]):
            proc = _cli(*args, stdout=write_end)  # argparse drops what it cannot write
            assert proc.returncode in (0, EXIT_BROKEN_PIPE) and proc.stderr == "", proc.stderr
    finally:
        os.close(write_end)
    # And as a user types it.
    shell = subprocess.run(
        f"{sys.executable} -m daemon evaluate {poses} {truth} --json | head -c 30",
        shell=True, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert len(shell.stdout) == 30 and "Traceback" not in shell.stderr, shell.stderr


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_fits_the_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    for columns in (20, 40, 80):
        monkeypatch.setenv("COLUMNS", str(columns))
        term = _Terminal()
        p = Progress("replay extended", 1000.0, unit="s", stream=term)
        for done in (0.0, 500.0, 1000.0):
            p.update(done, "navigating; horizontal error 0.12 m; " + "x" * 100)
            p._last_draw = 0.0  # draw every update
        p.close()
        lines = [seg.split("\x1b[K")[0] for seg in term.getvalue().split("\r")[1:]]
        assert lines, "nothing drawn"
        assert all(len(line) <= columns - 1 for line in lines), lines
        assert all(line.startswith("replay"[: columns - 2]) for line in lines)
        assert lines[-1].endswith("…")  # cut, and says so
