"""Static reports of runs, compare tables and sweeps: a PNG and a one-page Markdown beside them.

``fwa-mj report`` takes a run (its ``.metrics.json``, its ``.manifest.json`` or a folder
holding one run's files), a compare table (``<scenario>.compare.json``) or a sweep
(``<sweep>.summary.json`` or ``<sweep>.csv``) and writes ``<stem>.report.png`` and
``<stem>.report.md`` next to it (matplotlib: ``pip install -e ".[figures]"``).

A run's time histories are not in its metrics. They are re-flown from the run's manifest
(:func:`fwa_mj.manifest.scenario_from_manifest` and :func:`fwa_mj.sim.simulate`), which is
deterministic and flies the same run bit for bit, rather than read back from the ``.rrd``: a
run written with ``--no-record`` has none, reading a recording back needs Rerun's catalog
server (an extra of rerun-sdk) and ties the report to the recording's entity layout, and the
re-flown :class:`~fwa_mj.sim.RunResult` has everything (the LESO states, the true disturbance,
the commands and limits) at full precision. The re-flown metrics are checked against the stored
ones; a mismatch (a run from another version of the code) is said in the report. Markdown, not
HTML: it renders where runs are looked at (GitHub, CI artefact viewers, any editor), diffs as
text and needs no assets beyond the PNG.
"""

from __future__ import annotations

import io
import json
import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fwa_mj.outputs import atomic_write_bytes, atomic_write_text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from fwa_mj.sim import RunResult

__all__ = ["ReportError", "ReportFiles", "write_report", "run_report", "compare_report",
           "sweep_report", "find_input"]

AXES = ("x", "y", "z")
METRICS_SUFFIX, MANIFEST_SUFFIX = "metrics.json", "manifest.json"
COMPARE_SUFFIX, SUMMARY_SUFFIX = ".compare.json", ".summary.json"
#: the stored metrics a re-flown run must reproduce to count as the same run
_SAME_RUN_KEYS = (("status",), ("t_end_s",), ("position_rmse_m", "norm"))
_DPI = 100


class ReportError(ValueError):
    """An input the report cannot use (bad input: exit code 2), naming the file."""


@dataclass(frozen=True)
class ReportFiles:
    """What a report wrote: the PNG and the Markdown page, and what it was made from."""

    kind: str  # "run", "compare" or "sweep"
    source: Path
    png: Path
    markdown: Path
    notes: tuple[str, ...] = ()


# --------------------------------------------------------------------------- inputs


def _stem(path: Path, suffix: str) -> str:
    """'<stem>.' of a file named '<stem>.<suffix>' ('' for a bare '<suffix>')."""
    return path.name[: len(path.name) - len(suffix)]


def find_input(path: Path) -> tuple[str, Path]:
    """(kind, file) of a report argument: a run's metrics or manifest, a compare JSON, a
    sweep summary or CSV, or a folder holding exactly one of these."""
    if not path.exists():
        raise ReportError(f"{path}: no such file or folder")
    if path.is_dir():
        found = [(k, f) for f in sorted(path.iterdir()) if f.is_file()
                 for k in [_kind_of_name(f)] if k is not None]
        runs = [(k, f) for k, f in found if k == "run" and f.name.endswith(METRICS_SUFFIX)]
        manifests = [(k, f) for k, f in found if f.name.endswith(MANIFEST_SUFFIX)]
        tables = [(k, f) for k, f in found if k in ("compare", "sweep")
                  and not f.name.endswith(".csv")]
        choices = tables or runs or manifests
        if len(choices) != 1:
            names = ", ".join(f.name for _, f in choices) or "no run, compare or sweep file"
            raise ReportError(f"{path}: expected a folder holding one run (or one compare "
                              f"table or sweep summary), found {names}; name the file")
        return choices[0]
    kind = _kind_of_name(path)
    if kind is None:
        raise ReportError(f"{path}: expected a run's .metrics.json or .manifest.json, a "
                          f".compare.json, a sweep's .summary.json or .csv, or a folder")
    return kind, path


def _kind_of_name(f: Path) -> str | None:
    name = f.name
    if name.endswith(COMPARE_SUFFIX):
        return "compare"
    if name.endswith(SUMMARY_SUFFIX) or name.endswith(".csv"):
        return "sweep"
    if name.endswith(METRICS_SUFFIX) or name.endswith(MANIFEST_SUFFIX):
        return "run"
    return None


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ReportError(f"{path}: cannot read it as JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ReportError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _pyplot() -> Any:
    try:
        import matplotlib
    except ImportError as exc:
        raise ReportError("fwa-mj report needs matplotlib: pip install -e \".[figures]\"") \
            from exc
    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Figure, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=_DPI)
    atomic_write_bytes(path, buf.getvalue())


