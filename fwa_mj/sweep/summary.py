"""A sweep's rows and what they add up to: the CSV, the summary (success rate, RMSE
percentiles, worst cases, failure dependence per parameter) and its Markdown."""

from __future__ import annotations

import csv
import io
import json
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from fwa_mj.columns import METRICS, TERMINAL_WIDTH, Column, format_value
from fwa_mj.sweep.study import Study, is_number, sample_scenario

__all__ = ["METRIC_COLUMNS", "STATUSES", "SUMMARY_VERSION", "sample_row", "csv_text",
           "failure_dependence", "summarize", "summary_markdown"]

SUMMARY_VERSION = 1
STATUSES = ("completed", "diverged", "invalid", "error")


# ------------------------------------------------------------------------------ rows, CSV

_RMSE = METRICS["position_rmse_norm_m"]
#: The CSV's metric columns, in order (:mod:`fwa_mj.columns`); the position RMSE norm is
#: position_rmse_m here (and in the summary), as in every sweep file written so far.
METRIC_COLUMNS: tuple[Column, ...] = (
    METRICS["t_end_s"], _RMSE.renamed("position_rmse_m"),
    *(METRICS[name] for name in (
        "position_rmse_x_m", "position_rmse_y_m", "position_rmse_z_m", "position_max_error_m",
        "attitude_rmse_roll_rad", "attitude_rmse_pitch_rad", "attitude_rmse_yaw_rad",
        "force_rms_N", "torque_rms_Nm", "saturation_fraction", "mpc_fallbacks",
        # the MuJoCo plant's actuators in either actuation mode (empty on the reduced plant)
        "actuator_saturation_max_fraction", "actuator_saturation_max_actuator",
        "actuator_rate_limit_max_fraction", "actuator_torque_limit_max_fraction",
        "residual_force_rms_N", "residual_moment_rms_Nm", "wing_power_left_W",
        "wing_power_right_W", "elevator_rms_deg", "rudder_rms_deg", "bank_mean_deg")))


def sample_row(study: Study, index: int, seed: int, values: Mapping[str, Any], status: str,
               reason: str, metrics: Mapping[str, Any] | None) -> dict[str, Any]:
    """Sample `index`'s row: its seed, parameter values, exit status, the metric columns and
    whether it counts as a success."""
    row: dict[str, Any] = {"sample": index, "seed": seed, "params": dict(values),
                           "status": status, "reason": reason}
    for col in METRIC_COLUMNS:
        row[col.name] = col.get(metrics)
    thr = study.config.success_rmse_m
    rmse = row["position_rmse_m"]
    row["success"] = bool(status == "completed" and (thr is None or (rmse is not None
                                                                      and rmse <= thr)))
    return row


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return str(v)


def csv_text(study: Study, rows: Sequence[Mapping[str, Any]]) -> str:
    """The CSV of `rows` sorted by sample index (no wall-clock columns)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [p.name for p in study.params]
    w.writerow(["sample", "seed", *names, "status", "success", "reason",
                *[c.name for c in METRIC_COLUMNS]])
    for r in sorted(rows, key=lambda r: int(r["sample"])):
        w.writerow([_cell(r["sample"]), _cell(r["seed"]),
                    *[_cell(r["params"].get(n)) for n in names],
                    _cell(r["status"]), _cell(r["success"]), _cell(r["reason"]),
                    *[_cell(r.get(c.name)) for c in METRIC_COLUMNS]])
    return buf.getvalue()


# ------------------------------------------------------------------------------ analysis


def _ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of x, ties at their mid-rank, all NaN if x holds a NaN: the numbers of
    ``scipy.stats.rankdata(x)`` (method "average"), without importing scipy.stats, which
    took about half a second of the sweep's serial tail (docs/performance.md, "Sweeps")."""
    a = np.asarray(x, dtype=float).reshape(-1)
    if np.isnan(a).any():
        return np.full(a.size, np.nan)
    order = np.argsort(a, kind="mergesort")
    s = a[order]
    # [starts[g], starts[g + 1]) are the sorted positions of tie group g
    starts = np.flatnonzero(np.concatenate(([True], s[1:] != s[:-1], [True])))
    mid = (starts[:-1] + 1 + starts[1:]) / 2.0  # mean of the ordinal ranks start+1 .. end
    out = np.empty(a.size)
    out[order] = np.repeat(mid, np.diff(starts))
    return out


