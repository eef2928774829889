#!/usr/bin/env python3
"""`fwa-mj run` in fresh processes, two source trees alternated: medians of the summary's
"end to end" and of metrics.json's realtime_factor (docs/performance.md, "Start-up imports
(session 8)").

    git worktree add /tmp/orig_imports <commit>        # the tree to compare against
    python tools/startup_ab.py /tmp/orig_imports . --repeats 7

Each tree is flown as ``PYTHONPATH=<tree> python <fwa-mj script> run [--plant mujoco]
--out <tmp> --force``, the trees' order swapped every round. The flown numbers must not
differ: every metrics.json key that is not a timing is compared between the trees, and any
difference is printed (and makes the exit status 1).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

#: metrics that are timings (they differ run to run)
TIMING = re.compile(r"(wall|realtime|solve_s|solve_us|_us$|time_s|seconds)",
                    re.IGNORECASE)
END_TO_END = re.compile(r"speed\s+([\d.]+) s wall, ([\d.]+)x real time; ([\d.]+) s end to end")


def _flatten(node: Any, path: str = "") -> dict[str, Any]:
    if isinstance(node, dict):
        out: dict[str, Any] = {}
        for k, v in node.items():
            out.update(_flatten(v, f"{path}.{k}" if path else str(k)))
        return out
    return {path: node}


def fly(tree: Path, plant: str, out: Path, script: str) -> tuple[float, float, dict[str, Any]]:
    """(end to end s, realtime_factor, metrics) of one fresh `fwa-mj run`."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    cmd = [sys.executable, script, "run", "--out", str(out), "--force"]
    if plant != "reduced":
        cmd += ["--plant", plant]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tree, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"{tree} {plant}: exit {proc.returncode}\n{proc.stderr}")
    m = END_TO_END.search(proc.stdout)
    if m is None:
        raise SystemExit(f"no speed line in:\n{proc.stdout}")
    (metrics_file,) = out.glob("*.metrics.json")
    metrics = json.loads(metrics_file.read_text())
    return float(m.group(3)), float(metrics["realtime_factor"]), metrics


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", type=Path, help="the tree to compare against (e.g. an export)")
    ap.add_argument("b", type=Path, help="this tree")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--plants", default="reduced,mujoco")
    args = ap.parse_args()
    script = shutil.which("fwa-mj")
    if script is None:
        raise SystemExit("no fwa-mj script on PATH")
    trees = {"a": args.a.resolve(), "b": args.b.resolve()}
    got: dict[tuple[str, str], list[tuple[float, float]]] = {}
    first: dict[tuple[str, str], dict[str, Any]] = {}
    differ = 0
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            order = ["a", "b"] if i % 2 == 0 else ["b", "a"]
            for plant in args.plants.split(","):
                for key in order:
                    e2e, rtf, metrics = fly(trees[key], plant, Path(tmp) / key, script)
                    got.setdefault((key, plant), []).append((e2e, rtf))
                    flat = {k: v for k, v in _flatten(metrics).items() if not TIMING.search(k)}
                    first.setdefault((key, plant), flat)
                    ref = first.get(("a", plant))
                    if ref is not None and flat != ref:
                        bad = sorted(k for k in set(ref) | set(flat) if ref.get(k) != flat.get(k))
                        print(f"round {i} {key} {plant}: metrics differ at {bad}")
                        differ += 1
                    print(f"round {i} {key} {plant:8s} end to end {e2e:.2f} s, "
                          f"realtime_factor {rtf:.1f}x", flush=True)
    print()
    for plant in args.plants.split(","):
        for key in ("a", "b"):
            rows = got[(key, plant)]
            print(f"{plant:8s} {key} ({trees[key]}): end to end median "
                  f"{statistics.median(r[0] for r in rows):.2f} s "
                  f"(min {min(r[0] for r in rows):.2f}), realtime_factor median "
                  f"{statistics.median(r[1] for r in rows):.1f}x  [{len(rows)} runs]")
    print("flown numbers:", "identical" if not differ else f"{differ} runs differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
