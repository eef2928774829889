#!/usr/bin/env python3
"""Run every command of README.md (and, with --guides, of the guides in docs/guides/) and check
every exit code.

    python tools/check_tour.py            # README's commands, twice, in a fresh temporary folder
    python tools/check_tour.py --quick    # the sweep lines with --samples 4 appended
    python tools/check_tour.py --setup    # first README's set-up line, in the checkout
    python tools/check_tour.py --guides   # the guides' commands once, on a short budget
    python tools/check_tour.py --guides --page data.md   # one guide's
    python tools/check_tour.py --list     # print the commands and exit

README's commands are every line of its ```bash blocks after the first (the set-up block,
which --setup runs in the checkout) and its ```python blocks, in the order they stand, each
run in a fresh temporary folder holding copies of the checkout's `scenarios/` and `examples/`
(the paths they name, as a user in the checkout has them), against the `fwa-mj` installed on
PATH. Every command must exit 0 both times: the flights all complete, and a second pass must
not collide with the first's results. `fwa-mj view` runs without a display (DISPLAY and
WAYLAND_DISPLAY unset) and must exit 1 saying how to open the file instead.

A guide's commands run once, each `fwa-mj run` and `compare` with SHORT_BUDGET appended (a
short flight checks the command, not the result) and each sweep with QUICK_SWEEP. A guide
command that needs an optional extra says so in its guide; the tests' environment has every
extra installed.

A command documented to fail says so in its comment with the exit code it ends with
(`# ... (exit 3)`): it must end with exactly that code.

Exit code 0 when all held, 1 otherwise, 2 when the README has no command block. Wall times
are printed for orientation only.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
GUIDES = ROOT / "docs" / "guides"
TOUR_HEADING = "## A short tour"
#: what --quick appends to a sweep line (sweep's --samples: N draws instead of the file's)
QUICK_SWEEP = " --samples 4"
#: what a guide's run and compare lines get: a short flight (the metrics window inside it)
SHORT_BUDGET = " --set duration_s=2.5 --set evaluation_start_s=0.5"
VIEW = "fwa-mj view"
NO_DISPLAY_TEXT = "no display here"
COPIED = ("scenarios", "examples")
TIMEOUT_S = 3600


@dataclass(frozen=True)
class Step:
    """One command: a bash line, or a Python block run as a script."""

    kind: str  # "bash" or "python"
    text: str
    source: str

    def label(self) -> str:
        return self.text if self.kind == "bash" else f"python <<{self.source} block>>"


def _blocks(text: str) -> list[tuple[str, str]]:
    """(language, body) of every ```bash and ```python block of a Markdown text, in order."""
    return re.findall(r"```(bash|python)\n(.*?)```", text, re.S)


def _lines(body: str) -> list[str]:
    return [line for line in body.splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def code_blocks(text: str) -> list[list[str]]:
    """The ```bash blocks of a Markdown text, as lists of lines."""
    return [body.splitlines() for lang, body in _blocks(text) if lang == "bash"]


def tour_commands(text: str) -> list[str]:
    """The command lines of the first bash block after the tour heading."""
    if TOUR_HEADING not in text:
        raise SystemExit(f"{README}: no {TOUR_HEADING!r} section")
    blocks = code_blocks(text.split(TOUR_HEADING, 1)[1])
    if not blocks:
        raise SystemExit(f"{README}: the tour section has no ```bash block")
    return _lines("\n".join(blocks[0]))


def setup_command(text: str) -> str:
    """The README's first set-up line (the first line of its first bash block)."""
    return code_blocks(text)[0][0]


def steps(text: str, source: str) -> list[Step]:
    """Every command of a page in order: bash lines and Python blocks; for the README, all
    but its first (set-up) block."""
    blocks = _blocks(text)
    if source == "README.md":
        blocks = blocks[1:]
    out: list[Step] = []
    for lang, body in blocks:
        if lang == "bash":
            out += [Step("bash", line, source) for line in _lines(body)]
        else:
            out.append(Step("python", body, source))
    return out


