#!/usr/bin/env python3
"""Throughput of the batched Gymnasium environment (fwa_mj.envs.FlightVectorEnv), issue #19.

    python tools/bench_vector_env.py                   # 64 envs, the hover task
    python tools/bench_vector_env.py --envs 1,16,64 --steps 3000 --repeats 3
    python tools/bench_vector_env.py --json out.json
    python tools/bench_vector_env.py --write-docs      # the table in docs/rl.md

Steps per second in total (env steps of all sub-environments per wall-clock second) of
``FlightVectorEnv`` on the reduced plant flying the task's randomised episodes
(scenarios/sweeps/hover_randomised.yaml: random start, mass, inertia, wind and sensor noise),
auto-reset included, for two policies computed in numpy outside the timed env calls:

  hold    a PD law on the observation that keeps every episode alive for its 10 s: resets
          are rare (one per 1,000 steps per env), as with a policy that has learned to fly;
  crash   the nominal hover thrust held constant: every episode leaves the 1 m bound
          within about a second, so about one step in 90 starts a new randomised episode
          (building its scenario through the sweep's loader costs about 3 ms).

Each figure is the median of --repeats timed runs, with steps per CPU second of this process
beside it (what other load on a shared machine does not take away). The CPU, the core count
and the load averages before and after are printed, since the machine may be shared.
Target (issue #19): >= 10,000 steps/s in total with at most 64 envs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

TARGET_STEPS_PER_S = 10_000.0
ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "rl.md"
BEGIN, END = "<!-- BEGIN bench_vector_env results -->", "<!-- END bench_vector_env results -->"


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux, else platform's word for it)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_text() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f}, {five:.2f}, {fifteen:.2f} (1, 5, 15 min)"


def hold_policy(obs: np.ndarray, mass_kg: float = 0.6, g: float = 9.8,
                force_N: float = 15.0, moment_Nm: float = 0.5) -> np.ndarray:
    """(n, 6) actions of a PD law on (n, 22) observations (fwa_mj.envs.task layout): a world
    force from the position and velocity errors, turned into the body frame, and a moment
    that turns the body's z axis toward it."""
    o = np.asarray(obs, dtype=np.float64)
    e_p, e_v, R, w = o[:, 0:3], o[:, 3:6], o[:, 6:15].reshape(-1, 3, 3), o[:, 15:18]
    F_W = mass_kg * (-4.0 * e_p - 3.0 * e_v + np.array([0.0, 0.0, g]))
    F_B = np.einsum("nji,nj->ni", R, F_W)
    f_hat = F_W / np.linalg.norm(F_W, axis=1, keepdims=True)
    err_B = np.einsum("nji,nj->ni", R, np.cross(R[:, :, 2], f_hat))
    M_B = 0.015 * (60.0 * err_B - 12.0 * w)
    return np.concatenate([F_B / force_N, M_B / moment_Nm], axis=1).astype(np.float32)


def crash_policy(obs: np.ndarray) -> np.ndarray:
    a = np.zeros((obs.shape[0], 6), dtype=np.float32)
    a[:, 2] = 0.6 * 9.8 / 15.0
    return a


POLICIES = {"hold": hold_policy, "crash": crash_policy}


