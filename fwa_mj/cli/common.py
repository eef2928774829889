"""What several commands of the `fwa-mj` command line share.

The flight commands' options (scenario overrides: --set, --entry/--params; outputs: --out,
--force, --no-record, --quiet; security: --allow-code, --no-limits) and the argparse types
behind them; the lock of an explicit --out; the stop flag Ctrl-C and SIGTERM set; the progress
line; the cold-kernel notice; the checks before anything flies; and how a run's status becomes
an exit code. The overrides themselves are read by :func:`fwa_mj.commands.overrides`, below the
command line, so that a component's own command reads them the same way.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from fwa_mj import interrupts
from fwa_mj.commands import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    set_value,
)

__all__ = ["StopFlag", "PROGRESS_ENV", "notice_cold_kernels", "show_progress", "Progress",
           "process_age_s", "whole", "nonnegative", "positive", "names", "wrote", "out_lock",
           "signalled", "guard", "exit_code", "set_option", "custom_options", "output_options",
           "security_options"]

# ------------------------------------------------------------------ signals and progress


class StopFlag:
    """Set by SIGINT/SIGTERM; the runner polls it and ends the run as interrupted. Outside
    it, SIGTERM acts as Ctrl-C from the start (imports, start-up, writing): a
    KeyboardInterrupt that main() turns into exit 130 (fwa_mj/interrupts.py; docs/design.md,
    "Outputs")."""

    def __init__(self) -> None:
        self.set = False
        self._old: dict[int, Any] = {}

    def __call__(self) -> bool:
        return self.set

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        interrupts.note()
        if self.set:  # a second Ctrl-C: stop at once
            raise KeyboardInterrupt
        self.set = True

    def __enter__(self) -> StopFlag:
        # a signal whose KeyboardInterrupt some C code swallowed during start-up still stops
        # this flight before its first period
        self.set = interrupts.received()
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


#: set to 1 to get the flight's progress line on stderr when it is not a terminal
PROGRESS_ENV = "FWA_MJ_PROGRESS"


def notice_cold_kernels(args: argparse.Namespace, plant_kinds: Sequence[str]) -> None:
    """Say on stderr (unless --quiet) that the first flight will compile the kernels, when
    this version has not compiled them for one of these plants on this machine yet: the
    first run would otherwise sit silent for 10-20 s."""
    from fwa_mj._jit import cache_is_warm

    if getattr(args, "quiet", False):
        return
    cold = sorted({k for k in plant_kinds if not cache_is_warm(k)})
    if cold:
        print(f"fwa-mj: compiling the rig's kernels for the {' and '.join(cold)} plant on this "
              "machine, once per fwa-mj version (about 10-20 s; later runs load them)",
              file=sys.stderr, flush=True)


def show_progress(args: argparse.Namespace) -> bool:
    return (sys.stderr.isatty() or os.environ.get(PROGRESS_ENV) == "1") and not args.quiet


class Progress:
    """A one-line progress indicator on stderr with the time left (only on a terminal,
    or when forced by FWA_MJ_PROGRESS=1; silent otherwise so logs stay clean)."""

    def __init__(self, label: str, enabled: bool):
        self.label, self.enabled = label, enabled
        self.t0 = time.perf_counter()

    def __call__(self, t: float, total: float) -> None:
        if not self.enabled:
            return
        wall = time.perf_counter() - self.t0
        left = wall / t * (total - t) if t > 0 else 0.0
        pct = 100.0 * t / total
        sys.stderr.write(f"\r{self.label}: {t:6.1f}/{total:.1f} s simulated ({pct:5.1f} %), "
                         f"{left:5.1f} s left ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 78 + "\r")
            sys.stderr.flush()


def process_age_s() -> float | None:
    """Seconds since this process started (interpreter start-up included; Linux:
    /proc/self/stat, 10 ms resolution); elsewhere since the `fwa-mj` script's first line, or
    None outside it."""
    try:
        with open("/proc/self/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - int(fields[19]) / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError, AttributeError):
        entry = sys.modules.get("fwa_mj._entry")  # elsewhere: since the console script began
        started = getattr(entry, "STARTED_S", None)
        return None if started is None else time.perf_counter() - started


# ------------------------------------------------------------------ argparse types and options


def whole(minimum: int) -> Any:
    """argparse type: a whole number >= minimum."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a whole number >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {value}")
        return value

    return parse


nonnegative = whole(0)
positive = whole(1)


