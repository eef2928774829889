#!/usr/bin/env python3
"""Timestep convergence study of the MuJoCo plant: which physics step and integrator to fly by
default (docs/timestep_study.md).

    python tools/timestep_study.py                       # the full study (scenario durations)
    python tools/timestep_study.py --quick               # 3 s flights of two scenarios
    python tools/timestep_study.py --json docs/timestep_study.json --md docs/timestep_study.md
    python tools/timestep_study.py scenarios/mujoco_hover.yaml --steps 0.0005 --factors 0.5 1

Every scenario is flown on the MuJoCo plant at every (integrator, step) of the grid: the steps
are each candidate step (--steps) times each factor (--factors, default 1/4, 1/2, 1 and 2),
the integrators RK4 and implicitfast. The reference of a scenario is its run at the finest
step with RK4. A setting passes a scenario when each compared metric lies within --rel-tol
(1 %) of the reference's and, for lengths, also within --abs-tol-m (0.5 mm); it passes the
study when it passes every comparable scenario. The compared metrics:

  position_rmse_m.norm        m     over the evaluation window
  position_max_error_m.norm   m     over the evaluation window
  attitude_rmse_rad (norm)    rad   sqrt(roll^2 + pitch^2 + yaw^2) of the per-axis RMSEs
  control.force_rms_N         N
  control.torque_rms_Nm       N m

The per-axis norms keep a metric that is zero by symmetry (hover's roll) from being held to a
relative tolerance of nothing. A scenario whose reference run does not complete (it diverges)
is flown again, at every setting, over a window shortened to 80 % of the reference's time of
divergence (said so in the table). A scenario takes part in the decision only where its
reference is itself converged: the run at the second-finest step with the reference's
integrator must already pass against it (a chaotic flight, which turns every last-digit
change into a different path, converges at no step and is left out, with the reason). A
setting that a scenario refuses (a 2 ms step under a 1 kHz IMU) or cannot fly fails it.

Cost: process CPU seconds of each flight, as a ratio to the default setting
(fwa_mj.plants.mujoco.config) of the same scenario flown in this process, so the ratios hold
on a loaded machine where wall seconds do not; --cost-repeats re-flies every setting in turn
and takes the median.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Mapping, Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: (name, unit, is a length): the compared metrics, see the module docstring
METRICS: tuple[tuple[str, str, bool], ...] = (
    ("position_rmse", "m", True),
    ("position_max_error", "m", True),
    ("attitude_rmse", "rad", False),
    ("force_rms", "N", False),
    ("torque_rms", "N m", False),
)
INTEGRATORS = ("RK4", "implicitfast")
FACTORS = (0.25, 0.5, 1.0, 2.0)
#: candidate steps: the shipped default and the next one a user would try
STEPS = (0.0005, 0.001)
#: a reference run that diverges is compared over this share of its time of divergence
WINDOW_SHARE = 0.8
QUICK_DURATION_S = 3.0
WARM_UP = "scenarios/mujoco_hover.yaml"
QUICK_SCENARIOS = ("scenarios/mujoco_hover.yaml", "scenarios/paper_spiral_disturbed.yaml")


@dataclasses.dataclass(frozen=True)
class Setting:
    integrator: str
    timestep_s: float

    @property
    def label(self) -> str:
        return f"{self.integrator} {self.timestep_s * 1e3:g} ms"


def default_setting() -> Setting:
    from fwa_mj.plants.mujoco.config import MujocoPlantConfig, physics_step

    cfg = MujocoPlantConfig()
    return Setting(cfg.integrator, physics_step(cfg))


def default_scenarios() -> list[str]:
    """Every shipped scenario whose plant is MuJoCo, and the headline paper_spiral_disturbed
    (flown on MuJoCo by tools/bench.py and the golden table)."""
    from fwa_mj.scenario import read_yaml

    found = []
    for p in sorted((ROOT / "scenarios").glob("*.yaml")):
        plant = read_yaml(p).get("plant") or {}
        if isinstance(plant, dict) and plant.get("kind") == "mujoco":
            flapping = (plant.get("mujoco") or {}).get("actuation") == "flapping"
            found.append((flapping, str(p.relative_to(ROOT))))
    found.append((False, "scenarios/paper_spiral_disturbed.yaml"))
    return [p for _, p in sorted(found)]  # the motor-driven ones first, the wing-driven last


def grid(steps: Sequence[float], factors: Sequence[float],
         integrators: Sequence[str]) -> list[Setting]:
    """Every (integrator, step x factor), finest first; steps rounded to 1e-9 s so that
    0.0005 x 2 and 0.001 x 1 are one step."""
    dts = sorted({round(s * f, 9) for s in steps for f in factors})
    return [Setting(i, dt) for dt in dts for i in integrators]


def compared(m: Mapping[str, Any]) -> dict[str, float | None]:
    """The compared metrics (module docstring) of one metrics.json dict."""
    att = m.get("attitude_rmse_rad") or {}
    axes = [att.get(k) for k in ("roll", "pitch", "yaw")]
    ctl = m.get("control") or {}
    return {
        "position_rmse": (m.get("position_rmse_m") or {}).get("norm"),
        "position_max_error": (m.get("position_max_error_m") or {}).get("norm"),
        "attitude_rmse": (math.sqrt(sum(a * a for a in axes))
                          if all(a is not None for a in axes) else None),
        "force_rms": ctl.get("force_rms_N"),
        "torque_rms": ctl.get("torque_rms_Nm"),
    }


def judge(value: float | None, ref: float | None, *, length: bool, rel_tol: float,
          abs_tol_m: float) -> tuple[bool, bool]:
    """(strict, loose) verdicts of one metric against its reference. Strict: within rel_tol
    of the reference and, for a length, also within abs_tol_m. Loose: within rel_tol, or for
    a length within abs_tol_m (the other reading of "1 % (and 0.5 mm)"). A missing value
    fails both."""
    if value is None or ref is None or not math.isfinite(value):
        return False, False
    d = abs(value - ref)
    rel_ok = d <= rel_tol * abs(ref)
    if not length:
        return rel_ok, rel_ok
    abs_ok = d <= abs_tol_m
    return rel_ok and abs_ok, rel_ok or abs_ok


def evaluate(runs: Mapping[str, Mapping[str, dict[str, Any]]], settings: Sequence[Setting],
             reference: Setting, default: Setting, *, rel_tol: float,
             abs_tol_m: float) -> dict[str, Any]:
    """Verdicts and costs from the flown runs.

    runs[scenario][setting.label]: {"status", "metrics" (compared), "cpu_s"} of the run used
    for the comparison. Returns per-scenario verdict rows, per-setting totals and the
    decision: the cheapest setting (total CPU over the comparable scenarios, relative to the
    default) that passes every comparable scenario, strictly and loosely.
    """
    rows: dict[str, dict[str, Any]] = {}
    comparable = []
    excluded: dict[str, str] = {}
    steps = sorted({s.timestep_s for s in settings})
    check = Setting(reference.integrator, steps[1]) if len(steps) > 1 else None
    for scen, by in runs.items():
        ref = by.get(reference.label)
        ok_ref = ref is not None and ref["status"] == "completed"
        rows[scen] = {}
        for s in settings:
            run = by.get(s.label)
            if run is None:
                continue
            verdict: dict[str, Any] = {"status": run["status"], "cpu_s": run["cpu_s"],
                                       "deltas": {}, "strict": False, "loose": False}
            if ok_ref and run["status"] == "completed":
                strict = loose = True
                for name, _unit, length in METRICS:
                    v, r = run["metrics"][name], ref["metrics"][name]
                    st, lo = judge(v, r, length=length, rel_tol=rel_tol, abs_tol_m=abs_tol_m)
                    verdict["deltas"][name] = {
                        "value": v, "delta": None if v is None or r is None else v - r,
                        "rel": (None if v is None or r is None or r == 0
                                else (v - r) / abs(r)), "strict": st, "loose": lo}
                    strict, loose = strict and st, loose and lo
                verdict["strict"], verdict["loose"] = strict, loose
            rows[scen][s.label] = verdict
        if not ok_ref:
            excluded[scen] = "the reference run did not complete"
        elif check is not None and not rows[scen].get(check.label, {}).get("strict"):
            # the reference is trusted only where the next step already agrees with it: a
            # flight that amplifies every last-digit change (a chaotic one) converges nowhere
            excluded[scen] = (f"not converged at the finest steps: {check.label} already "
                              f"differs from {reference.label} by more than the tolerance")
        else:
            comparable.append(scen)
    totals: dict[str, dict[str, Any]] = {}
    for s in settings:
        if not all(s.label in runs[c] for c in comparable):
            continue
        cpu = sum(runs[c][s.label]["cpu_s"] for c in comparable)
        cpu_default = sum(runs[c][default.label]["cpu_s"] for c in comparable
                          if default.label in runs[c])
        totals[s.label] = {
            "integrator": s.integrator, "timestep_s": s.timestep_s, "cpu_s": cpu,
            "cost_ratio_to_default": cpu / cpu_default if cpu_default > 0 else None,
            "strict": bool(comparable) and all(rows[c][s.label]["strict"] for c in comparable),
            "loose": bool(comparable) and all(rows[c][s.label]["loose"] for c in comparable)}

    def cheapest(kind: str, integrator: str | None = None) -> str | None:
        ok = [(t["cpu_s"], label) for label, t in totals.items()
              if t[kind] and integrator in (None, t["integrator"])]
        return min(ok)[1] if ok else None

    return {"reference": reference.label, "default": default.label, "comparable": comparable,
            "excluded": excluded,
            "cheapest_strict_per_integrator": {i: cheapest("strict", i) for i in
                                               sorted({s.integrator for s in settings})},
            "rows": rows, "totals": totals, "cheapest_strict": cheapest("strict"),
            "cheapest_loose": cheapest("loose")}


def _evaluation_start_s(path: str) -> float:
    """The scenario file's own start of the metrics window, s."""
    from fwa_mj import load_scenario

    return float(load_scenario(ROOT / path).evaluation_start_s)


