"""``aided-ins check-config PATH``: validate a configuration file (exit 78 when it is bad)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from daemon.exit_codes import EX_CONFIG

NAME = "check-config"
HELP = "validate a configuration file and report the first problem"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("path", type=Path, help="TOML configuration file")


def run(args: argparse.Namespace) -> int:
    from daemon.config import ConfigError, load_config

    try:
        load_config(args.path)
    except ConfigError as exc:
        print(f"aided-ins: configuration error: {exc}", file=sys.stderr)
        return EX_CONFIG
    print(f"{args.path}: ok")
    return 0