def names(options: Sequence[str]) -> Any:
    """argparse type: a comma-separated list of names from `options` (order kept, no repeats)."""

    def parse(text: str) -> list[str]:
        chosen = [n.strip() for n in text.split(",") if n.strip()]
        bad = [n for n in chosen if n not in options]
        if bad or not chosen:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of "
                                             f"{', '.join(options)}, got {text!r}")
        return list(dict.fromkeys(chosen))

    return parse


def set_option(p: argparse.ArgumentParser, what: str = "the scenario") -> None:
    """--set KEY=VALUE, repeatable (read by fwa_mj.commands.overrides)."""
    p.add_argument("--set", action="append", type=set_value, metavar="KEY=VALUE",
                   help=f"set a dotted key of {what}, e.g. --set plant.limits.force_N=[10,10,"
                   f"12]; the value is YAML, checked as in the file (repeatable; a later "
                   f"one wins)")


def custom_options(p: argparse.ArgumentParser) -> None:
    """--entry and --params: fly a controller class of the user's own."""
    p.add_argument("--entry", metavar="FILE.py:CLASS", help="fly your own controller class "
                   "('file.py:Class', relative to here, or 'package.module:Class'); implies "
                   "--controller custom")
    p.add_argument("--params", metavar="MAPPING", help="controller.params of --entry, as a "
                   "YAML or JSON mapping, e.g. '{wn: 4.0, zeta: 0.9}'")


def output_options(p: argparse.ArgumentParser, *, force: bool, record_help: str) -> None:
    """--out, --no-record, --quiet (and --force, unless the command groups it otherwise)."""
    p.add_argument("--out", help="write into this existing folder under the exact file names "
                   "(locked while writing; default: a new folder under runs/)")
    if force:
        p.add_argument("--force", action="store_true", help="overwrite existing results")
    p.add_argument("--no-record", action="store_true", help=record_help)
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def guard(args: argparse.Namespace, scenarios: Sequence[Any], source: str, *,
          at_once: int = 1) -> None:
    """Before anything flies (README "Security"): code named by a scenario needs
    --allow-code; the runs' histories must fit the memory limit unless --no-limits."""
    from fwa_mj.security import check_memory, default_memory_limit, require_code_allowed

    # a class named on the command line itself (--entry) is the user's own choice of code
    consent = bool(args.allow_code or getattr(args, "entry", None))
    require_code_allowed(scenarios, source, allow_code=consent)
    check_memory(scenarios, source, at_once=at_once,
                 limit_bytes=None if args.no_limits else default_memory_limit())


def security_options(p: argparse.ArgumentParser) -> None:
    """--allow-code and --no-limits: the command line's say over what a file may do."""
    p.add_argument("--allow-code", action="store_true",
                   help="let the scenario import and run the Python code it names "
                   "(controller.entry); a scenario file from someone else is like a script")
    p.add_argument("--no-limits", action="store_true",
                   help="lift the resource limits: history memory (half the RAM, at most "
                   "8 GB), workers <= CPUs, --seeds <= 1000, sweep samples <= 100000")


# ------------------------------------------------------------------ outputs and exit codes


def wrote(files: Sequence[Path], folder: Path | None) -> str:
    """Where the results went, wrapped to 100 columns."""
    import textwrap

    if folder is not None:
        text = (f"wrote {folder}/ ({', '.join(p.name for p in files)}); {folder.parent}/latest "
                f"points there")
    else:
        text = "wrote " + ", ".join(str(p) for p in files)
    return textwrap.fill(text, width=100, initial_indent="  ", subsequent_indent="    ",
                         break_long_words=False, break_on_hyphens=False)


def out_lock(args: argparse.Namespace) -> Any:
    """The DirLock of an explicit --out (checked to exist), or a no-op context without one."""
    import contextlib

    from fwa_mj.outputs import DirLock, check_output_dir

    if args.out is None:
        return contextlib.nullcontext()
    return DirLock(check_output_dir(Path(args.out), create=False))


def signalled(stop: StopFlag, code: int) -> int:
    """A signal that came after the flight, while the results were written: they were
    written completely, and the command still ends as interrupted."""
    if stop.set and code != EXIT_INTERRUPTED:
        print("fwa-mj: interrupted while the results were written; they were written "
              "completely", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


def exit_code(res: Any) -> int:
    """0 completed, 130 interrupted, 2 invalid (its traceback on stderr), 3 diverged."""
    from fwa_mj.sim import ExitStatus

    if res.status is ExitStatus.COMPLETED:
        return EXIT_OK
    if res.status is ExitStatus.INTERRUPTED:
        return EXIT_INTERRUPTED
    if res.status is ExitStatus.INVALID:
        tb = res.extra.get("traceback")
        if tb:
            sys.stderr.write(tb)
        print(f"fwa-mj: {res.reason}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_DIVERGED
