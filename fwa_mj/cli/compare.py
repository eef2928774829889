"""`fwa-mj compare`: fly a scenario with every controller on every plant (and seed) and
tabulate."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fwa_mj.cli.common import (
    Progress,
    StopFlag,
    explain_waits,
    guard,
    names,
    notice_cold_kernels,
    output_options,
    positive,
    security_options,
    set_option,
    show_progress,
    signalled,
    wrote,
)
from fwa_mj.commands import EXIT_DIVERGED, EXIT_INTERRUPTED, EXIT_OK, Subcommand, overrides


def run(args: argparse.Namespace) -> int:
    """`fwa-mj compare`: the runs, each written as `fwa-mj run` writes one, then the table."""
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
    guard(args, [planned.scenario for planned in plan], str(path))
    notice_cold_kernels(args, [planned.scenario.plant.kind for planned in plan])
    explain_waits(args)
    tty = show_progress(args)
    with StopFlag() as stop:
        result = run_compare(path, Path(args.out) if args.out is not None else None,
                             controllers=args.controllers, plants=args.plants,
                             seeds=args.seeds, variants=args.variants, force=args.force,
                             record=not args.no_record, overrides=ov, stop=stop,
                             progress=lambda label: Progress(label, enabled=tty))
    if not args.quiet or result.interrupted:
        print(result.markdown)
    if not args.quiet:
        print(wrote(result.files + result.run_files, result.folder))
    if result.interrupted:
        print("fwa-mj: compare interrupted: the table was not written", file=sys.stderr)
        return EXIT_INTERRUPTED
    return signalled(stop, EXIT_DIVERGED if result.any_diverged else EXIT_OK)


def add_arguments(c: argparse.ArgumentParser) -> None:
    from fwa_mj.registry import CONTROLLERS, controllers, plants

    c.add_argument("scenario", nargs="?", help="scenario file, or the name of a shipped one "
                   "(default: paper_spiral_disturbed)")
    c.add_argument("--controllers", type=names(controllers()),
                   help="comma-separated (default: every registered controller that needs no "
                   "settings of yours: "
                   + ",".join(c.name for c in CONTROLLERS if c.compare_by_default) + ")")
    c.add_argument("--plants", type=names(plants()),
                   help="comma-separated (default: every registered plant, "
                   + ",".join(plants()) + ")")
    c.add_argument("--seeds", type=positive, metavar="N",
                   help="fly seeds 0..N-1 and report mean ± std (default: the scenario's seed)")
    c.add_argument("--variants", action="store_true",
                   help="fly every variant a plant declares, as its own row (the MuJoCo plant: "
                   "actuation wrench and flapping)")
    set_option(c)
    output_options(c, force=True, record_help="skip the Rerun recordings")
    security_options(c)


COMMAND = Subcommand(
    name="compare", help="fly a scenario with every controller on every plant and tabulate",
    description="Fly SCENARIO for every combination of controller, plant and seed, each an "
    "ordinary run writing its own files (with --seeds N the file stems end in -seed<k>), then "
    "print the table and write it as DIR/<scenario>.compare.md and .json. A combination whose "
    "plant cannot take the controller's output (e.g. the ornithopter autopilot's actuator "
    "commands on the reduced plant) is left out and listed under the table; none left is bad "
    "input. Exit codes: 0 all completed, 3 some run diverged, 2 bad input, 130 interrupted.",
    add_arguments=add_arguments, run=run)