def measure(n_envs: int, steps: int, policy: str, task: str, seed: int) -> dict[str, float]:
    """One timed run: `steps` batched steps of n_envs sub-environments."""
    from fwa_mj.envs import FlightVectorEnv

    env = FlightVectorEnv(n_envs, randomisation=task, plant="reduced")
    obs, _ = env.reset(seed=seed)
    act = POLICIES[policy]
    wall = cpu = 0.0
    episodes = 0
    for _ in range(steps):
        a = act(obs)
        w0, c0 = time.perf_counter(), time.process_time()
        obs, _, term, trunc, _ = env.step(a)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        episodes += int(np.sum(term | trunc))
    total = steps * n_envs
    return {"steps_per_s": total / wall, "steps_per_cpu_s": total / cpu,
            "episodes_ended": episodes, "env_steps": total}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", default="64", help="comma-separated sub-environment counts (64)")
    ap.add_argument("--steps", type=int, default=2000, help="batched steps per run (2000)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per figure (3)")
    ap.add_argument("--policies", default="hold,crash", help="hold,crash")
    ap.add_argument("--task", default="hover_randomised", help="the randomisation sweep")
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--write-docs", action="store_true",
                    help="replace the table between the markers in docs/rl.md")
    args = ap.parse_args(argv)
    machine = {"cpu": cpu_model(), "cores": os.cpu_count(), "python": sys.version.split()[0],
               "numpy": np.__version__, "load_before": os.getloadavg()}
    print(f"CPU: {machine['cpu']}, {machine['cores']} cores; Python {machine['python']}, "
          f"numpy {machine['numpy']}")
    print(f"before: {load_text()}")
    rows: list[dict[str, Any]] = []
    for policy in args.policies.split(","):
        for n in (int(x) for x in args.envs.split(",")):
            runs = [measure(n, args.steps, policy, args.task, seed) for seed in
                    range(args.repeats)]
            row = {"policy": policy, "num_envs": n,
                   "steps_per_s": statistics.median(r["steps_per_s"] for r in runs),
                   "steps_per_cpu_s": statistics.median(r["steps_per_cpu_s"] for r in runs),
                   "episodes_ended_per_run": statistics.median(r["episodes_ended"]
                                                               for r in runs)}
            rows.append(row)
            print(f"{policy:>5}  {n:3d} envs  {row['steps_per_s']:9,.0f} steps/s  "
                  f"({row['steps_per_cpu_s']:9,.0f} per CPU second)  "
                  f"{row['episodes_ended_per_run']:.0f} episodes ended per run of "
                  f"{args.steps * n:,} steps")
    machine["load_after"] = os.getloadavg()
    print(f"after: {load_text()}")
    best = max((r for r in rows if r["num_envs"] <= 64), key=lambda r: r["steps_per_s"],
               default=None)
    hold = [r for r in rows if r["policy"] == "hold" and r["num_envs"] <= 64]
    if hold:
        top = max(hold, key=lambda r: r["steps_per_s"])
        verdict = "met" if top["steps_per_s"] >= TARGET_STEPS_PER_S else "missed"
        print(f"target >= {TARGET_STEPS_PER_S:,.0f} steps/s with <= 64 envs (hold policy): "
              f"{top['steps_per_s']:,.0f} at {top['num_envs']} envs: {verdict}")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": machine, "rows": rows,
                                               "best": best}, indent=2) + "\n")
    if args.write_docs:
        write_docs(rows, machine, args)
    return 0


def write_docs(rows: list[dict[str, Any]], machine: dict[str, Any],
               args: argparse.Namespace) -> None:
    lines = ["| policy | envs | steps/s (wall) | steps per CPU second | episodes ended |",
             "|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['policy']} | {r['num_envs']} | {r['steps_per_s']:,.0f} | "
                     f"{r['steps_per_cpu_s']:,.0f} | {r['episodes_ended_per_run']:.0f} of "
                     f"{args.steps * r['num_envs']:,} steps |")
    lb, la = machine["load_before"], machine["load_after"]
    lines.append(f"\n{machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, "
                 f"numpy {machine['numpy']}; medians of {args.repeats} runs of {args.steps:,} "
                 f"batched steps; load average {lb[0]:.1f} before and {la[0]:.1f} after (a "
                 f"shared machine slows the wall figure, less the CPU one). Regenerate: "
                 f"`python tools/bench_vector_env.py --envs {args.envs} --write-docs`.")
    doc = DOC.read_text()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"{DOC}: the markers {BEGIN} ... {END} are missing")
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    DOC.write_text(head + BEGIN + "\n" + "\n".join(lines) + "\n" + END + tail)
    print(f"wrote {DOC}")


if __name__ == "__main__":
    sys.exit(main())
