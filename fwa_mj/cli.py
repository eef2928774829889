"""The `fwa-mj` command line: a thin layer over the Python API.

Exit codes: 0 completed, 3 diverged, 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from fwa_mj import __version__, interrupts
from fwa_mj.commands import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    Subcommand,
    overrides,
    set_value,
)
from fwa_mj.outputs import OutputError
from fwa_mj.schema import ConfigError


class _StopFlag:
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

    def __enter__(self) -> _StopFlag:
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


def _notice_cold_kernels(args: argparse.Namespace, plant_kinds: Sequence[str]) -> None:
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


def _show_progress(args: argparse.Namespace) -> bool:
    return (sys.stderr.isatty() or os.environ.get(PROGRESS_ENV) == "1") and not args.quiet


class _Progress:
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


# ------------------------------------------------------------------------------- commands


def _whole(minimum: int) -> Any:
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


_seed = _whole(0)
_positive = _whole(1)


def _wrote(files: Sequence[Path], folder: Path | None) -> str:
    """Where the results went, wrapped to 100 columns."""
    import textwrap

    if folder is not None:
        text = (f"wrote {folder}/ ({', '.join(p.name for p in files)}); {folder.parent}/latest "
                f"points there")
    else:
        text = "wrote " + ", ".join(str(p) for p in files)
    return textwrap.fill(text, width=100, initial_indent="  ", subsequent_indent="    ",
                         break_long_words=False, break_on_hyphens=False)


def _out_lock(args: argparse.Namespace) -> Any:
    """The DirLock of an explicit --out (checked to exist), or a no-op context without one."""
    import contextlib

    from fwa_mj.outputs import DirLock, check_output_dir

    if args.out is None:
        return contextlib.nullcontext()
    return DirLock(check_output_dir(Path(args.out), create=False))


def _run_destination(args: argparse.Namespace, label: str, sc: Any, inputs: list[Path],
                     stem: str | None = None) -> Any:
    """Where a run's set goes: a new run folder under runs/ without --out, else its exact
    file names in --out (refused when they exist and not --force)."""
    from fwa_mj.jobs import out_set
    from fwa_mj.outputs import RunFolder

    if args.out is None:
        return RunFolder(Path("runs"), label)
    return out_set(sc, Path(args.out), force=args.force, inputs=inputs, stem=stem)


def cmd_run(args: argparse.Namespace) -> int:
    helper = None
    if not args.no_record:
        # forked first, before the heavy imports and the scenario: the recording stack's
        # imports in the child (~0.7 s of CPU) then overlap this process's start-up as well as
        # its flight, which on the reduced plant is shorter than they are
        # (fwa_mj/recording_helper.py; docs/performance.md, "Start-up imports (session 8)")
        from fwa_mj import recording_helper

        helper = recording_helper.start()
    try:
        return _cmd_run(args, helper)
    finally:
        if helper is not None:  # bad input or an interrupt before the flight: not needed
            helper.end()


def _cmd_run(args: argparse.Namespace, helper: Any) -> int:
    from fwa_mj.jobs import fly_and_write
    from fwa_mj.manifest import scenario_from_manifest
    from fwa_mj.outputs import RunFolder, run_stem
    from fwa_mj.scenario import find_scenario, load_scenario, scenario_from_dict, scenario_to_dict

    scenario_path: Path | None
    if args.from_manifest:
        sc = scenario_from_manifest(Path(args.from_manifest), verify=not args.ignore_hashes)
        ov = overrides(args)
        if ov:
            sc = scenario_from_dict(scenario_to_dict(sc), args.from_manifest, ov)
        scenario_path = None
        inputs = [Path(args.from_manifest)]
    else:
        scenario_path = find_scenario(args.scenario)
        sc = load_scenario(scenario_path, overrides(args))
        inputs = [scenario_path]
    _guard(args, [sc], str(inputs[0]))
    _notice_cold_kernels(args, [sc.plant.kind])
    progress = _Progress(f"{sc.name} ({sc.plant.kind}, {sc.controller.kind})",
                         enabled=_show_progress(args))
    label = run_stem(sc.name, sc.plant.kind, sc.controller.kind)
    with _out_lock(args), _StopFlag() as stop:
        dest = _run_destination(args, label, sc, inputs)
        res, metrics, files = fly_and_write(sc, dest, scenario_path=scenario_path,
                                            inputs=inputs, record=not args.no_record,
                                            progress=progress, stop=stop, helper=helper)
    progress.done()
    if not args.quiet:
        from fwa_mj.summary import summary_table

        print(summary_table(metrics, end_to_end_s=process_age_s()))
        print(_wrote(files.all(), dest.folder if isinstance(dest, RunFolder) else None))
    return _signalled(stop, _exit_code(res))


def _signalled(stop: _StopFlag, code: int) -> int:
    """A signal that came after the flight, while the results were written: they were
    written completely, and the command still ends as interrupted."""
    if stop.set and code != EXIT_INTERRUPTED:
        print("fwa-mj: interrupted while the results were written; they were written "
              "completely", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


def _guard(args: argparse.Namespace, scenarios: Sequence[Any], source: str, *,
           at_once: int = 1) -> None:
    """Before anything flies (README "Security"): code named by a scenario needs
    --allow-code; the runs' histories must fit the memory limit unless --no-limits."""
    from fwa_mj.security import check_memory, default_memory_limit, require_code_allowed

    # a class named on the command line itself (--entry) is the user's own choice of code
    consent = bool(args.allow_code or getattr(args, "entry", None))
    require_code_allowed(scenarios, source, allow_code=consent)
    check_memory(scenarios, source, at_once=at_once,
                 limit_bytes=None if args.no_limits else default_memory_limit())


