"""`fwa-mj sweep`: a Monte-Carlo or grid study defined in a sweep file, flown in parallel and
journalled (continued with --resume)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fwa_mj.cli.common import (
    Progress,
    StopFlag,
    exit_code,
    guard,
    nonnegative,
    notice_cold_kernels,
    output_options,
    positive,
    security_options,
    set_option,
    show_progress,
    signalled,
    whole,
    wrote,
)
from fwa_mj.commands import EXIT_INTERRUPTED, EXIT_OK, Subcommand, overrides
from fwa_mj.outputs import OutputError


def run(args: argparse.Namespace) -> int:
    """`fwa-mj sweep`: every sample (or --sample K alone, as a run)."""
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
    guard(args, study_scenarios(study), str(args.sweep),
          at_once=1 if args.sample is not None else (args.workers or 1))
    notice_cold_kernels(args, [s.plant.kind for s in study_scenarios(study)])
    if args.sample is not None:
        if args.resume or args.scheduler:
            raise OutputError("--sample flies one sample alone: drop --resume and --scheduler")
        progress = Progress(f"{study.name} sample {args.sample}",
                            enabled=show_progress(args))
        with StopFlag() as stop:
            res, metrics, files, values = fly_sample(
                study, args.sample, Path(args.out) if args.out is not None else None,
                force=args.force, record=not args.no_record, progress=progress, stop=stop)
        progress.done()
        if not args.quiet:
            from fwa_mj.summary import summary_table

            print(summary_table(metrics))
            print("  parameters: " + ", ".join(f"{k} = {v}" for k, v in values.items()))
            print(wrote(files.all(), None if args.out else files.metrics.parent))
        return signalled(stop, exit_code(res))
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
    with StopFlag() as stop:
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
    return signalled(stop, EXIT_OK)  # failed samples are results, not errors


def add_arguments(s: argparse.ArgumentParser) -> None:
    s.add_argument("sweep", metavar="SWEEP.yaml", help="sweep file")
    s.add_argument("--workers", type=positive, metavar="N",
                   help="local worker processes (default: the number of CPUs; 1 flies "
                   "in-process)")
    s.add_argument("--scheduler", metavar="ADDRESS", help="send the samples to this Dask "
                   "distributed scheduler (tcp://host:8786) instead; needs fwa-mj[dask]")
    set_option(s, "the base scenario")
    s.add_argument("--samples", type=whole(1), metavar="N", help="draws per grid cell instead "
                   "of the file's samples (a quick look at a sweep)")
    output_options(s, force=False, record_help="with --sample: skip the Rerun recording")
    again = s.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue an interrupted sweep from its journal (without --out: "
                       "the newest runs/<sweep>-sweep-*/ folder)")
    again.add_argument("--force", action="store_true",
                       help="discard previous results and start over")
    s.add_argument("--repair", action="store_true",
                   help="with --resume: drop the journal's damaged rows (named by line) and "
                   "fly their samples again")
    s.add_argument("--sample", type=nonnegative, metavar="K", help="fly sample K alone as a "
                   "normal run with its files (the summary's refly command)")
    security_options(s)


COMMAND = Subcommand(
    name="sweep", help="Monte-Carlo / grid study defined in a sweep file",
    description="Fly every sample of SWEEP.yaml in parallel and write DIR/<sweep>.csv (one "
    "row per sample), .summary.json/.md and the journal .rows.jsonl (kept on Ctrl-C; continue "
    "with --resume). Exit codes: 0 finished (failed samples are results), 2 bad input, 130 "
    "interrupted.",
    add_arguments=add_arguments, run=run)
