"""`fwa-mj run`: fly one scenario (or a manifest's again) and write its metrics, manifest and
recording."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fwa_mj.cli.common import (
    Progress,
    StopFlag,
    custom_options,
    exit_code,
    guard,
    nonnegative,
    notice_cold_kernels,
    out_lock,
    output_options,
    process_age_s,
    security_options,
    set_option,
    show_progress,
    signalled,
    wrote,
)
from fwa_mj.commands import Subcommand, overrides


def add_arguments(r: argparse.ArgumentParser) -> None:
    from fwa_mj.registry import controllers, plants

    r.add_argument("scenario", nargs="?", help="scenario file, or the name of a shipped one")
    r.add_argument("--plant", choices=plants(), help="override plant.kind")
    r.add_argument("--controller", choices=controllers(), help="override controller.kind")
    r.add_argument("--seed", type=nonnegative, help="override the scenario's seed")
    custom_options(r)
    set_option(r)
    output_options(r, force=True, record_help="skip the Rerun recording")
    r.add_argument("--from-manifest", metavar="FILE",
                   help="fly the resolved scenario of a run's manifest again (its version, "
                   "scenario hash and file hashes checked first)")
    r.add_argument("--ignore-hashes", action="store_true",
                   help="with --from-manifest: fly even when the manifest's version or the "
                   "hashes of the files it flew do not match")
    security_options(r)


def run(args: argparse.Namespace) -> int:
    """`fwa-mj run`: fly one scenario and write its set (docs/design.md, "Outputs")."""
    helper = None
    if not args.no_record:
        # forked first, before the heavy imports and the scenario: the recording stack's
        # imports in the child (~0.7 s of CPU) then overlap this process's start-up as well as
        # its flight, which on the reduced plant is shorter than they are
        # (fwa_mj/recording_helper.py; docs/performance.md, "Start-up imports (session 8)")
        from fwa_mj import recording_helper

        helper = recording_helper.start()
    try:
        return _fly(args, helper)
    finally:
        if helper is not None:  # bad input or an interrupt before the flight: not needed
            helper.end()


def _fly(args: argparse.Namespace, helper: Any) -> int:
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
    guard(args, [sc], str(inputs[0]))
    notice_cold_kernels(args, [sc.plant.kind])
    progress = Progress(f"{sc.name} ({sc.plant.kind}, {sc.controller.kind})",
                        enabled=show_progress(args))
    label = run_stem(sc.name, sc.plant.kind, sc.controller.kind)
    with out_lock(args), StopFlag() as stop:
        dest = _run_destination(args, label, sc, inputs)
        res, metrics, files = fly_and_write(sc, dest, scenario_path=scenario_path,
                                            inputs=inputs, record=not args.no_record,
                                            progress=progress, stop=stop, helper=helper)
    progress.done()
    if not args.quiet:
        from fwa_mj.summary import summary_table

        print(summary_table(metrics, end_to_end_s=process_age_s()))
        print(wrote(files.all(), dest.folder if isinstance(dest, RunFolder) else None))
    return signalled(stop, exit_code(res))


def _run_destination(args: argparse.Namespace, label: str, sc: Any, inputs: list[Path],
                     stem: str | None = None) -> Any:
    """Where a run's set goes: a new run folder under runs/ without --out, else its exact
    file names in --out (refused when they exist and not --force)."""
    from fwa_mj.jobs import out_set
    from fwa_mj.outputs import RunFolder

    if args.out is None:
        return RunFolder(Path("runs"), label)
    return out_set(sc, Path(args.out), force=args.force, inputs=inputs, stem=stem)


COMMAND = Subcommand(
    name="run", help="fly one scenario and write its metrics (and recording)",
    description="Fly one scenario. Writes <scenario>-<plant>-<controller>.metrics.json, "
    ".manifest.json and .rrd into a new folder runs/<scenario>-<plant>-<controller>-<UTC "
    "time>-<token>/ (runs/latest points at the newest), or into --out DIR. With no SCENARIO it "
    "flies the headline scenario paper_spiral_disturbed.",
    add_arguments=add_arguments, run=run)
