"""`fwa-mj view`: open a run's .rrd recording in the Rerun viewer."""

from __future__ import annotations

import argparse
from pathlib import Path

from fwa_mj.commands import Subcommand


def run(args: argparse.Namespace) -> int:
    from fwa_mj.record import view_recording

    return view_recording(Path(args.file))


def add_arguments(w: argparse.ArgumentParser) -> None:
    w.add_argument("file", metavar="FILE.rrd", help="recording written by `fwa-mj run`")


COMMAND = Subcommand(
    name="view", help="open a run's .rrd recording in the Rerun viewer",
    description="Open a recording in the Rerun viewer shipped with rerun-sdk. Without a "
    "display it prints how to open the file instead. Exit codes: 0 viewer closed, 1 no viewer "
    "could be opened, 2 no such file.",
    add_arguments=add_arguments, run=run)