# --------------------------------------------------------------------------- one run


def _dig(m: Mapping[str, Any] | None, keys: Sequence[str]) -> Any:
    for k in keys:
        if not isinstance(m, Mapping):
            return None
        m = m.get(k)
    return m


def refly(manifest: Path, stored: Mapping[str, Any] | None, *,
          allow_code: bool = False) -> tuple[RunResult, list[str]]:
    """The run of `manifest` flown again, and what differs from its stored metrics; a
    manifest naming Python code is refused (ConfigError) unless `allow_code`.

    An interrupted run is flown to the period it was interrupted at."""
    from fwa_mj.manifest import scenario_from_manifest
    from fwa_mj.metrics import compute_metrics
    from fwa_mj.security import require_code_allowed
    from fwa_mj.sim import simulate

    sc = scenario_from_manifest(manifest)
    require_code_allowed([sc], str(manifest), allow_code=allow_code)
    stop = None
    if stored is not None and stored.get("status") == "interrupted" and \
            isinstance(stored.get("t_end_s"), (int, float)):
        periods = int(round(float(stored["t_end_s"]) / sc.control_period_s))
        calls = iter(range(10**12))
        stop = lambda: next(calls) >= periods  # noqa: E731  (polled once per period)
    res = simulate(sc, stop=stop)
    notes: list[str] = []
    if stored is not None:
        again = compute_metrics(res)
        for keys in _SAME_RUN_KEYS:
            a, b = _dig(stored, keys), _dig(again, keys)
            same = a == b or (isinstance(a, float) and isinstance(b, float)
                              and math.isclose(a, b, rel_tol=1e-9))
            if not same and not (keys == ("status",) and a == "interrupted"):
                notes.append(f"re-flown {'.'.join(keys)} = {b} differs from the stored {a} "
                             f"(a run of another version of the code?); the figures show "
                             f"the re-flown run")
    return res, notes


def _run_paths(path: Path) -> tuple[Path, Path | None, str]:
    """(manifest, metrics or None, stem) of a run's metrics or manifest file."""
    if path.name.endswith(METRICS_SUFFIX):
        stem = _stem(path, METRICS_SUFFIX)
        manifest = path.with_name(stem + MANIFEST_SUFFIX)
        if not manifest.is_file():
            raise ReportError(f"{path}: its manifest {manifest.name} is not beside it (the "
                              f"report re-flies the run from it)")
        return manifest, path, stem
    stem = _stem(path, MANIFEST_SUFFIX)
    metrics = path.with_name(stem + METRICS_SUFFIX)
    return path, (metrics if metrics.is_file() else None), stem


def _shade(ax: Any, t: np.ndarray, mask: np.ndarray, label: str | None) -> None:
    if mask.any():
        ax.fill_between(t, 0, 1, where=mask, transform=ax.get_xaxis_transform(),
                        color="0.85", step="post", label=label, zorder=0)


def _window_ylim(ax: Any, y: np.ndarray, win: np.ndarray, margin: float = 0.15) -> None:
    """Scale the y axis to the metrics window (the start-up transient would flatten the
    rest); nothing when the window holds no finite value."""
    inside = y[win]
    inside = inside[np.isfinite(inside)]
    if inside.size == 0:
        return
    lo, hi = float(inside.min()), float(inside.max())
    pad = margin * max(hi - lo, 1e-12)
    ax.set_ylim(lo - pad, hi + pad)