def _security_options(p: argparse.ArgumentParser) -> None:
    """--allow-code and --no-limits: the command line's say over what a file may do."""
    p.add_argument("--allow-code", action="store_true",
                   help="let the scenario import and run the Python code it names "
                   "(controller.entry); a scenario file from someone else is like a script")
    p.add_argument("--no-limits", action="store_true",
                   help="lift the resource limits: history memory (half the RAM, at most "
                   "8 GB), workers <= CPUs, --seeds <= 1000, sweep samples <= 100000")


def _exit_code(res: Any) -> int:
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


#: top-level keys only a sweep file has: a file with any of them is checked as a sweep
SWEEP_KEYS = frozenset({"scenario", "samples", "parameters", "success_rmse_m", "worst",
                        "overrides"})


def _is_sweep(path: Path, flagged: bool) -> bool:
    """A sweep file: --sweep said so, or its top level has a key only sweeps have."""
    from fwa_mj.scenario import read_yaml

    if flagged:
        return True
    try:
        data = read_yaml(path)
    except Exception:  # unreadable: the scenario loader reports why
        return False
    return bool(SWEEP_KEYS & set(data))


def cmd_validate(args: argparse.Namespace) -> int:
    from fwa_mj.scenario import ConfigError, find_scenario, load_scenario
    from fwa_mj.sweep import load_sweep

    bad = 0
    for name in args.scenarios:
        path = find_scenario(name)
        try:
            if _is_sweep(path, args.sweep):
                study = load_sweep(path, overrides=overrides(args))
                print(f"{path}: ok (sweep {study.name}: {study.total} samples of "
                      f"{study.scenario_path}, {len(study.params)} parameters, plant "
                      f"{study.base.plant.kind}, controller {study.base.controller.kind})")
                continue
            sc = load_scenario(path, overrides(args))
        except ConfigError as exc:
            print(exc, file=sys.stderr)
            bad += 1
            continue
        print(f"{path}: ok ({sc.name}: {sc.reference.__class__.__name__}, "
              f"{sc.duration_s:g} s, plant {sc.plant.kind}, controller {sc.controller.kind})")
        bad += _validate_code(args, path, sc)
    return EXIT_BAD_INPUT if bad else EXIT_OK


