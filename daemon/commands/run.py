"""``aided-ins run --config PATH``: the navigation daemon (the systemd service's command).

Exit status: 0 after SIGTERM/SIGINT, 78 for an invalid configuration (the unit does not restart
on it; ``check-config`` finds the same), 69 when a valid zenoh endpoint is unavailable (an
address not on this host yet, a router not up: the unit retries).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path
from types import FrameType

from daemon.exit_codes import EX_CONFIG, EX_UNAVAILABLE

NAME = "run"
HELP = "run the navigation daemon (readers, fusion, zenoh, recording, systemd notify)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help="TOML configuration (default: the built-in bench configuration)")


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
    from daemon.service import DeviceConfigError, Service

    try:
        service = Service(cfg, text)
    except (ValueError, OSError) as exc:  # e.g. a DBC the codec refuses, a mounting too tilted
        print(f"aided-ins: configuration error: {exc}", file=sys.stderr)
        return EX_CONFIG

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        logging.getLogger(__name__).info("signal %s: stopping", signal.Signals(signum).name)
        service.stop()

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
        while not service.wait(0.5):
            pass
    finally:
        service.close()
    return 0