def failure_dependence(study: Study, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per parameter, how well its value separates failures from successes.

    Numeric parameters: the rank-based AUC (Mann-Whitney U / (n_fail n_ok), ties at mid-rank)
    of value vs failure: 0.5 means no dependence, 1 failures at the high values, 0 at the low
    ones; strength = |AUC - 0.5|. Other parameters: the failure rate per value.
    """
    fail = np.array([not r["success"] for r in rows], bool)
    n_fail, n_ok = int(fail.sum()), int((~fail).sum())
    out: dict[str, Any] = {"failures": n_fail, "successes": n_ok, "parameters": [],
                           "strongest": None}
    if n_fail == 0:
        out["note"] = "no failures"
        return out
    if n_ok == 0:
        out["note"] = "every sample failed: nothing to compare the failures with"
        return out
    out["note"] = ""
    entries: list[dict[str, Any]] = []
    for p in study.params:
        vals = [r["params"].get(p.name) for r in rows]
        if all(is_number(v) for v in vals):
            x = np.array(vals, float)
            rk = _ranks(x)
            auc = (float(rk[fail].sum()) - n_fail * (n_fail + 1) / 2) / (n_fail * n_ok)
            entries.append({"name": p.name, "auc": auc, "strength": abs(auc - 0.5),
                            "direction": ("failures at high values" if auc > 0.5 else
                                          "failures at low values" if auc < 0.5 else "none"),
                            "failed_median": float(np.median(x[fail])),
                            "ok_median": float(np.median(x[~fail]))})
        else:
            rates: dict[str, list[int]] = {}
            for v, f in zip(vals, fail, strict=True):
                rates.setdefault(json.dumps(v), [0, 0])
                rates[json.dumps(v)][0] += int(f)
                rates[json.dumps(v)][1] += 1
            by_value = {k: n / m for k, (n, m) in rates.items()}
            entries.append({"name": p.name, "auc": None,
                            "strength": (max(by_value.values()) - min(by_value.values())) / 2,
                            "direction": "categorical", "failure_rate_by_value": by_value})
    entries.sort(key=lambda e: (-e["strength"], e["name"]))
    out["parameters"] = entries
    out["strongest"] = entries[0]["name"] if entries and entries[0]["strength"] > 0 else None
    return out


def _rmse_dependence(study: Study, rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Spearman rank correlation of each numeric parameter with the RMSE (completed rows)."""
    ok = [r for r in rows if r["status"] == "completed" and r["position_rmse_m"] is not None]
    out: list[dict[str, Any]] = []
    if len(ok) < 3:
        return out
    y = _ranks(np.array([r["position_rmse_m"] for r in ok], float))
    for p in study.params:
        vals = [r["params"].get(p.name) for r in ok]
        if not all(is_number(v) for v in vals):
            continue
        x = _ranks(np.array(vals, float))
        if np.std(x) == 0 or np.std(y) == 0:
            rho = None
        else:
            rho = float(np.corrcoef(x, y)[0, 1])
        out.append({"name": p.name, "spearman": rho})
    out.sort(key=lambda e: -abs(e["spearman"] or 0.0))
    return out


def _percentiles(xs: Sequence[float]) -> dict[str, Any]:
    if not xs:
        return {"n": 0, "p50": None, "p90": None, "p99": None, "max": None}
    a = np.asarray(xs, float)
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def summarize(study: Study, rows: Sequence[Mapping[str, Any]], timing: Mapping[str, Any],
              files: Mapping[str, str], command: str) -> dict[str, Any]:
    """The summary dict (JSON) of a finished sweep."""
    rows = sorted(rows, key=lambda r: int(r["sample"]))
    counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
    n_ok = sum(bool(r["success"]) for r in rows)
    completed = [r for r in rows if r["status"] == "completed"]
    thr = study.config.success_rmse_m
    refly = f"{command} --sample"

    def case(r: Mapping[str, Any]) -> dict[str, Any]:
        flags = "".join(f" {f}" for f in refly_flags(study, int(r["sample"])))
        return {"sample": r["sample"], "status": r["status"], "reason": r["reason"],
                "position_rmse_m": r["position_rmse_m"], "t_end_s": r["t_end_s"],
                "params": r["params"], "command": f"{refly} {r['sample']}{flags}"}

    # failures: the worst kind first (an error, then invalid, diverged, then completed but
    # above the RMSE threshold), within a kind the earliest end (t_end_s) first
    order = {s: i for i, s in enumerate(("error", "invalid", "diverged", "completed"))}
    failures = sorted((r for r in rows if not r["success"]),
                      key=lambda r: (order[r["status"]], r["t_end_s"] or 0.0, r["sample"]))
    worst_completed = sorted(completed, key=lambda r: (-(r["position_rmse_m"] or 0.0),
                                                       r["sample"]))
    from fwa_mj.manifest import build_manifest

    return {
        "sweep_summary_version": SUMMARY_VERSION,
        "sweep": study.name,
        "description": study.config.description,
        "sweep_file": str(study.path),
        "base_scenario": str(study.scenario_path),
        "plant": study.base.plant.kind,
        "controller": study.base.controller.kind,
        "duration_s": study.base.duration_s,
        "samples": study.total,
        "seed": study.config.seed,
        "definition_sha256": study.definition_sha256,
        "parameters": [p.describe() for p in study.params],
        "counts": counts,
        "success": {"criterion": "completed" + (f" and position RMSE <= {thr:g} m"
                                                if thr is not None else ""),
                    "successes": n_ok, "rate": n_ok / len(rows) if rows else None},
        "position_rmse_m": _percentiles([r["position_rmse_m"] for r in completed
                                         if r["position_rmse_m"] is not None]),
        "position_max_error_m": _percentiles([r["position_max_error_m"] for r in completed
                                              if r["position_max_error_m"] is not None]),
        "worst_failures": [case(r) for r in failures[:study.config.worst]],
        "worst_completed": [case(r) for r in worst_completed[:study.config.worst]],
        "failure_dependence": failure_dependence(study, rows),
        "rmse_dependence": _rmse_dependence(study, rows),
        "timing": dict(timing),
        "files": dict(files),
        "base_manifest": build_manifest(study.base, study.scenario_path),
    }


def refly_flags(study: Study, index: int) -> list[str]:
    """The flags `fwa-mj sweep --sample index` needs to fly that sample alone: --allow-code
    when its scenario names Python code (README "Security")."""
    from fwa_mj.security import ALLOW_FLAG, scenario_code

    try:
        sc = sample_scenario(study, index)
    except Exception:  # noqa: BLE001 - an invalid sample: its base scenario says what it runs
        sc = study.base
    return [ALLOW_FLAG] if scenario_code(sc) or scenario_code(study.base) else []


def _params_text(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k} = {format_value(v)}" for k, v in params.items()) or "-"


def summary_markdown(s: Mapping[str, Any]) -> str:
    """The summary as Markdown (also what the CLI prints)."""
    c, succ = s["counts"], s["success"]
    lines = [f"## Sweep {s['sweep']}: {s['samples']} samples", "",
             *_wrap(f"{s['description']}"),
             *_wrap(f"Base scenario `{s['base_scenario']}` on plant {s['plant']}, controller "
                    f"{s['controller']}, {s['duration_s']:g} s per sample, seed {s['seed']}."),
             "",
             *_wrap(f"**Success** ({succ['criterion']}): {succ['successes']}/{s['samples']} = "
                    f"{100 * (succ['rate'] or 0):.1f} %; "
                    + ", ".join(f"{c[k]} {k}" for k in STATUSES) + "."),
             ""]
    pr = s["position_rmse_m"]
    lines += ["| position RMSE over completed samples (m) | p50 | p90 | p99 | max |",
              "|---|---|---|---|---|",
              f"| {pr['n']} samples | "
              + " | ".join(_RMSE.format(pr[k], unit=False) for k in ("p50", "p90", "p99", "max"))
              + " |", ""]
    fd = s["failure_dependence"]
    lines.append("### What the failures depend on")
    lines.append("")
    if fd["note"]:
        lines += [fd["note"].capitalize() + ".", ""]
    else:
        lines += ["Rank AUC of each parameter's value against failure (0.5: no dependence; "
                  "strength = |AUC - 0.5|).", "",
                  "| parameter | AUC | strength | direction | median (failed / ok) |",
                  "|---|---|---|---|---|"]
        for e in fd["parameters"]:
            if e["auc"] is None:
                rates = ", ".join(f"{k}: {100 * v:.0f} %"
                                  for k, v in e["failure_rate_by_value"].items())
                strength = format_value(e["strength"], digits=3)
                lines.append(f"| {e['name']} | - | {strength} | failure rate "
                             f"{rates} | - |")
            else:
                lines.append(f"| {e['name']} | {e['auc']:.3f} | {e['strength']:.3f} | "
                             f"{e['direction']} | {format_value(e['failed_median'])} / "
                             f"{format_value(e['ok_median'])} |")
        lines.append("")
    rd = [e for e in s["rmse_dependence"] if e["spearman"] is not None]
    if rd:
        lines += ["### What the RMSE depends on (completed samples)", "",
                  "| parameter | Spearman rank correlation with the position RMSE |",
                  "|---|---|"]
        lines += [f"| {e['name']} | {e['spearman']:+.3f} |" for e in rd]
        lines.append("")
    for title, key in (("Worst failures (the worst status first, then the earliest end)",
                        "worst_failures"),
                       ("Highest RMSE among completed samples", "worst_completed")):
        cases = s[key]
        if not cases:
            continue
        lines += [f"### {title}", ""]
        for w in cases:  # a list, not a table: parameters and commands are long
            rmse = _RMSE.format(w["position_rmse_m"], unit=False)
            ended = format_value(w["t_end_s"], " s")
            lines += _wrap(f"- sample {w['sample']}: {w['status']}, ended at t = {ended}, "
                           f"RMSE {rmse} m" + (f"; {w['reason']}" if w["reason"] else ""))
            lines += _wrap(f"parameters: {_params_text(w['params'])}", indent="  ")
            lines += [f"  refly: `{w['command']}`"]
        lines.append("")
    t = s["timing"]
    rate = format_value(t["samples_per_minute"], digits=3)
    lines += ["### Timing", "",
              *_wrap(f"{t['samples_flown']} samples flown in {t['wall_s']:.1f} s on "
                     f"{t['backend']} ({t['workers']} workers): {rate} samples/min"
                     + (f"; {t['resumed_rows']} rows resumed from the journal"
                        if t['resumed_rows'] else "") + "."), ""]
    return "\n".join(lines)


def _wrap(text: str, indent: str = "") -> list[str]:
    """A paragraph in lines of at most TERMINAL_WIDTH characters (Markdown joins them); a
    ``name = value`` pair is never split."""
    glue = "\x00=\x00"  # as long as " = ", without its spaces
    lines = textwrap.wrap(text.replace(" = ", glue), width=TERMINAL_WIDTH,
                          initial_indent=indent,
                          subsequent_indent=indent or "  " if text.startswith("- ") else indent,
                          break_on_hyphens=False, break_long_words=False)
    return [line.replace(glue, " = ") for line in lines] or [""]
