#!/usr/bin/env python3
"""Every flapping scenario flown by each controller: the table of issue #22's closing note and
README's "What the rig found" (docs/autopilot.md, "Results").

    python tools/flapping_table.py                  # every flapping scenario, both controllers
    python tools/flapping_table.py --scenarios flapping_turn --controllers ornithopter_tecs
    python tools/flapping_table.py --controllers ornithopter_tecs+ladrc   # the LADRC option
    python tools/flapping_table.py --half-step             # also at half the physics step
    python tools/flapping_table.py --half-step ornithopter_tecs    # for the autopilot's rows
    python tools/flapping_table.py --json docs/flapping_results.json --md docs/flapping_results.md

Each row is one flight on the truth state (the scenario's own estimator otherwise), MuJoCo
plant, flapping mode: status, position RMSE, along- and cross-track RMSE where the flight gives
them, mean bank against the coordinated-turn bank of a helix reference, the worst actuator's
share of the evaluation window at a bound (and which), mean wing power, and the run's realtime
factor (simulated over wall seconds, the flight alone). ``--half-step`` flies each again at
half the physics step and reports the RMSE ratio and the change of the worst share in
percentage points (a flight that is not chaotic keeps them within 5 % and 1 point).
The LADRC-MPC rows fly the settings each scenario file gives it (its ``ladrc``, ``mpc`` and
``attitude_reference`` sections); a scenario whose file gives none flies the defaults.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("flapping_cruise", "flapping_turn", "flapping_helix", "flapping_altitude_step",
             "flapping_speed_step", "flapping_turbulence", "flapping_sensors", "flapping_slow",
             "paper_spiral_flapping")
CONTROLLERS = ("ornithopter_tecs", "ladrc_mpc")
#: controller rows by name: the kind flown and the keys set on the scenario
VARIANTS: dict[str, dict[str, Any]] = {
    "ornithopter_tecs": {"controller.kind": "ornithopter_tecs"},
    "ornithopter_tecs+ladrc": {"controller.kind": "ornithopter_tecs",
                               "controller.tecs.ladrc.enabled": True},
    "ladrc_mpc": {"controller.kind": "ladrc_mpc"},
}


def _get(d: Any, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def fly(name: str, controller: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """One flight's row."""
    from fwa_mj import compute_metrics, load_scenario, simulate

    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml",
                       {**VARIANTS[controller], **overrides})
    t0 = time.perf_counter()
    res = simulate(sc)
    wall = time.perf_counter() - t0
    m = compute_metrics(res)
    act = m.get("actuation") or {}
    power = act.get("mean_power_W") or {}
    p = [v for v in power.values() if isinstance(v, (int, float))]
    row = {
        "scenario": name, "controller": controller, "status": str(m.get("status")),
        "rmse_m": _get(m, "position_rmse_m", "norm"),
        "along_track_rmse_m": act.get("along_track_rmse_m"),
        "cross_track_rmse_m": act.get("cross_track_rmse_m"),
        "bank_mean_last_5s_deg": act.get("bank_mean_last_5s_deg"),
        "airspeed_mean_mps": _get(act, "air", "airspeed_mean_mps"),
        "energy_per_metre_J_per_m": act.get("energy_per_metre_J_per_m"),
        "bank_mean_deg": act.get("bank_mean_deg"),
        "coordinated_bank_deg": act.get("coordinated_bank_deg"),
        "worst_saturation": act.get("saturation_max_fraction"),
        "worst_saturation_actuator": act.get("saturation_max_actuator"),
        "power_W": sum(p) if p else None,
        "realtime_factor": sc.duration_s / wall if wall > 0 else None,
        "metrics": m,
    }
    return row


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def markdown(rows: list[dict[str, Any]]) -> str:
    head = ("| scenario | controller | status | RMSE m | along m | cross m | bank deg "
            "(coord.) | worst at bound | power W | RT factor | half step: RMSE ratio, worst "
            "share change |")
    out = [head, "|" + "---|" * 11]
    for r in rows:
        sat = r["worst_saturation"]
        sat_s = (f"{100 * sat:.1f} % {r['worst_saturation_actuator'] or ''}".strip()
                 if sat is not None else "-")
        coord = r["coordinated_bank_deg"]
        bank = _fmt(r["bank_mean_deg"], ".1f") + (f" ({coord:.1f})" if coord else "")
        line = (f"| {r['scenario']} | {r['controller']} | {r['status']} "
                f"| {_fmt(r['rmse_m'], '.3f')} | {_fmt(r['along_track_rmse_m'], '.3f')} "
                f"| {_fmt(r['cross_track_rmse_m'], '.3f')} | {bank} | {sat_s} "
                f"| {_fmt(r['power_W'], '.1f')} | {_fmt(r['realtime_factor'], '.2f')} |")
        if "half_step" in r:
            h = r["half_step"]
            line += (f" x{_fmt(h['rmse_ratio'], '.3f')}, "
                     f"{_fmt(h['saturation_change_pp'], '+.2f')} pp |")
        else:
            line += " - |"
        out.append(line)
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--controllers", nargs="+", default=list(CONTROLLERS),
                    choices=sorted(VARIANTS), help="rows: " + ", ".join(sorted(VARIANTS)))
    ap.add_argument("--half-step", nargs="*", metavar="CONTROLLER", default=None,
                    help="fly each again at half the physics step (only these controllers' "
                    "rows when some are named)")
    ap.add_argument("--json", type=Path, help="write the rows (metrics included) here")
    ap.add_argument("--md", type=Path, help="write the markdown table here")
    a = ap.parse_args(argv)
    rows = []
    for name in a.scenarios:
        for ctl in a.controllers:
            print(f"flying {name} with {ctl} ...", file=sys.stderr, flush=True)
            try:
                row = fly(name, ctl, {})
            except Exception as exc:  # a refused combination is a row, not the end
                rows.append({"scenario": name, "controller": ctl, "status": f"error: {exc}",
                             "rmse_m": None, "along_track_rmse_m": None,
                             "cross_track_rmse_m": None, "bank_mean_deg": None,
                             "coordinated_bank_deg": None, "worst_saturation": None,
                             "worst_saturation_actuator": None, "power_W": None,
                             "realtime_factor": None})
                continue
            if a.half_step is not None and (not a.half_step or ctl in a.half_step):
                from fwa_mj import load_scenario
                from fwa_mj.plants.mujoco.config import physics_step

                sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml", VARIANTS[ctl])
                dt = physics_step(sc.plant.mujoco)
                half = fly(name, ctl, {"plant.mujoco.timestep_s": dt / 2})
                r0, r1 = row["rmse_m"], half["rmse_m"]
                s0, s1 = row["worst_saturation"] or 0.0, half["worst_saturation"] or 0.0
                row["half_step"] = {"rmse_m": r1, "rmse_ratio": r1 / r0 if r0 and r1 else None,
                                    "saturation_change_pp": 100 * (s1 - s0)}
            print(f"  {row['status']}, RMSE {_fmt(row['rmse_m'], '.3f')} m", file=sys.stderr)
            rows.append(row)
    table = markdown(rows)
    print(table)
    if a.md:
        import platform

        cmd = "python tools/flapping_table.py " + " ".join(argv if argv is not None
                                                          else sys.argv[1:])
        a.md.write_text(
            "# Flapping results\n\n"
            "Every flapping scenario flown by each controller on the truth state, MuJoCo plant, "
            "flapping mode, default physics step (docs/autopilot.md, \"Results\"). Generated by "
            f"`{cmd.strip()}` on {platform.machine()} with {os.cpu_count()} CPUs; the RT factor "
            "is the flight's simulated over wall seconds in that one process (the first flight "
            "of a process pays its kernels' loading). `ornithopter_tecs+ladrc` is the "
            "autopilot's LADRC option; `ladrc_mpc` the article's controller with the settings "
            "each scenario file gives it. A half-step column: the same flight at half the "
            "physics step, its RMSE ratio and the change of the worst actuator's share at a "
            "bound.\n\n" + table)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