def shortened(command: str, *, quick: bool, guide: bool) -> str:
    """A bash line as it is run: a sweep with QUICK_SWEEP (--quick, or a guide's), a guide's
    run or compare with SHORT_BUDGET; trailing comments kept."""
    head, sep, comment = command.partition("  #")
    body = head.rstrip()
    parts = [p.strip() for p in body.split("&&")]
    for i, part in enumerate(parts):
        if part.startswith("fwa-mj sweep") and (quick or guide) and "--sample" not in part:
            parts[i] = part + QUICK_SWEEP
        elif guide and part.startswith(("fwa-mj run", "fwa-mj compare")) \
                and "duration_s" not in part and "--from-manifest" not in part:
            parts[i] = part + SHORT_BUDGET
    if parts == [p.strip() for p in body.split("&&")]:
        return command  # nothing to shorten: the line exactly as written
    return " && ".join(parts) + (f"  #{comment}" if sep else "")


def expected_exit(step: Step) -> int:
    """0, or the code a bash line's comment says it ends with ('(exit N)')."""
    found = re.search(r"\(exit (\d+)\)", step.text.partition("  #")[2]) \
        if step.kind == "bash" else None
    return int(found.group(1)) if found else 0


def run(step: Step, cwd: Path) -> tuple[bool, float, str]:
    """(held, wall s, stderr tail) of one step in cwd."""
    t0 = time.monotonic()
    env = dict(os.environ)
    if step.kind == "python":
        argv = [sys.executable, "-c", step.text]
    else:
        argv = ["bash", "-c", step.text]
        if step.text.startswith(VIEW):
            env.pop("DISPLAY", None)
            env.pop("WAYLAND_DISPLAY", None)
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S,
                          env=env)
    if step.kind == "bash" and step.text.startswith(VIEW):
        held = proc.returncode == 1 and NO_DISPLAY_TEXT in proc.stderr
    else:
        held = proc.returncode == expected_exit(step)
    return held, time.monotonic() - t0, f"exit {proc.returncode}: {proc.stderr[-2000:]}"


def _fresh_folder(tmp: str) -> Path:
    work = Path(tmp)
    for name in COPIED:
        shutil.copytree(ROOT / name, work / name)
    return work


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"append{QUICK_SWEEP!r} to the sweep lines")
    ap.add_argument("--setup", action="store_true",
                    help="first run README's set-up line in the checkout")
    ap.add_argument("--guides", action="store_true",
                    help="run the guides' commands (docs/guides/) once, on a short budget")
    ap.add_argument("--page", metavar="NAME.md", help="with --guides: only this guide")
    ap.add_argument("--list", action="store_true", help="print the commands and exit")
    args = ap.parse_args()
    text = README.read_text(encoding="utf-8")
    passes: list[list[Step]]
    if args.guides:
        plan = [Step(s.kind, shortened(s.text, quick=True, guide=True) if s.kind == "bash"
                     else s.text, s.source)
                for page in sorted(GUIDES.glob(args.page or "*.md"))
                for s in steps(page.read_text(encoding="utf-8"), f"docs/guides/{page.name}")]
        passes = [plan]
    else:
        plan = [Step(s.kind, shortened(s.text, quick=args.quick, guide=False)
                     if s.kind == "bash" else s.text, s.source) for s in steps(text,
                                                                                "README.md")]
        if not plan:
            print(f"{README}: no command block after the set-up block", file=sys.stderr)
            return 2
        passes = [plan, plan]
    if args.list:
        print("\n".join(s.label() for s in plan))
        return 0
    if shutil.which("fwa-mj") is None:
        print("fwa-mj is not on PATH: install the package (README's set-up line) first",
              file=sys.stderr)
        return 2
    failed = 0
    if args.setup:
        command = setup_command(text)
        held, wall, err = run(Step("bash", command, "README.md"), ROOT)
        print(f"[setup] {'ok' if held else 'FAILED'} ({wall:.0f} s): {command}")
        if not held:
            print(err, file=sys.stderr)
            failed += 1
    with tempfile.TemporaryDirectory(prefix="fwa-mj-tour-") as tmp:
        work = _fresh_folder(tmp)
        for attempt, plan in enumerate(passes, start=1):
            for step in plan:
                held, wall, err = run(step, work)
                print(f"[{attempt}] {'ok' if held else 'FAILED'} ({wall:.0f} s): "
                      f"{step.label()}", flush=True)
                if not held:
                    print(err, file=sys.stderr)
                    failed += 1
    print(f"{'every command held' if not failed else f'{failed} command(s) failed'}")
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