def _validate_code(args: argparse.Namespace, path: Path, sc: Any) -> int:
    """Say which code a file would run; with --allow-code import it (without flying) and
    check the class. Returns 1 when that check fails."""
    from fwa_mj.security import ALLOW_FLAG, inspect_code, scenario_code

    refs = scenario_code(sc)
    for ref in refs:
        print(f"  {ref.key}: runs Python code {ref.code!r}"
              + ("" if args.allow_code else f" (not imported; `run` needs {ALLOW_FLAG}, "
                 f"`validate {ALLOW_FLAG}` imports and checks it)"))
    if not refs or not args.allow_code:
        return 0
    issues = inspect_code(sc)
    for issue in issues:
        print(f"{path}: {issue}", file=sys.stderr)
    if not issues:
        print("  imported: the class exists and implements the controller protocol")
    return 1 if issues else 0


def _names(options: Sequence[str]) -> Any:
    """argparse type: a comma-separated list of names from `options` (order kept, no repeats)."""

    def parse(text: str) -> list[str]:
        names = [n.strip() for n in text.split(",") if n.strip()]
        bad = [n for n in names if n not in options]
        if bad or not names:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of "
                                             f"{', '.join(options)}, got {text!r}")
        return list(dict.fromkeys(names))

    return parse


def cmd_compare(args: argparse.Namespace) -> int:
    from fwa_mj.compare import default_controllers, default_plants, plan_compare, run_compare
    from fwa_mj.scenario import find_scenario
    from fwa_mj.security import MAX_SEEDS, check_count

    if args.seeds is not None and not args.no_limits:
        check_count(args.seeds, MAX_SEEDS, "seeds", "--seeds")
    path = find_scenario(args.scenario)
    ov = overrides(args)
    plan = plan_compare(path, args.controllers or default_controllers(),
                        args.plants or default_plants(), args.seeds, variants=args.variants,
                        overrides=ov)
    _guard(args, [run.scenario for run in plan], str(path))
    _notice_cold_kernels(args, [run.scenario.plant.kind for run in plan])
    tty = _show_progress(args)
    with _StopFlag() as stop:
        result = run_compare(path, Path(args.out) if args.out is not None else None,
                             controllers=args.controllers, plants=args.plants,
                             seeds=args.seeds, variants=args.variants, force=args.force,
                             record=not args.no_record, overrides=ov, stop=stop,
                             progress=lambda label: _Progress(label, enabled=tty))
    if not args.quiet or result.interrupted:
        print(result.markdown)
    if not args.quiet:
        print(_wrote(result.files + result.run_files, result.folder))
    if result.interrupted:
        print("fwa-mj: compare interrupted: the table was not written", file=sys.stderr)
        return EXIT_INTERRUPTED
    return _signalled(stop, EXIT_DIVERGED if result.any_diverged else EXIT_OK)