def fly(path: str, setting: Setting, duration_s: float | None,
        extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """One flight on the MuJoCo plant at `setting`: status, compared metrics, CPU seconds."""
    from fwa_mj import compute_metrics, load_scenario, simulate
    from fwa_mj.schema import ConfigError

    ov: dict[str, Any] = {"plant.kind": "mujoco", "plant.mujoco.timestep_s": setting.timestep_s,
                          "plant.mujoco.integrator": setting.integrator}
    if duration_s is not None:
        ov["duration_s"] = duration_s
    ov.update(extra or {})
    try:
        sc = load_scenario(ROOT / path, ov)
    except ConfigError as exc:
        return {"status": "invalid", "reason": "; ".join(str(i) for i in exc.issues),
                "metrics": {}, "cpu_s": 0.0, "wall_s": 0.0, "t_end_s": None,
                "duration_s": duration_s}
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        res = simulate(sc)
        m = compute_metrics(res)
    except Exception as exc:  # a setting the plant cannot fly (a wrench map gone NaN): a row
        return {"status": "error", "reason": f"{type(exc).__name__}: {exc}", "metrics": {},
                "cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - w0,
                "t_end_s": None, "duration_s": sc.duration_s}
    return {"status": res.status.value, "reason": res.reason, "metrics": compared(m),
            "cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - w0,
            "t_end_s": float(res.t_end_s), "duration_s": sc.duration_s}


def run_study(scenarios: Sequence[str], settings: Sequence[Setting], *,
              duration_s: float | None, cost_repeats: int,
              say: Callable[[str], None]) -> dict[str, dict[str, dict[str, Any]]]:
    """Fly the grid: runs[scenario][label] (the run compared, with its `window_s` when the
    reference diverged and the window was shortened; `full` holds the full-length run)."""
    reference = settings[0] if settings[0].integrator == "RK4" else Setting("RK4",
                                                                            settings[0].timestep_s)
    total = len(scenarios) * len(settings)
    done = 0
    runs: dict[str, dict[str, dict[str, Any]]] = {}
    t_start = time.perf_counter()
    for integ in sorted({s.integrator for s in settings}):  # JIT, model load, imports
        fly(WARM_UP, Setting(integ, default_setting().timestep_s), 0.2,
            {"evaluation_start_s": 0.0})
    for scen in scenarios:
        by: dict[str, dict[str, Any]] = {}
        order = [reference] + [s for s in settings if s != reference]
        for s in order:
            r = fly(scen, s, duration_s)
            done += 1
            elapsed = time.perf_counter() - t_start
            eta = elapsed / done * (total - done)
            m = r["metrics"].get("position_rmse")
            say(f"[{done}/{total}] {Path(scen).stem:<24} {s.label:<20} {r['status']:<9} "
                f"t_end {r['t_end_s'] if r['t_end_s'] is not None else '-'} s, rmse "
                f"{'-' if m is None else f'{m * 1e3:.3f} mm'}, {r['cpu_s']:.1f} s cpu "
                f"(eta {eta / 60:.1f} min)")
            by[s.label] = r
        ref = by[reference.label]
        if ref["status"] == "diverged" and ref["t_end_s"]:
            window = round(WINDOW_SHARE * ref["t_end_s"], 1)
            # a window that ends before the scenario's metrics window begins would be refused
            # at every setting: compare over the whole shortened flight instead, and say so
            extra: dict[str, Any] = {}
            if window <= _evaluation_start_s(scen):
                extra = {"evaluation_start_s": 0.0}
            say(f"  {Path(scen).stem}: the reference diverged at {ref['t_end_s']:.2f} s: "
                f"flying every setting again over the first {window:g} s"
                + (" (metrics from t = 0: the window ends before the scenario's "
                   "evaluation_start_s)" if extra else ""))
            full = by
            by = {}
            for s in order:
                r = fly(scen, s, window, extra)
                r["window_s"] = window
                r["window_extra"] = extra
                r["full"] = {k: full[s.label][k] for k in ("status", "reason", "t_end_s")}
                say(f"  {Path(scen).stem:<24} {s.label:<20} {r['status']:<9} over {window:g} s")
                by[s.label] = r
        runs[scen] = by
    for rep in range(cost_repeats - 1):  # round robin: a slow spell of the machine hits all
        for scen in scenarios:
            for s in settings:
                r0 = runs[scen][s.label]
                if r0["status"] == "invalid":
                    continue
                r = fly(scen, s, r0.get("window_s", duration_s), r0.get("window_extra"))
                r0.setdefault("cpu_s_repeats", [r0["cpu_s"]]).append(r["cpu_s"])
            say(f"  cost repeat {rep + 2}/{cost_repeats}: {Path(scen).stem} done")
    for by in runs.values():
        for r in by.values():
            if "cpu_s_repeats" in r:
                r["cpu_s"] = statistics.median(r["cpu_s_repeats"])
    return runs


def _fmt(v: float | None, unit: str) -> str:
    if v is None:
        return "-"
    if unit == "m":
        return f"{v * 1e3:.3f} mm"
    return f"{v:.4g}"


def markdown(result: dict[str, Any]) -> str:
    ev = result["evaluation"]
    settings = [Setting(**s) for s in result["settings"]]
    lines = [f"Reference: {ev['reference']} (the finest step, RK4); default when flown: "
             f"{ev['default']}. Tolerance: {100 * result['rel_tol']:g} % of the reference, and "
             f"{result['abs_tol_m'] * 1e3:g} mm for lengths (strict: both; loose: either). "
             f"Cost: CPU time of the comparable scenarios relative to the default, measured "
             f"in one process ({result['cost_repeats']} repeat(s), median).", ""]
    lines += ["| setting | cost vs default | strict | loose |", "|---|---|---|---|"]
    for s in settings:
        t = ev["totals"].get(s.label)
        if t is None:
            lines.append(f"| {s.label} | - | fails (refused or missing) | - |")
            continue
        ratio = t["cost_ratio_to_default"]
        lines.append(f"| {s.label} | {'-' if ratio is None else f'{ratio:.2f}'} | "
                     f"{'pass' if t['strict'] else 'fail'} | {'pass' if t['loose'] else 'fail'} |")
    per = ", ".join(f"{i}: {label}" for i, label in ev["cheapest_strict_per_integrator"].items())
    lines += ["", f"Cheapest passing (strict): **{ev['cheapest_strict']}**; "
              f"(loose): **{ev['cheapest_loose']}**. Cheapest passing (strict) per integrator: "
              f"{per}. Decided on: {', '.join(Path(c).stem for c in ev['comparable'])}.", ""]
    for scen, by in result["runs"].items():
        ref = by[ev["reference"]]
        note = ""
        if "window_s" in ref:
            note = (f" (the full {result['durations'][scen]:g} s reference diverged at "
                    f"{ref['full']['t_end_s']:.2f} s: compared over the first "
                    f"{ref['window_s']:g} s)")
        if scen in ev["excluded"]:
            note += f" (left out of the decision: {ev['excluded'][scen]})"
        dur = ref.get("window_s", ref["duration_s"])
        lines += [f"### {Path(scen).stem}, {dur:g} s{note}", "",
                  "| setting | status | " + " | ".join(
                      f"{n} ({u})" for n, u, _ in METRICS) + " | cpu s | verdict |",
                  "|---|---|" + "---|" * len(METRICS) + "---|---|"]
        for s in settings:
            r = by.get(s.label)
            if r is None:
                continue
            v = ev["rows"][scen].get(s.label, {})
            cells = []
            for name, unit, _ in METRICS:
                d = v.get("deltas", {}).get(name)
                val = _fmt(r["metrics"].get(name), unit)
                if d and d["rel"] is not None and s.label != ev["reference"]:
                    mark = "" if d["strict"] else ("*" if d["loose"] else "**")
                    val += f" ({100 * d['rel']:+.2f} %){mark}"
                cells.append(val)
            status = (f"diverged {r['t_end_s']:.2f} s" if r["status"] == "diverged" else
                      f"refused: {r['reason']}" if r["status"] == "invalid" else r["status"])
            verdict = ("reference" if s.label == ev["reference"] else
                       "pass" if v.get("strict") else "loose only" if v.get("loose") else "fail")
            lines.append(f"| {s.label} | {status} | " + " | ".join(cells) +
                         f" | {r['cpu_s']:.2f} | {verdict} |")
        lines.append("")
    lines.append("`*`: outside the strict tolerance, inside the loose one; `**`: outside both.")
    return "\n".join(lines) + "\n"


def _write(result: dict[str, Any], args: argparse.Namespace) -> int:
    """The result to --json, its tables to --md and stdout."""
    md = markdown(result)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    if args.md:
        args.md.write_text(md)
    print(md)
    return 0


def _rejudge(args: argparse.Namespace) -> int:
    try:
        result = json.loads(args.from_json.read_text())
        settings = [Setting(**s) for s in result["settings"]]
        default = Setting(**{k: result["evaluation"]["default_setting"][k]
                             for k in ("integrator", "timestep_s")})
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"{args.from_json}: not a result of this tool ({type(exc).__name__}: {exc})",
              file=sys.stderr)
        return 2
    result["rel_tol"], result["abs_tol_m"] = args.rel_tol, args.abs_tol_m
    result["evaluation"] = _evaluate_result(result, settings, default)
    return _write(result, args)