def run_figure(res: RunResult, metrics: Mapping[str, Any]) -> Figure:
    """The one-page figure of a run: path (top and side views) vs reference, position error,
    attitude vs reference, force and moment commands with their limits and saturation, and
    the LESO's z3 against the true total disturbance (or the true disturbance alone)."""
    from fwa_mj.metrics import saturation_axes

    plt = _pyplot()
    sc = res.scenario
    t = res.t
    fig, ax = plt.subplots(4, 2, figsize=(12, 14), constrained_layout=True)
    title = (f"{sc.name}: plant {sc.plant.kind}, controller {sc.controller.kind}, seed "
             f"{sc.seed} - {res.status.value}" + (f" ({res.reason})" if res.reason else ""))
    fig.suptitle(title, fontsize=12)
    for a, (i, j, name) in zip(ax[0], ((0, 1, "top view"), (0, 2, "side view")), strict=True):
        a.plot(res.p_ref[:, i], res.p_ref[:, j], color="0.5", ls="--", lw=1.5, marker="+",
               markevery=[-1] if res.n else [], ms=12, label="reference (+ at the end)")
        a.plot(res.p_W[:, i], res.p_W[:, j], color="C0", lw=1.0, label="flown")
        if res.n:
            a.plot(*res.p_W[0, [i, j]], "o", color="C2", label="start")
            a.plot(*res.p_W[-1, [i, j]], "s", color="C3", label="end")
        a.set_xlabel(f"{AXES[i]} (m)")
        a.set_ylabel(f"{AXES[j]} (m)")
        a.set_title(f"path, {name}")
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=8)
    err = res.p_W - res.p_ref
    win = t >= sc.evaluation_start_s
    a = ax[1, 0]
    for i, name in enumerate(AXES):
        a.plot(t, err[:, i] * 1e3, lw=0.8, label=f"e{name}")
    a.plot(t, np.linalg.norm(err, axis=1) * 1e3, color="k", lw=1.0, label="|e|")
    a.axvline(sc.evaluation_start_s, color="0.6", ls=":", label="metrics window")
    a.set_ylabel("position error (mm)")
    _window_ylim(a, err * 1e3, win)
    a.set_title("position error (flown - reference), scaled to the metrics window")
    a.legend(fontsize=8, ncol=5)
    a = ax[1, 1]
    yaw_ax = a.twinx()  # yaw follows the heading round a helix: its own scale
    for i, name in enumerate(("roll", "pitch", "yaw")):
        on = yaw_ax if i == 2 else a
        on.plot(t, np.degrees(res.euler[:, i]), color=f"C{i}", lw=0.9, label=name)
        if np.isfinite(res.euler_ref[:, i]).any():
            on.plot(t, np.degrees(res.euler_ref[:, i]), color=f"C{i}", ls="--", lw=0.9,
                    label=f"{name} ref")
    a.set_ylabel("roll, pitch (deg)")
    yaw_ax.set_ylabel("yaw (deg, right)", color="C2")
    a.set_title("attitude vs the controller's reference (dashed)")
    handles = a.get_legend_handles_labels()
    more = yaw_ax.get_legend_handles_labels()
    a.legend(handles[0] + more[0], handles[1] + more[1], fontsize=8, ncol=3)
    F_sat, M_sat = saturation_axes(res)
    lim = sc.plant.limits
    for a, cmd, limits, sat, unit, what in (
            (ax[2, 0], res.F_cmd, lim.force_N, F_sat, "N", "force F_B"),
            (ax[2, 1], res.M_cmd, lim.moment_Nm, M_sat, "N m", "moment M_B")):
        _shade(a, t, np.asarray(sat.any(axis=1)), "an axis at its limit")
        for i, name in enumerate(AXES):
            a.plot(t, cmd[:, i], color=f"C{i}", lw=0.8, label=f"{name}")
            a.axhline(limits[i], color=f"C{i}", ls=":", lw=0.8)
            a.axhline(-limits[i], color=f"C{i}", ls=":", lw=0.8)
        frac = float(np.mean(sat.any(axis=1))) if res.n else 0.0
        a.set_ylabel(f"command ({unit})")
        a.set_title(f"commanded {what} (limits dotted)\nan axis at its limit on "
                    f"{100 * frac:.1f} % of the periods (shaded)", fontsize=10)
        a.legend(fontsize=8, ncol=4)
    a = ax[3, 0]
    eso_z = res.telemetry.get("eso_z")
    for i, name in enumerate(AXES):
        a.plot(t, res.disturbance_true[:, i], color=f"C{i}", lw=0.8, alpha=0.6,
               label=f"true {name}")
        if eso_z is not None:
            a.plot(t, eso_z[:, i, 2], color=f"C{i}", ls="--", lw=1.0, label=f"z3 {name}")
    a.set_ylabel("total disturbance (m/s^2)")
    _window_ylim(a, res.disturbance_true, win)
    a.set_title("LESO z3 (dashed) vs the true total disturbance" if eso_z is not None
                else "true total disturbance (no LESO in this controller)")
    a.legend(fontsize=8, ncol=3)
    for a in ax[1:, :].flat:
        a.set_xlabel("t (s)")
        a.grid(alpha=0.3)
    ax[3, 1].axis("off")
    text = "\n".join(textwrap.fill(line, 78, subsequent_indent=" " * 28)
                     for line in _metrics_text(metrics).splitlines())
    ax[3, 1].text(0.0, 1.0, text, va="top", family="monospace", fontsize=7.5,
                  transform=ax[3, 1].transAxes)
    return fig


