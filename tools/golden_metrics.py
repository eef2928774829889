"""Golden metrics: today's metrics of every shipped scenario on both plants, stored so that a
refactor can show it changes nothing beyond each case's stated tolerance (tests/golden.py).

    python tools/golden_metrics.py --check            # re-fly every case, list differences
    python tools/golden_metrics.py --update           # rewrite tests/data/golden_metrics.json
    python tools/golden_metrics.py --check --only faults/   # only cases whose key contains it
    python tools/golden_metrics.py --update --same-code  # on a new platform, the code unchanged

The table records the platform it was made on (tests/golden.py, platform_fingerprint) and the
cases that moved between two platforms when the same code was re-flown on a new one
(--update --same-code): --check and the test compare each case within the tolerance its
measured spread gives, and leave out off the table's platform the cases without a bound across
CPUs (docs/testing.md, "The golden table across machines").

A case is "<scenario path>|<plant>" for every scenarios/*.yaml and scenarios/faults/*.yaml
(not the sweeps) on the reduced and the MuJoCo plant, flown with the scenario's own controller
through the public API (load_scenario, simulate, compute_metrics). tests/test_golden_metrics.py
checks the same table; the flattening and the comparisons live in tests/golden.py.
With --only, --update rewrites just the selected cases and keeps the others.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from golden import (  # noqa: E402
    CROSS_PLATFORM_RTOL,
    case_keys,
    case_tolerance,
    compare_case,
    fly_case,
    platform_fingerprint,
    spread,
    strip,
)

TABLE = ROOT / "tests" / "data" / "golden_metrics.json"

#: metric key paths that depend on the wall clock, not on the flight, so are not stored:
#: wall_s is the run's elapsed time, realtime_factor is sim_s / wall_s, and the MPC's
#: median/p99 solve times are perf_counter() differences around each QP solve (sim.py and
#: control/mpc.py). Every other key, the MPC's solves/max_iter/fallbacks included, comes from
#: the simulated histories (OSQP has no time limit set) and repeats exactly between runs.
EXCLUDED_KEYS = ["wall_s", "realtime_factor", "mpc.median_solve_us", "mpc.p99_solve_us"]


def _commit() -> str:
    out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                         text=True)
    return out.stdout.strip() or "unknown"


def _fly(keys: list[str]) -> dict[str, dict[str, Any]]:
    cases = {}
    for key in keys:
        t0 = time.perf_counter()
        cases[key] = strip(fly_case(ROOT, key), EXCLUDED_KEYS)
        print(f"  {key}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return cases


def check(only: str | None) -> int:
    table = json.loads(TABLE.read_text())
    if table["excluded_keys"] != EXCLUDED_KEYS:
        print(f"excluded keys of the table {table['excluded_keys']} are not the tool's "
              f"{EXCLUDED_KEYS}: run --update")
        return 1
    shipped = case_keys(ROOT)
    bad = 0
    if only is None:
        for key in sorted(set(shipped) ^ set(table["cases"])):
            where = "shipped but not in the table" if key in shipped else "in the table only"
            print(f"{key}: {where}")
            bad += 1
    same_platform = table.get("platform") == platform_fingerprint()
    skipped = {k: case_tolerance(table, k, same_platform)[2] for k in table["cases"]
               if case_tolerance(table, k, same_platform)[0] is None}
    if not same_platform:
        print(f"another platform than the table's: {len(skipped)} platform-sensitive cases "
              f"without a bound across CPUs left out")
    keys = [k for k in shipped if k in table["cases"] and (only is None or only in k)
            and k not in skipped]
    for key, metrics in _fly(keys).items():
        diffs, _ = compare_case(table, key, metrics, same_platform)
        for d in diffs or []:
            print(f"{key}: {d}")
        bad += bool(diffs)
    print(f"{len(keys)} cases checked, {bad} with differences")
    return 1 if bad else 0


def update(only: str | None, same_code: bool) -> int:
    here = platform_fingerprint()
    previous = json.loads(TABLE.read_text()) if TABLE.exists() else {}
    moved_platform = previous.get("platform") != here
    if only is not None and moved_platform:
        print("the table was made on another platform (its 'platform' entry): rewrite every "
              "case (--update without --only), not a mix of two platforms' numbers")
        return 2
    keys = [k for k in case_keys(ROOT) if only is None or only in k]
    old = previous.get("cases", {}) if only is not None else {}
    flown = _fly(keys)
    cases = {**old, **flown}
    order = {k: i for i, k in enumerate(case_keys(ROOT))}
    sensitive = previous.get("platform_sensitive", {})
    measured = previous.get("platform_sensitive_measured", None)
    if moved_platform and same_code and previous.get("cases"):
        # the same code on two platforms: what moved by more than the cross-platform
        # tolerance is platform-sensitive (tests/golden.py)
        sensitive = {}
        for key, metrics in flown.items():
            if key in previous["cases"]:
                worst, others = spread(previous["cases"][key], metrics)
                if worst > CROSS_PLATFORM_RTOL or others:
                    sensitive[key] = {"max_relative": float(f"{worst:.2g}"), "other": others}
        measured = {"between": [previous.get("platform", "unrecorded"), here],
                    "commit": previous.get("commit")}
    table = {
        "generated_by": "tools/golden_metrics.py --update",
        "commit": _commit(),
        "platform": here,
        "excluded_keys": EXCLUDED_KEYS,
        "platform_sensitive": {k: sensitive[k] for k in sorted(sensitive)},
        "platform_sensitive_measured": measured,
        "cases": {k: cases[k] for k in sorted(cases, key=lambda k: order.get(k, len(order)))},
    }
    TABLE.parent.mkdir(parents=True, exist_ok=True)
    TABLE.write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {len(keys)} cases to {TABLE.relative_to(ROOT)} ({len(cases)} in all)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help="compare against the stored table")
    mode.add_argument("--update", action="store_true", help="rewrite the stored table")
    ap.add_argument("--only", metavar="SUBSTRING", help="only the cases whose key contains it")
    ap.add_argument("--same-code", action="store_true",
                    help="with --update on another platform than the table's: the code is the "
                         "table's, so what moves is the platform's doing; record the cases "
                         "that move by more than the cross-platform tolerance as "
                         "platform-sensitive")
    args = ap.parse_args(argv)
    if args.check:
        return check(args.only)
    if args.update:
        return update(args.only, args.same_code)
    ap.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