def cmd_sweep(args: argparse.Namespace) -> int:
    from fwa_mj.outputs import check_output_dir, point_latest
    from fwa_mj.security import (
        MAX_SWEEP_SAMPLES,
        check_count,
        check_workers,
        default_memory_limit,
        study_scenarios,
    )
    from fwa_mj.sweep import ProgressBar, fly_sample, load_sweep, run_sweep, summary_markdown
    from fwa_mj.sweep.execute import new_sweep_folder, newest_sweep_folder

    study = load_sweep(Path(args.sweep), overrides=overrides(args), samples=args.samples)
    if not args.no_limits:
        check_workers(args.workers)
        check_count(study.total, MAX_SWEEP_SAMPLES, "samples in a sweep", str(args.sweep))
    _guard(args, study_scenarios(study), str(args.sweep),
           at_once=1 if args.sample is not None else (args.workers or 1))
    _notice_cold_kernels(args, [s.plant.kind for s in study_scenarios(study)])
    if args.sample is not None:
        if args.resume or args.scheduler:
            raise OutputError("--sample flies one sample alone: drop --resume and --scheduler")
        progress = _Progress(f"{study.name} sample {args.sample}",
                             enabled=_show_progress(args))
        with _StopFlag() as stop:
            res, metrics, files, values = fly_sample(
                study, args.sample, Path(args.out) if args.out is not None else None,
                force=args.force, record=not args.no_record, progress=progress, stop=stop)
        progress.done()
        if not args.quiet:
            from fwa_mj.summary import summary_table

            print(summary_table(metrics))
            print("  parameters: " + ", ".join(f"{k} = {v}" for k, v in values.items()))
            print(_wrote(files.all(), None if args.out else files.metrics.parent))
        return _signalled(stop, _exit_code(res))
    runs = Path("runs")
    sets = "".join(f" --set {k}={v}" for k, v in args.set or ())
    if args.out is not None:
        out = check_output_dir(Path(args.out), create=False)
    elif args.resume:  # the newest folder of this sweep under runs/ (docs/design.md, "Outputs")
        found = newest_sweep_folder(runs, study.name)
        if found is None:
            raise OutputError(f"{runs}: no folder of sweep {study.name} to resume "
                              f"({study.name}-sweep-*); pass --out DIR to resume one elsewhere")
        out = found
    else:
        out = new_sweep_folder(runs, study.name)
    sets += f" --samples {args.samples}" if args.samples is not None else ""
    command = f"fwa-mj sweep {args.sweep}{sets} --out {out}"
    bar = ProgressBar(study.name, enabled=not args.quiet)
    with _StopFlag() as stop:
        outcome = run_sweep(study, out, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, force=args.force, progress=bar, stop=stop,
                            command=command, repair=args.repair,
                            memory_limit_bytes=None if args.no_limits else
                            default_memory_limit() // max(1, args.workers or 1))
    bar.done()
    if not outcome.complete or outcome.summary is None:
        again = f"fwa-mj sweep {args.sweep}{sets} --resume" + (
            f" --out {args.out}" if args.out else "")
        print(f"fwa-mj: sweep interrupted: {len(outcome.rows)}/{study.total} samples kept in "
              f"{outcome.files['journal']}; finish with: {again}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if args.out is None:
        point_latest(runs, out)
    if not args.quiet:
        print(summary_markdown(outcome.summary))
        print("wrote " + ", ".join(str(outcome.files[k]) for k in
                                   ("csv", "summary_json", "summary_md", "journal")))
    return _signalled(stop, EXIT_OK)  # failed samples are results, not errors


def _speeds(text: str) -> list[float]:
    try:
        speeds = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated speeds in m/s, got "
                                         f"{text!r}") from None
    if not speeds or not all(math.isfinite(v) and v >= 0 for v in speeds):
        raise argparse.ArgumentTypeError(f"expected finite speeds >= 0 m/s, got {text!r}")
    return speeds


def cmd_trim(args: argparse.Namespace) -> int:
    from fwa_mj.plants.mujoco.trim import trim_report
    from fwa_mj.scenario import find_scenario, load_scenario

    sc = load_scenario(find_scenario(args.scenario), {"plant.kind": "mujoco"})
    if args.envelope:
        return _trim_envelope(sc, args)
    report = trim_report(sc, speed_mps=args.speed, sweep_mps=args.sweep or ())
    print(report.format())
    return EXIT_OK


def _trim_envelope(sc: Any, args: argparse.Namespace) -> int:
    """`fwa-mj trim --envelope`: the flapping aircraft's level-flight envelope (table, JSON,
    PNG; docs/design.md §12)."""
    from fwa_mj.plants.mujoco.envelope import flight_envelope

    env = flight_envelope(sc, args.sweep)
    print(env.format())
    out = Path(args.out) if args.out else Path("runs")
    if args.out and not out.is_dir():
        print(f"fwa-mj trim: --out {args.out}: no such folder", file=sys.stderr)
        return EXIT_BAD_INPUT
    for path in env.write(out):
        print(f"  wrote {path}")
    return EXIT_OK


def cmd_view(args: argparse.Namespace) -> int:
    from fwa_mj.record import view_recording

    return view_recording(Path(args.file))


def _set_option(p: argparse.ArgumentParser, what: str = "the scenario") -> None:
    p.add_argument("--set", action="append", type=set_value, metavar="KEY=VALUE",
                   help=f"set a dotted key of {what}, e.g. --set plant.limits.force_N=[10,10,"
                   f"12]; the value is YAML, checked as in the file (repeatable; a later "
                   f"one wins)")


def _custom_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--entry", metavar="FILE.py:CLASS", help="fly your own controller class "
                   "('file.py:Class', relative to here, or 'package.module:Class'); implies "
                   "--controller custom")
    p.add_argument("--params", metavar="MAPPING", help="controller.params of --entry, as a "
                   "YAML or JSON mapping, e.g. '{wn: 4.0, zeta: 0.9}'")


