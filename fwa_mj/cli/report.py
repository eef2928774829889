"""`fwa-mj report`: a PNG and a one-page Markdown summary of a run, a compare table or a sweep
(fwa_mj/report.py draws them)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fwa_mj.commands import EXIT_BAD_INPUT, EXIT_OK, Subcommand


def run(args: argparse.Namespace) -> int:
    from fwa_mj.report import ReportError, write_report

    try:
        files = write_report(Path(args.path), allow_code=args.allow_code)
    except ReportError as exc:
        print(f"fwa-mj: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for note in files.notes:
        print(f"fwa-mj: note: {note}", file=sys.stderr)
    if not args.quiet:
        print(f"wrote {files.png}, {files.markdown}")
    return EXIT_OK


def add_arguments(rp: argparse.ArgumentParser) -> None:
    rp.add_argument("path", metavar="RUN_DIR_OR_METRICS",
                    help="a run's metrics or manifest file, a folder holding one run, a "
                    "compare JSON, a sweep summary or CSV")
    rp.add_argument("--quiet", action="store_true", help="print nothing on success")
    rp.add_argument("--allow-code", action="store_true",
                    help="re-fly a run whose manifest names Python code (a custom controller)")


COMMAND = Subcommand(
    name="report", help="a PNG and a one-page Markdown summary of a run, compare table or sweep",
    description="Write <stem>.report.png and <stem>.report.md next to PATH: for a run (its "
    ".metrics.json, .manifest.json or a folder holding one run) path vs reference, errors, "
    "attitude, commands with limits and saturation, LESO vs the true disturbance (the run is "
    "re-flown from its manifest); for a .compare.json error bars per controller and plant; for "
    "a sweep's .summary.json or .csv the outcome against each swept parameter. Needs matplotlib "
    "(the figures extra). Exit codes: 0 written, 2 bad input.",
    add_arguments=add_arguments, run=run)
