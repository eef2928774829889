#!/usr/bin/env python3
"""Run README.md's "A short tour" block verbatim, twice, and check every exit code.

    python tools/check_tour.py            # the tour, twice, in a fresh temporary folder
    python tools/check_tour.py --quick    # the sweep line with --samples 4 appended
    python tools/check_tour.py --setup    # first README's set-up line, in the checkout
    python tools/check_tour.py --list     # print the commands and exit

Each command runs with bash in a fresh temporary folder holding copies of the checkout's
`scenarios/` and `examples/` (the paths the tour names, as a user in the checkout has them),
against the `fwa-mj` installed on PATH. `fwa-mj view` is skipped (it needs a display). Every
command must exit 0 both times: the tour's flights all complete, and a second pass must not
collide with the first's results. Exit code 0 when all held, 1 otherwise, 2 when the README
has no tour block. Wall times are printed for orientation only.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
TOUR_HEADING = "## A short tour"
SKIP = ("fwa-mj view",)
#: what --quick appends to a sweep line (sweep's --samples: N draws instead of the file's)
QUICK_SWEEP = " --samples 4"
COPIED = ("scenarios", "examples")
TIMEOUT_S = 3600


def code_blocks(text: str) -> list[list[str]]:
    """The ```bash blocks of a Markdown text, as lists of lines."""
    return [block.splitlines() for block in re.findall(r"```bash\n(.*?)```", text, re.S)]


def tour_commands(text: str) -> list[str]:
    """The command lines of the first bash block after the tour heading."""
    if TOUR_HEADING not in text:
        raise SystemExit(f"{README}: no {TOUR_HEADING!r} section")
    blocks = code_blocks(text.split(TOUR_HEADING, 1)[1])
    if not blocks:
        raise SystemExit(f"{README}: the tour section has no ```bash block")
    return [line for line in blocks[0] if line.strip() and not line.lstrip().startswith("#")]


def setup_command(text: str) -> str:
    """The README's first set-up line (the first line of its first bash block)."""
    return code_blocks(text)[0][0]


def run(command: str, cwd: Path) -> tuple[int, float, str]:
    t0 = time.monotonic()
    proc = subprocess.run(["bash", "-c", command], cwd=cwd, capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    return proc.returncode, time.monotonic() - t0, proc.stderr[-2000:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"append{QUICK_SWEEP!r} to the sweep line")
    ap.add_argument("--setup", action="store_true",
                    help="first run README's set-up line in the checkout")
    ap.add_argument("--list", action="store_true", help="print the commands and exit")
    args = ap.parse_args()
    text = README.read_text(encoding="utf-8")
    try:
        commands = tour_commands(text)
    except SystemExit as exc:
        print(exc, file=sys.stderr)
        return 2
    plan = []
    for command in commands:
        if command.startswith(SKIP):
            print(f"skip (needs a display): {command}")
            continue
        if args.quick and command.startswith("fwa-mj sweep"):
            head, _, comment = command.partition("  #")
            command = head.rstrip() + QUICK_SWEEP + (f"  #{comment}" if comment else "")
        plan.append(command)
    if args.list:
        print("\n".join(plan))
        return 0
    if shutil.which("fwa-mj") is None:
        print("fwa-mj is not on PATH: install the package (README's set-up line) first",
              file=sys.stderr)
        return 2
    failed = 0
    if args.setup:
        command = setup_command(text)
        code, wall, err = run(command, ROOT)
        print(f"[setup] exit {code} ({wall:.0f} s): {command}")
        if code != 0:
            print(err, file=sys.stderr)
            failed += 1
    with tempfile.TemporaryDirectory(prefix="fwa-mj-tour-") as tmp:
        work = Path(tmp)
        for name in COPIED:
            shutil.copytree(ROOT / name, work / name)
        for attempt in (1, 2):
            for command in plan:
                code, wall, err = run(command, work)
                print(f"[{attempt}] exit {code} ({wall:.0f} s): {command}", flush=True)
                if code != 0:
                    print(err, file=sys.stderr)
                    failed += 1
    print(f"{'all commands exited 0' if not failed else f'{failed} command(s) failed'}")
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
