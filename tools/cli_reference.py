#!/usr/bin/env python3
"""Write docs/reference/cli.md, every `fwa-mj` command's --help, from the CLI's own parser
(the built-in commands and those the registered components add).

    python tools/cli_reference.py          # rewrite the page
    python tools/cli_reference.py --check  # exit 1 if it is out of date (a test uses it)
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_generated.py
from _generated import ROOT, page_main  # noqa: E402

TARGET = ROOT / "docs" / "reference" / "cli.md"
#: help is wrapped at this width whatever the terminal (argparse reads COLUMNS)
WIDTH = "100"

HEADER = """# Command line

`fwa-mj COMMAND --help` prints the same. Exit codes, for every command that flies: **0**
completed, **3** diverged, **2** bad input (or a write that failed), **130** interrupted
([when a run fails](../guides/failures.md)).
"""


def _help(argv: list[str]) -> str:
    """What `fwa-mj ARGV --help` prints."""
    from fwa_mj.cli import build_parser

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        build_parser().parse_args([*argv, "--help"])
    return out.getvalue().rstrip()


def render() -> str:
    os.environ["COLUMNS"] = WIDTH
    from fwa_mj.cli import BUILTINS
    from fwa_mj.registry import commands

    parts = [HEADER, "```text", _help([]), "```"]
    for command in (*BUILTINS, *commands()):
        parts += [f"\n## `fwa-mj {command.name}`\n", "```text", _help([command.name]), "```"]
    return "\n".join(parts) + "\n"


if __name__ == "__main__":
    sys.exit(page_main(TARGET, render, "tools/cli_reference.py"))
