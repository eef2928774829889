"""The `fwa-mj` command line: a thin layer over the Python API, and the top layer of the package
(nothing in fwa_mj imports it; tests/test_cli_layering.py checks).

One module per built-in command (run, validate, compare, sweep, view, report, schema), each
declaring a :class:`fwa_mj.commands.Subcommand`; :mod:`fwa_mj.cli.common` holds what several
share. The registered components' own commands (:func:`fwa_mj.registry.commands`; the MuJoCo
plant's ``trim``) are added after them, so the CLI names no component. The `fwa-mj` script
enters through fwa_mj/_entry.py.

Exit codes: 0 completed, 3 diverged, 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

from fwa_mj import __version__, interrupts
from fwa_mj.cli import compare, report, run, schema, sweep, validate, view
from fwa_mj.commands import EXIT_BAD_INPUT, EXIT_INTERRUPTED, Subcommand
from fwa_mj.outputs import OutputError
from fwa_mj.schema import ConfigError

__all__ = ["main", "build_parser", "BUILTINS"]

#: the command line's own commands, in the order `fwa-mj --help` lists them
BUILTINS: tuple[Subcommand, ...] = (run.COMMAND, validate.COMMAND, compare.COMMAND,
                                    sweep.COMMAND, view.COMMAND, report.COMMAND,
                                    schema.COMMAND)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command: the built-ins, then each registered component's."""
    from fwa_mj.registry import commands as component_commands

    p = argparse.ArgumentParser(
        prog="fwa-mj", description="MuJoCo validation rig for flapping-wing aircraft "
        "flight controllers. Exit codes: 0 completed, 3 diverged, 2 bad input, 130 interrupted.")
    p.add_argument("--version", action="version", version=f"fwa-mj {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for command in (*BUILTINS, *component_commands()):
        _add_command(sub, command)
    return p


def _add_command(sub: Any, command: Subcommand) -> None:
    p = sub.add_parser(command.name, help=command.help,
                       description=command.description or command.help)
    command.add_arguments(p)
    p.set_defaults(func=command.run)


def main(argv: Sequence[str] | None = None) -> int:
    interrupts.install()
    try:
        code = _main(argv)
    finally:
        signalled = interrupts.take()  # answered here: the next in-process call starts clean
    if signalled and code != EXIT_INTERRUPTED:  # a signal some C code swallowed
        print("fwa-mj: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


def _main(argv: Sequence[str] | None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return EXIT_BAD_INPUT
        if getattr(args, "no_limits", False):  # components' size limits too (load time)
            from fwa_mj.security import NO_LIMITS_ENV

            os.environ[NO_LIMITS_ENV] = "1"
        return int(args.func(args))
    except (ConfigError, OutputError) as exc:
        print(f"fwa-mj: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a write or read the command could not name itself
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"fwa-mj: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("fwa-mj: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
