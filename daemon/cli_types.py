"""Argument types and the usage error shared by the subcommands (see :mod:`daemon.cli`).

A value argparse can check is checked by a ``type=`` here, so a bad one is reported with the
option's name and the usage line, exit 64, before the command starts any work.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


class UsageError(ValueError):
    """A command line that argparse accepted but the command cannot run: exit 64 with usage."""


def number(minimum: float | None = None, *, strictly: bool = False,
           maximum: float | None = None) -> Callable[[str], float]:
    """A finite number, at least (or above, ``strictly``) ``minimum`` and at most ``maximum``."""
    rules = []
    if minimum is not None:
        rules.append(f"{'>' if strictly else '>='} {minimum:g}")
    if maximum is not None:
        rules.append(f"<= {maximum:g}")
    rule = " and ".join(rules)

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if (not math.isfinite(value)
                or (minimum is not None and (value < minimum or (strictly and value == minimum)))
                or (maximum is not None and value > maximum)):
            raise argparse.ArgumentTypeError(
                f"must be a finite number{' ' + rule if rule else ''}, got {text!r}")
        return value

    parse.__name__ = "number"  # argparse names the type in its messages
    return parse


def integer(minimum: int | None = None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def add_seed(parser: argparse.ArgumentParser, default: int = 0, what: str = "") -> None:
    """``--seed N``: the simulator's seed, the same option in every command that simulates."""
    parser.add_argument("--seed", type=integer(0), default=default, metavar="N",
                        help=f"simulator seed{what} (default {default})")


def add_mode(parser: argparse.ArgumentParser) -> None:
    """``--mode``: the filter mode, and nothing else, in every command; the default is the
    configuration's (extended), which ``aided-ins run`` uses."""
    parser.add_argument("--mode", choices=("paper", "extended"), default="extended",
                        help="filter mode: paper (the paper's 9 states) or extended "
                             "(default extended, as aided-ins run)")


def add_duration(parser: argparse.ArgumentParser, what: str) -> None:
    """``--duration S``: seconds of the run's own time (simulated where it is simulated)."""
    parser.add_argument("--duration", type=number(0.0, strictly=True), default=None,
                        metavar="S", help=what)