def cmd_report(args: argparse.Namespace) -> int:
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


def cmd_schema(args: argparse.Namespace) -> int:
    import json

    if args.sweep:
        from fwa_mj.sweep.study import sweep_json_schema

        out = sweep_json_schema()
    else:
        from fwa_mj.config import Scenario
        from fwa_mj.schema import json_schema

        out = json_schema(Scenario, title="fwa-mj scenario file")
    print(json.dumps(out, indent=2))
    return EXIT_OK


def _output_options(p: argparse.ArgumentParser, *, force: bool, record_help: str) -> None:
    """--out, --no-record, --quiet (and --force, unless the command groups it otherwise)."""
    p.add_argument("--out", help="write into this existing folder under the exact file names "
                   "(locked while writing; default: a new folder under runs/)")
    if force:
        p.add_argument("--force", action="store_true", help="overwrite existing results")
    p.add_argument("--no-record", action="store_true", help=record_help)
    p.add_argument("--quiet", action="store_true", help="print nothing on success")


def build_parser() -> argparse.ArgumentParser:
    from fwa_mj.registry import CONTROLLERS, controllers, plants
    from fwa_mj.registry import commands as component_commands

    p = argparse.ArgumentParser(
        prog="fwa-mj", description="MuJoCo validation rig for flapping-wing aircraft "
        "flight controllers. Exit codes: 0 completed, 3 diverged, 2 bad input, 130 interrupted.")
    p.add_argument("--version", action="version", version=f"fwa-mj {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="fly one scenario and write its metrics (and recording)",
                       description="Fly one scenario. Writes <scenario>-<plant>-<controller>"
                       ".metrics.json, .manifest.json and .rrd into a new folder "
                       "runs/<scenario>-<plant>-<controller>-<UTC time>-<token>/ (runs/latest "
                       "points at the newest), or into --out DIR. With no SCENARIO it flies "
                       "the headline scenario paper_spiral_disturbed.")
    r.add_argument("scenario", nargs="?", help="scenario file, or the name of a shipped one")
    r.add_argument("--plant", choices=plants(), help="override plant.kind")
    r.add_argument("--controller", choices=controllers(), help="override controller.kind")
    r.add_argument("--seed", type=_seed, help="override the scenario's seed")
    _custom_options(r)
    _set_option(r)
    _output_options(r, force=True, record_help="skip the Rerun recording")
    r.add_argument("--from-manifest", metavar="FILE",
                   help="fly the resolved scenario of a run's manifest again (its version, "
                   "scenario hash and file hashes checked first)")
    r.add_argument("--ignore-hashes", action="store_true",
                   help="with --from-manifest: fly even when the manifest's version or the "
                   "hashes of the files it flew do not match")
    _security_options(r)
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="check scenario and sweep files without flying them",
                       description="Check scenario and sweep files; every problem is listed. "
                       "A file with a top-level key only sweeps have ("
                       + ", ".join(sorted(SWEEP_KEYS)) + ") is checked as a sweep, as "
                       "`fwa-mj sweep` would before flying.")
    v.add_argument("scenarios", nargs="+", metavar="FILE")
    v.add_argument("--plant", choices=plants(), help="validate for this plant")
    v.add_argument("--controller", choices=controllers(), help="validate for this controller")
    v.add_argument("--allow-code", action="store_true",
                   help="import (without flying) the Python code a file names and check that "
                   "its class implements the controller protocol")
    v.add_argument("--sweep", action="store_true", help="check every FILE as a sweep file")
    _custom_options(v)
    _set_option(v, "the scenario (of a sweep: its base scenario)")
    v.set_defaults(func=cmd_validate)

    tr = sub.add_parser("trim", help="cycle-averaged wing forces in hover and level flight",
                        description="Hold the MuJoCo aircraft of SCENARIO (default: the "
                        "headline scenario) still while its wings flap, and print the "
                        "aerodynamic force and moment averaged over one wingbeat in hover and "
                        "in level flight at the reference's speed, and what is left for the "
                        "actuators to supply against their limits.")
    tr.add_argument("scenario", nargs="?", help="scenario file, or the name of a shipped one")
    tr.add_argument("--speed", type=float, metavar="V",
                    help="level-flight airspeed, m/s (default: the reference's mean speed)")
    tr.add_argument("--sweep", type=_speeds, metavar="V1,V2,...",
                    help="also report these airspeeds, m/s (with --envelope: only these)")
    tr.add_argument("--envelope", action="store_true",
                    help="the flapping aircraft's level-flight envelope over airspeed: least-"
                    "power trim, feasibility, actuator margins, hover verdict; writes "
                    "<scenario>.envelope.json and .png into --out (default runs/)")
    tr.add_argument("--out", help="output folder for --envelope (must exist; default runs/)")
    tr.set_defaults(func=cmd_trim)

    c = sub.add_parser("compare", help="fly a scenario with every controller on every plant "
                       "and tabulate", description="Fly SCENARIO for every combination of "
                       "controller, plant and seed, each an ordinary run writing its own files "
                       "(with --seeds N the file stems end in -seed<k>), then print the table "
                       "and write it as DIR/<scenario>.compare.md and .json. Exit codes: 0 all "
                       "completed, 3 some run diverged, 2 bad input, 130 interrupted.")
    c.add_argument("scenario", nargs="?", help="scenario file, or the name of a shipped one "
                   "(default: paper_spiral_disturbed)")
    c.add_argument("--controllers", type=_names(controllers()),
                   help="comma-separated (default: every registered controller that needs no "
                   "settings of yours: "
                   + ",".join(c.name for c in CONTROLLERS if c.compare_by_default) + ")")
    c.add_argument("--plants", type=_names(plants()),
                   help="comma-separated (default: every registered plant, "
                   + ",".join(plants()) + ")")
    c.add_argument("--seeds", type=_positive, metavar="N",
                   help="fly seeds 0..N-1 and report mean ± std (default: the scenario's seed)")
    c.add_argument("--variants", action="store_true",
                   help="fly every variant a plant declares, as its own row (the MuJoCo plant: "
                   "actuation wrench and flapping)")
    _set_option(c)
    _output_options(c, force=True, record_help="skip the Rerun recordings")
    _security_options(c)
    c.set_defaults(func=cmd_compare)

    s = sub.add_parser("sweep", help="Monte-Carlo / grid study defined in a sweep file",
                       description="Fly every sample of SWEEP.yaml in parallel and write "
                       "DIR/<sweep>.csv (one row per sample), .summary.json/.md and the "
                       "journal .rows.jsonl (kept on Ctrl-C; continue with --resume). "
                       "Exit codes: 0 finished (failed samples are results), 2 bad input, "
                       "130 interrupted.")
    s.add_argument("sweep", metavar="SWEEP.yaml", help="sweep file")
    s.add_argument("--workers", type=_positive, metavar="N",
                   help="local worker processes (default: the number of CPUs; 1 flies "
                   "in-process)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="send the samples to this Dask "
                   "distributed scheduler (tcp://host:8786) instead; needs fwa-mj[dask]")
    _set_option(s, "the base scenario")
    s.add_argument("--samples", type=_whole(1), metavar="N", help="draws per grid cell instead "
                   "of the file's samples (a quick look at a sweep)")
    _output_options(s, force=False, record_help="with --sample: skip the Rerun recording")
    again = s.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue an interrupted sweep from its journal (without --out: "
                       "the newest runs/<sweep>-sweep-*/ folder)")
    again.add_argument("--force", action="store_true",
                       help="discard previous results and start over")
    s.add_argument("--repair", action="store_true",
                   help="with --resume: drop the journal's damaged rows (named by line) and "
                   "fly their samples again")
    s.add_argument("--sample", type=_seed, metavar="K", help="fly sample K alone as a normal "
                   "run with its files (the summary's refly command)")
    _security_options(s)
    s.set_defaults(func=cmd_sweep)

    w = sub.add_parser("view", help="open a run's .rrd recording in the Rerun viewer",
                       description="Open a recording in the Rerun viewer shipped with "
                       "rerun-sdk. Without a display it prints how to open the file instead. "
                       "Exit codes: 0 viewer closed, 1 no viewer could be opened, 2 no such "
                       "file.")
    w.add_argument("file", metavar="FILE.rrd", help="recording written by `fwa-mj run`")
    w.set_defaults(func=cmd_view)

    rp = sub.add_parser("report", help="a PNG and a one-page Markdown summary of a run, "
                        "compare table or sweep", description="Write <stem>.report.png and "
                        "<stem>.report.md next to PATH: for a run (its .metrics.json, "
                        ".manifest.json or a folder holding one run) path vs reference, "
                        "errors, attitude, commands with limits and saturation, LESO vs the "
                        "true disturbance (the run is re-flown from its manifest); for a "
                        ".compare.json error bars per controller and plant; for a sweep's "
                        ".summary.json or .csv the outcome against each swept parameter. "
                        "Needs matplotlib (the figures extra). Exit codes: 0 written, 2 bad "
                        "input.")
    rp.add_argument("path", metavar="RUN_DIR_OR_METRICS",
                    help="a run's metrics or manifest file, a folder holding one run, a "
                    "compare JSON, a sweep summary or CSV")
    rp.add_argument("--quiet", action="store_true", help="print nothing on success")
    rp.add_argument("--allow-code", action="store_true",
                    help="re-fly a run whose manifest names Python code (a custom controller)")
    rp.set_defaults(func=cmd_report)

    sc = sub.add_parser("schema", help="print the JSON Schema of the scenario (or sweep) format",
                        description="Print a JSON Schema (draft 2020-12) of the scenario file "
                        "format, generated from the loader's own specs (types, ranges, units, "
                        "defaults, descriptions; the registered plants' and controllers' "
                        "settings included), for editor completion and checks. Cross-field "
                        "checks stay with `fwa-mj validate`.")
    sc.add_argument("--sweep", action="store_true", help="the sweep file format instead")
    sc.set_defaults(func=cmd_schema)

    for command in component_commands():
        _add_command(sub, command)
    return p


def _add_command(sub: Any, command: Subcommand) -> None:
    """A component's declared command as a subcommand (fwa_mj/commands.py)."""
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
        if getattr(args, "no_limits", False):  # the model check's size limits too (load time)
            from fwa_mj.plants.mujoco.model_check import NO_LIMITS_ENV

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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
