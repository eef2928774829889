"""`fwa-mj schema`: print the JSON Schema of the scenario (or sweep) file format."""

from __future__ import annotations

import argparse

from fwa_mj.commands import EXIT_OK, Subcommand


def run(args: argparse.Namespace) -> int:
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


def add_arguments(sc: argparse.ArgumentParser) -> None:
    sc.add_argument("--sweep", action="store_true", help="the sweep file format instead")


COMMAND = Subcommand(
    name="schema", help="print the JSON Schema of the scenario (or sweep) format",
    description="Print a JSON Schema (draft 2020-12) of the scenario file format, generated "
    "from the loader's own specs (types, ranges, units, defaults, descriptions; the registered "
    "plants' and controllers' settings included), for editor completion and checks. "
    "Cross-field checks stay with `fwa-mj validate`.",
    add_arguments=add_arguments, run=run)
