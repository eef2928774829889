#!/usr/bin/env python3
"""Regenerate the scenario-format reference in docs/scenario_format.md from the schema.

    python tools/scenario_reference.py          # rewrite the file
    python tools/scenario_reference.py --check  # exit 1 if the file is out of date (tests use it)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fwa_mj.config import Scenario  # noqa: E402
from fwa_mj.schema import describe  # noqa: E402

TARGET = ROOT / "docs" / "scenario_format.md"

HEADER = """# Scenario format reference

Generated from the schema in `fwa_mj/config.py` by `python tools/scenario_reference.py`; a test
fails when this page and the code disagree. Every key is optional unless said otherwise (only
`reference` is required); an omitted key takes the default shown. Units are SI unless the key
name says otherwise (`_deg` keys are degrees, converted at load). A vector key takes a list of
three numbers, or one number meaning the same value on all three axes where the unit column
does not forbid it. Sections written `[kind=...]` are chosen by their `kind:` key; list
sections (`disturbance.force`, `disturbance.torque`, `plant.mujoco.wind.terms`) hold any
number of terms, summed.

| key | default | unit / range | meaning |
|---|---|---|---|
"""


def render() -> str:
    rows = describe(Scenario)
    lines = [HEADER.rstrip("\n")]
    for key, default, unit, doc in rows:
        d = f"`{default}`" if default else ""
        unit, doc = unit.replace("|", "\\|"), doc.replace("|", "\\|")
        lines.append(f"| `{key}` | {d} | {unit} | {doc} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    text = render()
    if args.check:
        if not TARGET.exists() or TARGET.read_text() != text:
            print(f"{TARGET} is out of date: run python tools/scenario_reference.py")
            return 1
        return 0
    TARGET.parent.mkdir(exist_ok=True)
    TARGET.write_text(text)
    print(f"wrote {TARGET}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