def _metrics_text(metrics: Mapping[str, Any]) -> str:
    from fwa_mj.summary import summary_table

    return summary_table(dict(metrics))


def run_report(path: Path, *, allow_code: bool = False) -> ReportFiles:
    """Report one run from its metrics or manifest file (see the module docstring)."""
    from fwa_mj.metrics import compute_metrics

    manifest, metrics_path, stem = _run_paths(path)
    stored = _read_json(metrics_path) if metrics_path is not None else None
    res, notes = refly(manifest, stored, allow_code=allow_code)
    metrics = stored if stored is not None and not notes else compute_metrics(res)
    png = path.with_name(stem + "report.png")
    md = path.with_name(stem + "report.md")
    plt = _pyplot()
    fig = run_figure(res, metrics)
    try:
        _save(fig, png)
    finally:
        plt.close(fig)
    sc = res.scenario
    lines = [f"# {sc.name}: {sc.plant.kind} plant, {sc.controller.kind}", "",
             f"{sc.description}", "",
             f"Status **{res.status.value}**" + (f": {res.reason}" if res.reason else "")
             + f" after {res.t_end_s:g} s of {sc.duration_s:g} s.", "",
             "```", _metrics_text(metrics), "```", "",
             f"![{sc.name}]({png.name})", "",
             f"Re-flown from `{manifest.name}` (seed {sc.seed})"
             + ("; the re-flown metrics equal the stored ones." if stored is not None
                and not notes else "."), ""]
    lines += [f"> {n}" for n in notes]
    atomic_write_text(md, "\n".join(lines) + "\n")
    return ReportFiles("run", path, png, md, tuple(notes))


# --------------------------------------------------------------------------- compare


#: (column name in the compare table, panel title, scale, unit)
_COMPARE_PANELS = (("position_rmse_norm_m", "position RMSE", 1e3, "mm"),
                   ("position_max_error_m", "position max error", 1e3, "mm"),
                   ("saturation_fraction", "periods at an actuator limit", 100.0, "%"))


def compare_report(path: Path) -> ReportFiles:
    """Bars with error bars (std over seeds) per controller and plant of a compare table."""
    table = _read_json(path)
    rows = table.get("rows")
    if "compare_version" not in table or not isinstance(rows, list) or not rows:
        raise ReportError(f"{path}: expected a fwa-mj compare table with rows")
    plt = _pyplot()
    controllers = list(dict.fromkeys(str(r["controller"]) for r in rows))
    plants = list(dict.fromkeys(str(r["plant"]) for r in rows))
    fig, axes = plt.subplots(1, len(_COMPARE_PANELS), figsize=(4.5 * len(_COMPARE_PANELS), 4.5),
                             constrained_layout=True)
    width = 0.8 / len(plants)
    for a, (col, title, scale, unit) in zip(axes, _COMPARE_PANELS, strict=True):
        for j, plant in enumerate(plants):
            means, stds = [], []
            for c in controllers:
                row = next((r for r in rows if r["plant"] == plant and r["controller"] == c),
                           None)
                stats = (row or {}).get("values", {}).get(col, {})
                m, s = stats.get("mean"), stats.get("std")
                means.append(np.nan if m is None else m * scale)
                stds.append(0.0 if s is None else s * scale)
            x = np.arange(len(controllers)) + (j - (len(plants) - 1) / 2) * width
            a.bar(x, means, width, yerr=stds, capsize=4, color=f"C{j}", label=plant)
        a.set_xticks(np.arange(len(controllers)), controllers)
        a.set_ylabel(unit)
        a.set_title(title)
        a.grid(axis="y", alpha=0.3)
        a.legend(title="plant", fontsize=8)
    seeds = table.get("seeds", [])
    fig.suptitle(f"{table.get('scenario')}: compare over seeds {seeds} (bars: mean; "
                 f"error bars: std over seeds)", fontsize=11)
    stem = _stem(path, ".json")
    png, md = path.with_name(stem + ".report.png"), path.with_name(stem + ".report.md")
    try:
        _save(fig, png)
    finally:
        plt.close(fig)
    from fwa_mj.compare import table_markdown

    atomic_write_text(md, table_markdown(table) + f"\n![compare]({png.name})\n")
    return ReportFiles("compare", path, png, md)


