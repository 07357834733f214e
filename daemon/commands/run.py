"""``aided-ins run --config PATH``: the navigation daemon (the systemd service's command).

Exit status: 0 after SIGTERM/SIGINT, 78 for an invalid configuration (the unit does not restart
on it; ``check-config`` finds the same), 69 when a valid zenoh endpoint is unavailable (an
address not on this host yet, a router not up: the unit retries).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from types import FrameType

from daemon.exit_codes import EX_CONFIG, EX_UNAVAILABLE

NAME = "run"
HELP = "run the navigation daemon (readers, fusion, zenoh, recording, systemd notify)"


def _number(name: str, minimum: float, strictly: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number of at least (or above) ``minimum``, or an error that
    names the option."""
    rule = f"{'>' if strictly else '>='} {minimum:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value < minimum or (strictly and value == minimum):
            raise argparse.ArgumentTypeError(f"{name} must be a number {rule}, got {text!r}")
        return value

    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help="TOML configuration (default: the built-in bench configuration)")
    parser.add_argument("--switch-interval-s", type=_number("--switch-interval-s", 0.0, True),
                        default=0.001, metavar="S",
                        help="how long a busy thread may hold the GIL before a waiting one gets "
                             "it (default 0.001; Python's own 0.005 is the latency tail of a "
                             "pose)")
    bench = parser.add_argument_group(
        "bench and test options", "for the hardware-in-loop bench and the tests; never on a truck")
    bench.add_argument("--bench-time-scale", type=_number("--bench-time-scale", 1.0),
                       default=1.0, metavar="X",
                       help="the fake devices run X times faster than real time: sample times "
                            "become device time (default 1)")
    bench.add_argument("--test-stall-on-sigusr1", type=_number("--test-stall-on-sigusr1", 0.0),
                       default=0.0, metavar="S",
                       help="SIGUSR1 stalls the fusion loop for S seconds, to show the watchdog "
                            "stops (default 0: no such hook)")


def run(args: argparse.Namespace) -> int:
    from daemon.config import ConfigError, default_config, load_config_text

    if args.config is not None:
        try:
            cfg, text = load_config_text(args.config)
        except ConfigError as exc:
            print(f"aided-ins: configuration error: {exc}", file=sys.stderr)
            return EX_CONFIG
    else:
        cfg = default_config()
        text = "version = 1\n"
    if args.verbose == 0:
        logging.getLogger().setLevel(cfg.logging.level.upper())

    import zenoh

    from daemon.schema import SchemaError
    from daemon.service import DeviceConfigError, Service, ServiceOptions
    from daemon.timescale import TimeScale

    options = ServiceOptions(switch_interval_s=args.switch_interval_s,
                             stall_on_sigusr1_s=args.test_stall_on_sigusr1,
                             time_scale=TimeScale(args.bench_time_scale))
    from daemon.zenoh_config import scouting_unavailable

    unavailable = scouting_unavailable(cfg.zenoh)
    if unavailable:
        print(f"aided-ins: zenoh: {unavailable}", file=sys.stderr)
        return EX_UNAVAILABLE
    try:
        service = Service(cfg, text, options)
    except (ValueError, OSError) as exc:  # e.g. a DBC the codec refuses, a mounting too tilted
        print(f"aided-ins: configuration error: {exc}", file=sys.stderr)
        return EX_CONFIG

    signals: list[int] = []

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        # Nothing here may take a lock: the handler runs in the main thread between two
        # bytecodes, possibly while that thread holds the stop event's lock or a log handler's
        # (two Ctrl-C in a row deadlocked in Event.set). The loop below acts on it.
        signals.append(signum)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        service.start()
    except zenoh.ZError as exc:
        print(f"aided-ins: zenoh: {exc}", file=sys.stderr)
        service.close()
        return EX_UNAVAILABLE
    except (DeviceConfigError, SchemaError) as exc:  # e.g. a password file gone since the check
        print(f"aided-ins: configuration error: {exc}", file=sys.stderr)
        service.close()
        return EX_CONFIG
    try:
        while not signals and not service.wait(0.1):
            pass
        if signals:
            logging.getLogger(__name__).info("signal %s: stopping",
                                             signal.Signals(signals[0]).name)
            service.stop()
    finally:
        service.close()
    return 0