def _evaluate_result(result: dict[str, Any], settings: Sequence[Setting],
                     default: Setting) -> dict[str, Any]:
    reference = Setting("RK4", settings[0].timestep_s)
    ev = evaluate(result["runs"], settings, reference, default, rel_tol=result["rel_tol"],
                  abs_tol_m=result["abs_tol_m"])
    ev["default_setting"] = dataclasses.asdict(default)
    return ev


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n".join(__doc__.splitlines()[2:]))
    ap.add_argument("scenarios", nargs="*", help="scenario files (default: every shipped "
                    "scenario with plant mujoco, and paper_spiral_disturbed flown on MuJoCo)")
    ap.add_argument("--steps", type=float, nargs="+", default=list(STEPS),
                    help="candidate physics steps, s (default: %(default)s)")
    ap.add_argument("--factors", type=float, nargs="+", default=list(FACTORS),
                    help="multiples of each candidate flown (default: %(default)s)")
    ap.add_argument("--integrators", nargs="+", default=list(INTEGRATORS),
                    choices=("Euler", "RK4", "implicit", "implicitfast"))
    ap.add_argument("--rel-tol", type=float, default=0.01)
    ap.add_argument("--abs-tol-m", type=float, default=0.0005)
    ap.add_argument("--duration", type=float, default=None,
                    help="fly every scenario this long instead of its own duration_s")
    ap.add_argument("--quick", action="store_true",
                    help=f"{QUICK_DURATION_S:g} s flights of {', '.join(QUICK_SCENARIOS)} "
                    "(a smoke test; the decision needs the full durations)")
    ap.add_argument("--cost-repeats", type=int, default=1,
                    help="fly every setting this many times for its cost (median)")
    ap.add_argument("--json", type=Path, help="write the full result here")
    ap.add_argument("--md", type=Path, help="write the markdown tables here")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--from-json", type=Path, metavar="JSON", help="judge the runs of an "
                    "earlier --json result again (with this call's tolerances), without flying")
    args = ap.parse_args(argv)
    if args.from_json:
        return _rejudge(args)
    if any(s <= 0 for s in args.steps + args.factors) or args.cost_repeats < 1:
        ap.error("--steps and --factors must be > 0, --cost-repeats >= 1")
    scenarios = list(args.scenarios) or (list(QUICK_SCENARIOS) if args.quick
                                         else default_scenarios())
    for s in scenarios:
        if not (ROOT / s).is_file():
            print(f"{s}: no such scenario file", file=sys.stderr)
            return 2
    duration = QUICK_DURATION_S if args.quick and args.duration is None else args.duration
    settings = grid(args.steps, args.factors, args.integrators)
    if "RK4" not in args.integrators:
        ap.error("the reference is the finest step with RK4: keep RK4 in --integrators")
    default = default_setting()

    def say(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    say(f"{len(scenarios)} scenarios x {len(settings)} settings "
        f"({', '.join(s.label for s in settings)})")
    runs = run_study(scenarios, settings, duration_s=duration, cost_repeats=args.cost_repeats,
                     say=say)
    from fwa_mj import load_scenario

    result = {"settings": [dataclasses.asdict(s) for s in settings], "scenarios": scenarios,
              "durations": {s: (duration if duration is not None
                                else load_scenario(ROOT / s).duration_s) for s in scenarios},
              "quick": args.quick, "rel_tol": args.rel_tol, "abs_tol_m": args.abs_tol_m,
              "cost_repeats": args.cost_repeats, "runs": runs,
              "metrics": [{"name": n, "unit": u, "length": ln} for n, u, ln in METRICS]}
    result["evaluation"] = _evaluate_result(result, settings, default)
    return _write(result, args)


if __name__ == "__main__":
    sys.exit(main())