# --------------------------------------------------------------------------- sweep


def _sweep_rows(csv_path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """(parameter names, rows) of a sweep CSV: the parameters sit between 'seed' and
    'status' (fwa_mj.sweep.summary.csv_text)."""
    import csv

    try:
        with csv_path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            head = list(reader.fieldnames or [])
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ReportError(f"{csv_path}: cannot read the sweep CSV: {exc}") from exc
    if "seed" not in head or "status" not in head or "position_rmse_m" not in head:
        raise ReportError(f"{csv_path}: expected a fwa-mj sweep CSV (columns sample, seed, "
                          f"parameters..., status, ..., position_rmse_m)")
    return head[head.index("seed") + 1: head.index("status")], rows


def _number(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def sweep_report(path: Path) -> ReportFiles:
    """Outcome against each swept parameter: position RMSE of the completed samples, and
    the diverged (or otherwise failed) ones marked at the top of each panel."""
    if path.name.endswith(SUMMARY_SUFFIX):
        summary = _read_json(path)
        if "sweep_summary_version" not in summary:
            raise ReportError(f"{path}: expected a fwa-mj sweep summary")
        csv_path = path.with_name(_stem(path, SUMMARY_SUFFIX) + ".csv")
        if not csv_path.is_file():
            raise ReportError(f"{path}: its CSV {csv_path.name} is not beside it")
        stem = _stem(path, SUMMARY_SUFFIX)
    else:
        csv_path, stem = path, _stem(path, ".csv")
    names, rows = _sweep_rows(csv_path)
    if not names or not rows:
        raise ReportError(f"{csv_path}: no swept parameters or no samples")
    plt = _pyplot()
    ncol = min(3, len(names))
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.5 * ncol, 3.6 * nrow), squeeze=False,
                             constrained_layout=True)
    rmse = np.array([_number(r["position_rmse_m"]) for r in rows]) * 1e3
    status = [r["status"] for r in rows]
    ok = np.array([s == "completed" for s in status])
    top = np.nanmax(rmse[ok]) * 2 if ok.any() and np.isfinite(rmse[ok]).any() else 1.0
    for a, name in zip(axes.flat, names, strict=False):
        x = np.array([_number(r[name]) for r in rows])
        a.scatter(x[ok], rmse[ok], s=14, color="C0", label="completed")
        if (~ok).any():
            a.scatter(x[~ok], np.full(int((~ok).sum()), top), s=22, marker="x", color="C3",
                      label="diverged / failed (placed at the top)")
        a.set_xlabel(name)
        a.set_ylabel("position RMSE (mm)")
        if ok.any() and np.nanmin(rmse[ok]) > 0:
            a.set_yscale("log")
        a.grid(alpha=0.3)
    for a in list(axes.flat)[len(names):]:
        a.axis("off")
    axes.flat[0].legend(fontsize=8)
    n_ok = int(ok.sum())
    fig.suptitle(f"{stem}: {len(rows)} samples, {n_ok} completed, {len(rows) - n_ok} not",
                 fontsize=11)
    png, md = path.with_name(stem + ".report.png"), path.with_name(stem + ".report.md")
    try:
        _save(fig, png)
    finally:
        plt.close(fig)
    counts = {s: status.count(s) for s in dict.fromkeys(status)}
    atomic_write_text(md, f"# sweep {stem}\n\n{len(rows)} samples: "
                      + ", ".join(f"{n} {s}" for s, n in counts.items())
                      + f" (from `{csv_path.name}`).\n\n![outcome vs parameters]({png.name})\n")
    return ReportFiles("sweep", path, png, md)


def write_report(path: Path, *, allow_code: bool = False) -> ReportFiles:
    """The report of whatever `path` names (see :func:`find_input`). allow_code: a run whose
    manifest names Python code (a custom controller) is re-flown only when true (README
    "Security"); ConfigError otherwise."""
    kind, file = find_input(Path(path))
    if kind == "compare":
        return compare_report(file)
    if kind == "sweep":
        return sweep_report(file)
    return run_report(file, allow_code=allow_code)
