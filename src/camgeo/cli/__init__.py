"""The ``camgeo`` command: argument parsing, the subcommand registry, error reporting.

Not here: the work itself, which lives in the library (each subcommand only calls it and prints).
To add a subcommand (``camgeo calibrate``, say):

1. write ``cli/calibrate.py`` with ``HELP`` (one line), ``add_arguments(parser)``
   and ``run(args) -> int`` (an exit code; raise ValueError/TypeError/OSError
   for bad input and let :func:`main` report it);
2. add ``"calibrate"`` to ``COMMANDS``;
3. test it in ``tests/test_cli.py`` through ``main([...])``.

Errors are one line on stderr, ``camgeo: error: <message>``: exit 2 for a usage error,
1 for a ValueError, TypeError or OSError (``--debug`` shows the traceback), 130 on Ctrl-C.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

import camgeo

__all__ = ["COMMANDS", "build_parser", "main", "version"]

#: The subcommands, in the order ``camgeo --help`` lists them; each is ``camgeo.cli.<name>``.
COMMANDS: tuple[str, ...] = ("demo", "calibrate")

PROG = "camgeo"


def version() -> str:
    """camgeo's version: the installed distribution's, else the package's ``__version__``."""
    # only --version reads the distribution's metadata (importlib.metadata costs ~20 ms)
    from importlib import metadata

    try:
        return metadata.version("camgeo")
    except metadata.PackageNotFoundError:
        return getattr(camgeo, "__version__", "unknown")


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line: ``camgeo: error: ...``, exit 2."""

    def error(self, message: str) -> NoReturn:
        hint = f" (see '{self.prog} --help')"
        self.exit(2, f"{PROG}: error: {_one_line(message)}{hint}\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``camgeo`` with every subcommand of ``COMMANDS`` registered."""
    parser = _Parser(
        prog=PROG,
        description="camgeo: geometric computer vision for Python, on NumPy and PyTorch.",
        epilog="Run 'camgeo COMMAND --help' for the options of one command.",
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {version()}")
    parser.add_argument(
        "--debug", action="store_true", help="show the full traceback when a command fails"
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"camgeo.cli.{name}")
        sub = subparsers.add_parser(
            name, help=module.HELP, description=getattr(module, "DESCRIPTION", module.HELP)
        )
        # Also accepted after the subcommand; SUPPRESS keeps the top-level value otherwise.
        sub.add_argument(
            "--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS
        )
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``camgeo`` with ``argv`` (``sys.argv[1:]`` by default); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help, --version and usage errors
        return exit_.code if isinstance(exit_.code, int) else 1
    try:
        return int(args.run(args) or 0)
    except (ValueError, TypeError, OSError) as error:
        if args.debug:
            raise
        message = _one_line(str(error)) or type(error).__name__
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        if args.debug:
            raise
        print(f"{PROG}: error: interrupted", file=sys.stderr)
        return 130
