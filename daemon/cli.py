"""The ``aided-ins`` command line.

Each subcommand is a module in ``daemon/commands/`` exposing ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``; a command exists when its module does.
Modules import their heavy dependencies inside ``run`` so that ``--help`` stays fast.

Rules every command follows (``tests/daemon/test_cli_rules.py``):

- a usage error (unknown option, bad value, missing argument) prints the command's usage line
  and the reason and exits 64 (EX_USAGE), argparse's own errors included (argparse says 2);
  a command's own check raises :class:`daemon.cli_types.UsageError` for the same result;
- ``--version`` prints the installed version;
- a closed standard output (``aided-ins evaluate --json | head -c 300``) ends the command
  quietly with 141 (128 + SIGPIPE, what a C program killed by that signal reports), no
  traceback;
- the same option means the same thing everywhere: ``--mode`` is the filter mode (paper or
  extended), ``--duration S`` the seconds of the run's own time (simulated time where the
  devices are simulated) after which it stops, ``--seed N`` the simulator's seed.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from types import ModuleType
from typing import NoReturn

from daemon import commands
from daemon.cli_types import UsageError
from daemon.exit_codes import EX_USAGE

# What a process killed by SIGPIPE reports to a shell; the pipe's reader has gone.
EXIT_BROKEN_PIPE = 128 + 13


class Parser(argparse.ArgumentParser):
    """argparse with the sysexits status for bad usage (64, not 2). Sub-parsers are made of
    the parent's class, so every subcommand behaves alike."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EX_USAGE, f"{self.prog}: error: {message}\n")


def _command_names() -> list[str]:
    """The modules in daemon/commands, by listing the directory (pkgutil.iter_modules imports
    inspect, 4 ms of every command's start-up)."""
    return sorted({name[:-3] for directory in commands.__path__ for name in os.listdir(directory)
                   if name.endswith(".py") and not name.startswith("_")})


def _command_modules(only: str | None = None) -> list[ModuleType]:
    """The command modules (``only``: the one of that command name alone, if there is one)."""
    names = _command_names()
    if only is not None and only.replace("-", "_") in names:
        module = importlib.import_module(f"daemon.commands.{only.replace('-', '_')}")
        if only == module.NAME:
            return [module]
    return [importlib.import_module(f"daemon.commands.{name}") for name in names]


def version() -> str:
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("aided-ins")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


class _Version(argparse.Action):
    """``--version``, asking the package metadata only when given: importing
    importlib.metadata costs every other command ~20 ms of start-up."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        print(f"aided-ins {version()}")  # to standard output, as argparse's own action
        parser.exit()


def build_parser(only: str | None = None) -> Parser:
    """The command line; ``only``: with that subcommand alone (the others' modules are not
    imported), for parsing a command line that names it."""
    parser = Parser(
        prog="aided-ins",
        description="MCRA noise reduction and multi-aided INS for a ground vehicle.",
    )
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="show program's version number and exit")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules(only):
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(handler=module.run, usage_parser=p)
    return parser


def _quiet_stdout() -> None:
    """Point standard output at /dev/null, so the interpreter's last flush finds no pipe."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # no file descriptor (a test's captured stream)
        pass


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:  # --help or a command's output into a closed pipe
        _quiet_stdout()
        return EXIT_BROKEN_PIPE


def _named_command(argv: Sequence[str]) -> str | None:
    """The subcommand a command line names, if the whole parser is not needed for it: the first
    word that is not an option (the top-level options take no value), unless a help option
    comes before it (the help lists every command)."""
    for word in argv:
        if word in ("-h", "--help"):
            return None
        if not word.startswith("-"):
            return word
    return None


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    # Only the named command's module is imported (each one imported costs start-up); an
    # unknown name or none gets the whole parser, and its message lists every command.
    parser = build_parser(_named_command(sys.argv[1:] if argv is None else argv))
    args, extra = parser.parse_known_args(argv)
    if extra:  # reported by the (sub)command they were given to, with its usage line
        usage: argparse.ArgumentParser = getattr(args, "usage_parser", parser)
        usage.error(f"unrecognized arguments: {' '.join(extra)}")
    return args


def _main(argv: Sequence[str] | None) -> int:
    try:
        args = _parse(argv)
    except SystemExit as exc:  # usage errors (64), --help and --version (0): a status to return
        return exc.code if isinstance(exc.code, int) else EX_USAGE
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        code = int(args.handler(args))
        sys.stdout.flush()  # a closed pipe shows here, where it can be caught
        return code
    except UsageError as exc:
        sub: argparse.ArgumentParser = args.usage_parser
        sub.print_usage(sys.stderr)
        print(f"{sub.prog}: error: {exc}", file=sys.stderr)
        return EX_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
