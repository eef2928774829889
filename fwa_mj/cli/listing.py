"""`fwa-mj list`: what can be flown: the shipped scenarios and sweeps, and the registered
plants, controllers and estimators (the built-ins and any an installed package registers)."""

from __future__ import annotations

import argparse
import textwrap
from collections.abc import Iterable
from pathlib import Path

from fwa_mj.commands import EXIT_OK, Subcommand

KINDS = ("scenarios", "plants", "controllers", "estimators")


def shipped_scenarios() -> list[tuple[str, str]]:
    """(name as `fwa-mj run` takes it, description) of every shipped scenario and sweep file,
    read from the files themselves (a file that does not read is listed with the reason)."""
    from fwa_mj.paths import scenarios_dir
    from fwa_mj.scenario import read_yaml

    root = scenarios_dir()
    out: list[tuple[str, str]] = []
    for path in sorted(root.rglob("*.yaml"), key=lambda p: (len(p.parts), str(p))):
        rel = path.relative_to(root)
        name = str(rel.with_suffix("")) if rel.parent == Path() else f"scenarios/{rel}"
        try:
            data = read_yaml(path)
            text = str(data.get("description", "")).strip() if isinstance(data, dict) else ""
        except Exception as exc:  # noqa: BLE001 - listed with the reason, not fatal
            text = f"(cannot be read: {exc})"
        out.append((name, " ".join(text.split())))
    return out


def components(kind: str) -> list[tuple[str, str]]:
    """(name, one-line doc) of the registered components of `kind`."""
    from fwa_mj import registry

    found: Iterable[registry.PlantComponent | registry.ControllerComponent
                    | registry.EstimatorComponent]
    if kind == "plants":
        found = registry.PLANTS
    elif kind == "controllers":
        found = registry.CONTROLLERS
    else:
        found = registry.ESTIMATORS
    return [(c.name, " ".join(str(c.doc).split())) for c in found]


def _table(title: str, rows: Iterable[tuple[str, str]]) -> str:
    rows = list(rows)
    width = max((len(n) for n, _ in rows), default=0) + 2
    lines = [f"{title}:"]
    for name, doc in rows:
        wrapped = textwrap.wrap(doc, width=max(40, 100 - width - 2)) or [""]
        lines.append(f"  {name:<{width}}{wrapped[0]}")
        lines += [f"  {'':<{width}}{more}" for more in wrapped[1:]]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    kinds = [args.kind] if args.kind else list(KINDS)
    parts = [_table(kind, shipped_scenarios() if kind == "scenarios" else components(kind))
             for kind in kinds]
    print("\n\n".join(parts))
    return EXIT_OK


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("kind", nargs="?", choices=KINDS, help="list only these (default: all)")


COMMAND = Subcommand(
    name="list", help="the shipped scenarios and the registered plants, controllers, estimators",
    description="List what can be flown: the shipped scenarios and sweeps (by the name `fwa-mj "
    "run` takes, with their description) and the registered plants, controllers and "
    "estimators (the built-ins and those an installed package registers).",
    add_arguments=add_arguments, run=run)
