#!/usr/bin/env python3
"""Write docs/reference/scenario.md, every scenario key with its unit, range and default, from
the schema in fwa_mj/config.py (and the components' settings it inlines).

    python tools/scenario_reference.py          # rewrite the page
    python tools/scenario_reference.py --check  # exit 1 if it is out of date (a test uses it)
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # tools/_generated.py
from _generated import ROOT, cell, page_main  # noqa: E402

from fwa_mj.config import Scenario  # noqa: E402
from fwa_mj.schema import describe  # noqa: E402

TARGET = ROOT / "docs" / "reference" / "scenario.md"

HEADER = """# Scenario keys

A scenario is a YAML file (the shipped ones in `scenarios/` are commented examples; the
[scenario guide](../guides/scenarios.md) says how files are read and checked). Every key is
optional unless said otherwise (only `reference` is required); an omitted key takes the
default shown. Units are SI unless the key name says otherwise (`_deg` keys are degrees,
converted at load). A vector key takes a list of three numbers, or one number meaning the
same value on all three axes where the unit column does not forbid it. Sections written
`[kind=...]` are chosen by their `kind:` key; list sections (`disturbance.force`,
`disturbance.torque`, `plant.mujoco.wind.terms`) hold any number of terms, summed.
`fwa-mj schema` writes the same as a JSON Schema for editors.

| key | default | unit / range | meaning |
|---|---|---|---|
"""


def render() -> str:
    lines = [HEADER.rstrip("\n")]
    for key, default, unit, doc in describe(Scenario):
        d = f"`{default}`" if default else ""
        lines.append(f"| `{key}` | {d} | {cell(unit)} | {cell(doc)} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(page_main(TARGET, render, "tools/scenario_reference.py"))
