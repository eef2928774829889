"""The MuJoCo plant's own command, `fwa-mj trim` (declared in the plant's registration, added
to the command line by the CLI): the cycle-averaged wing forces in hover and level flight, or
with --envelope the flapping aircraft's level-flight envelope (docs/design.md §12)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from fwa_mj.commands import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    Subcommand,
    refuse_unused,
    scenario_from_args,
)

__all__ = ["TRIM"]


def _airspeed(text: str, *, hover: bool = True) -> float:
    """One airspeed, m/s: finite, 0 (hover, when `hover`; else > 0) to MAX_AIRSPEED_MPS."""
    from fwa_mj.plants.mujoco.config import MAX_AIRSPEED_MPS

    low = ">= 0" if hover else "> 0"
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and (v >= 0 if hover else v > 0) and v <= MAX_AIRSPEED_MPS):
        raise argparse.ArgumentTypeError(f"expected an airspeed in m/s {low} and <= "
                                         f"{MAX_AIRSPEED_MPS:g}, got {text!r}")
    return v


def _speed(text: str) -> float:
    """--speed: a level-flight airspeed (> 0; hover is always reported)."""
    return _airspeed(text, hover=False)


def _speeds(text: str) -> list[float]:
    """--sweep: comma-separated airspeeds, each as :func:`_airspeed`."""
    parts = [v for v in text.split(",") if v.strip()]
    if not parts:
        raise argparse.ArgumentTypeError(f"expected comma-separated speeds in m/s, got "
                                         f"{text!r}")
    return [_airspeed(v) for v in parts]


def _trim_arguments(tr: argparse.ArgumentParser) -> None:
    tr.add_argument("scenario", nargs="?", help="scenario file, or the name of a shipped one")
    tr.add_argument("--speed", type=_speed, metavar="V",
                    help="level-flight airspeed, m/s (default: the reference's mean speed)")
    tr.add_argument("--sweep", type=_speeds, metavar="V1,V2,...",
                    help="also report these airspeeds, m/s (with --envelope: only these)")
    tr.add_argument("--envelope", action="store_true",
                    help="the flapping aircraft's level-flight envelope over airspeed, body "
                    "pitch free: least-power trim, feasibility, actuator margins, climb rate "
                    "left, tightest turn, hover verdict; writes <scenario>.envelope.json and "
                    "the power curve .envelope.png into --out (default runs/; "
                    "docs/aero_database.md)")
    tr.add_argument("--out", help="output folder for --envelope (must exist; default runs/)")


def _trim(args: argparse.Namespace) -> int:
    from fwa_mj.plants.mujoco.analysis.trim import trim_report

    refuse_unused([("--out", args.out is not None and not args.envelope, "--envelope"),
                   ("--speed", args.speed is not None and args.envelope,
                    "the hover and level-flight report (--envelope flies --sweep's speeds)")])
    sc = scenario_from_args(args, fixed={"plant.kind": "mujoco"})
    if args.envelope:
        return _trim_envelope(sc, args)
    report = trim_report(sc, speed_mps=args.speed, sweep_mps=args.sweep or ())
    print(report.format())
    return EXIT_OK


def _trim_envelope(sc: Any, args: argparse.Namespace) -> int:
    """`fwa-mj trim --envelope`: the flapping aircraft's level-flight envelope (table, JSON,
    PNG; docs/aero_database.md)."""
    from fwa_mj.outputs import write_error
    from fwa_mj.plants.mujoco.analysis.envelope import flight_envelope

    env = flight_envelope(sc, args.sweep)
    print(env.format())
    out = Path(args.out) if args.out else Path("runs")
    if args.out and not out.is_dir():
        print(f"fwa-mj trim: --out {args.out}: no such folder", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        written = env.write(out)  # each file whole or not at all (fwa_mj/outputs.py)
    except OSError as exc:
        raise write_error(Path(exc.filename or out), exc) from exc
    for path in written:
        print(f"  wrote {path}")
    return EXIT_OK


TRIM = Subcommand(
    name="trim", help="cycle-averaged wing forces in hover and level flight",
    description="Hold the MuJoCo aircraft of SCENARIO (default: the headline scenario) still "
    "while its wings flap, and print the aerodynamic force and moment averaged over one "
    "wingbeat in hover and in level flight at the reference's speed, and what is left for the "
    "actuators to supply against their limits.",
    add_arguments=_trim_arguments, run=_trim)
