"""`fwa-mj validate`: check scenario and sweep files without flying them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from fwa_mj.cli.common import custom_options, set_option
from fwa_mj.commands import EXIT_BAD_INPUT, EXIT_OK, Subcommand, overrides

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


def run(args: argparse.Namespace) -> int:
    """`fwa-mj validate`: every problem of every file, nothing flown."""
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


def add_arguments(v: argparse.ArgumentParser) -> None:
    from fwa_mj.registry import controllers, plants

    v.add_argument("scenarios", nargs="+", metavar="FILE")
    v.add_argument("--plant", choices=plants(), help="validate for this plant")
    v.add_argument("--controller", choices=controllers(), help="validate for this controller")
    v.add_argument("--allow-code", action="store_true",
                   help="import (without flying) the Python code a file names and check that "
                   "its class implements the controller protocol")
    v.add_argument("--sweep", action="store_true", help="check every FILE as a sweep file")
    custom_options(v)
    set_option(v, "the scenario (of a sweep: its base scenario)")


COMMAND = Subcommand(
    name="validate", help="check scenario and sweep files without flying them",
    description="Check scenario and sweep files; every problem is listed. A file with a "
    "top-level key only sweeps have (" + ", ".join(sorted(SWEEP_KEYS)) + ") is checked as a "
    "sweep, as `fwa-mj sweep` would before flying.",
    add_arguments=add_arguments, run=run)
