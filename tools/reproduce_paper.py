#!/usr/bin/env python3
"""Reproduce the article's Figs. 3-11 on both plants, with a report written from this run.

    python tools/reproduce_paper.py               # full runs -> docs/paper_reproduction.md,
                                                  #              docs/img/paper/*.png
    python tools/reproduce_paper.py --quick       # shortened runs (smoke test)
    python tools/reproduce_paper.py --out /tmp/x  # -> /tmp/x/paper_reproduction.md and
                                                  #    /tmp/x/img/paper/*.png

Flies the article's scenarios (scenarios/paper_*.yaml) with LADRC-MPC and the PID on the reduced
plant (the article's rigid-body model) and on the flapping-wing MuJoCo plant (which the article
did not have), plus the MuJoCo-only hover and gust scenarios. The runs are independent and go
to a process pool (--jobs, default 2). Every number in the report comes from these runs: the
table from compute_metrics, the findings from thresholds applied to the same metrics, so the
text stays true when the code changes and the script is re-run.

Needs matplotlib (`pip install -e .[figures]`); figures are drawn headlessly (Agg).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # one core per run: the pool supplies the parallelism

import argparse  # noqa: E402
import datetime  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Iterable  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fwa_mj import RunResult, compute_metrics, load_scenario, simulate  # noqa: E402
from fwa_mj.metrics import saturation_axes  # noqa: E402

Array = NDArray[np.float64]

# ----------------------------------------------------------------------------- the run matrix

PAPER_SCENARIOS = ("paper_altitude_step", "paper_spiral", "paper_spiral_disturbed",
                   "paper_spiral_noise")
MUJOCO_SCENARIOS = ("mujoco_hover", "mujoco_spiral")  # wingbeat-only and gust: MuJoCo plant only
CONTROLLERS = ("ladrc_mpc", "pid")
PLANTS = ("reduced", "mujoco")
QUICK_DURATION_S = {"paper_altitude_step": 4.0, "mujoco_hover": 3.0}  # others: the default below
QUICK_DEFAULT_DURATION_S = 5.0  # > the 2 s evaluation start, so every metric exists

CONTROLLER_LABEL = {"ladrc_mpc": "LADRC-MPC", "pid": "PID"}
COLOR = {"ladrc_mpc": "#1f5fb4", "pid": "#e66100"}  # blue / orange, colour-blind safe
REF_STYLE = {"color": "0.45", "ls": "--", "lw": 1.4}
FIG_WIDTH_IN, DPI = 12.0, 100  # 1200 px wide
IMG_DIR = Path("img") / "paper"
REPORT_NAME = "paper_reproduction.md"

CONVERGED_BAND_M = 0.05  # "converged": |e| stays below this from then on
SMALL_ERROR_M = 0.1  # "within a small area" (article on Fig. 6): max |e| after 2 s below this
SAME_FACTOR = 1.15  # two RMSEs within this factor are "about the same"
TINY = 1e-12  # table values below this are rounding noise
STABLE_TILT_DEG = 5.0  # "the attitude stays stable" (article on Figs. 7-8): |roll|, |pitch| below
PURE_LAG = 0.35  # an error is "almost a pure time lag" when delaying the reference leaves less


@dataclass(frozen=True)
class RunSpec:
    """One run of the matrix: a scenario file flown by one controller on one plant."""

    scenario: str
    plant: str
    controller: str

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.scenario, self.plant, self.controller)


def run_matrix() -> list[RunSpec]:
    specs = [RunSpec(s, p, c) for s in PAPER_SCENARIOS for p in PLANTS for c in CONTROLLERS]
    specs += [RunSpec(s, "mujoco", c) for s in MUJOCO_SCENARIOS for c in CONTROLLERS]
    return specs


def scenario_path(spec: RunSpec) -> Path:
    return ROOT / "scenarios" / f"{spec.scenario}.yaml"


def overrides(spec: RunSpec, quick: bool) -> dict[str, Any]:
    """The load_scenario overrides of a run (the test rebuilds a run from these)."""
    ov: dict[str, Any] = {"plant.kind": spec.plant, "controller.kind": spec.controller}
    if quick:
        ov["duration_s"] = QUICK_DURATION_S.get(spec.scenario, QUICK_DEFAULT_DURATION_S)
    return ov


@dataclass(frozen=True)
class Flown:
    spec: RunSpec
    res: RunResult
    metrics: dict[str, Any]


def fly(spec: RunSpec, quick: bool) -> Flown:
    """Load, fly and measure one run (executed in a worker process)."""
    sc = load_scenario(scenario_path(spec), overrides(spec, quick))
    res = simulate(sc)
    return Flown(spec, res, compute_metrics(res))


def fly_all(specs: list[RunSpec], quick: bool, jobs: int,
            log: Callable[[str], None]) -> dict[tuple[str, str, str], Flown]:
    # the MuJoCo runs are the long ones: start them first so the pool ends level
    order = sorted(specs, key=lambda s: (s.plant != "mujoco", s.scenario))
    out: dict[tuple[str, str, str], Flown] = {}
    if jobs <= 1:
        for s in order:
            out[s.key] = fly(s, quick)
            log(_run_line(out[s.key]))
        return out
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {s.key: pool.submit(fly, s, quick) for s in order}
        for key, fut in futures.items():
            out[key] = fut.result()
            log(_run_line(out[key]))
    return out


def _run_line(f: Flown) -> str:
    m = f.metrics
    rmse = m["position_rmse_m"]["norm"]
    return (f"  {f.spec.scenario:24s} {f.spec.plant:8s} {f.spec.controller:10s} "
            f"{m['status']:10s} rmse {_num(rmse)} m  ({m['wall_s']:.1f} s wall)")


# ----------------------------------------------------------------------------- derived numbers

def convergence_time(f: Flown, band_m: float = CONVERGED_BAND_M) -> float | None:
    """First time after which |p - p_ref| stays below band_m to the end (None: never)."""
    e = np.linalg.norm(f.res.p_W - f.res.p_ref, axis=1)
    if e.size == 0 or not np.isfinite(e[-1]) or e[-1] >= band_m:
        return None
    outside = np.nonzero(~(e < band_m))[0]
    return 0.0 if outside.size == 0 else float(f.res.t[outside[-1] + 1])


def equivalent_lag(f: Flown, max_lag_s: float = 0.2,
                   step_s: float = 0.001) -> tuple[float, float] | None:
    """(tau s, residual RMSE m): the pure delay tau that best explains the tracking error over
    the evaluation window, |p(t) - p_ref(t - tau)| minimised, and what is left after it."""
    r = f.res
    win = r.t >= r.scenario.evaluation_start_s
    if win.sum() < 10 or not np.all(np.isfinite(r.p_W[win])):
        return None
    best: tuple[float, float] | None = None
    for tau in np.arange(0.0, max_lag_s + step_s / 2, step_s):
        lagged = np.stack([np.interp(r.t[win] - tau, r.t, r.p_ref[:, i]) for i in range(3)],
                          axis=1)
        e = float(np.sqrt(np.mean(np.sum((r.p_W[win] - lagged) ** 2, axis=1))))
        if best is None or e < best[1]:
            best = (float(tau), e)
    return best


def deviation(a: Flown, b: Flown, t0: float | None = None,
              t1: float = math.inf) -> tuple[float, float] | None:
    """(RMS, max) of |p_a - p_b| over the common samples in [t0, t1) (t0 default: the
    evaluation start), m: how far one run's path moves away from another's (a disturbance's
    own effect, with the same reference and controller)."""
    n = min(a.res.n, b.res.n)
    start = a.res.scenario.evaluation_start_s if t0 is None else t0
    sel = (a.res.t[:n] >= start) & (a.res.t[:n] < t1)
    d = np.linalg.norm(a.res.p_W[:n][sel] - b.res.p_W[:n][sel], axis=1)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return None
    return float(np.sqrt(np.mean(d ** 2))), float(np.max(d))


def saturation_split(f: Flown) -> tuple[float, float]:
    """Share of control ticks with a commanded force at its limit, and with a torque at its
    limit (compute_metrics' saturation_fraction counts either)."""
    if f.res.n == 0:
        return (math.nan, math.nan)
    F_sat, M_sat = saturation_axes(f.res)
    return float(np.mean(F_sat.any(axis=1))), float(np.mean(M_sat.any(axis=1)))


def max_tilt_deg(f: Flown) -> tuple[float, float]:
    """Largest |roll| and |pitch| over the evaluation window, deg."""
    win = f.res.t >= f.res.scenario.evaluation_start_s
    e = f.res.euler[win]
    if e.shape[0] == 0:
        return (math.nan, math.nan)
    return (float(np.degrees(np.max(np.abs(e[:, 0])))),
            float(np.degrees(np.max(np.abs(e[:, 1])))))


def virtual_accel_rms(f: Flown) -> float:
    """RMS of the commanded virtual acceleration |U| over the evaluation window, m/s^2."""
    win = f.res.t >= f.res.scenario.evaluation_start_s
    u = f.res.U_W[win]
    u = u[np.all(np.isfinite(u), axis=1)]
    return float(np.sqrt(np.mean(np.sum(u ** 2, axis=1)))) if u.shape[0] else math.nan


def force_authority_mps2(f: Flown) -> float:
    """The horizontal acceleration one body axis's force limit allows, m/s^2."""
    sc = f.res.scenario
    return float(sc.plant.limits.force_N[0] / sc.aircraft.mass_kg)


# ----------------------------------------------------------------------------- formatting

def _num(x: float | None, digits: int = 4) -> str:
    """Table number: `digits` significant figures, '-' for a missing one."""
    if x is None or not math.isfinite(x):
        return "-"
    if x != 0 and abs(x) < TINY:
        return f"<{TINY:g}"  # rounding noise (e.g. the y axis of a symmetric hover)
    return f"{x:.{digits}g}"


def _mm(x_m: float | None) -> str:
    if x_m is None or not math.isfinite(x_m):
        return "n/a"
    v = 1000.0 * x_m
    return f"{v:.3g} mm" if v < 1000 else f"{x_m:.3g} m"


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.3g} %"


def run_label(f: Flown, extra: str = "") -> str:
    lab = CONTROLLER_LABEL[f.spec.controller]
    notes = [extra] if extra else []
    if f.metrics["status"] != "completed":
        notes.append(f"{f.metrics['status']} at {f.res.t_end_s:.2f} s")
    return lab + (f" ({', '.join(notes)})" if notes else "")


def rmse_note(f: Flown) -> str:
    return f"RMSE {_mm(f.metrics['position_rmse_m']['norm'])}"


# ----------------------------------------------------------------------------- figures

def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({
        "font.size": 11, "axes.titlesize": 12, "axes.labelsize": 11, "figure.titlesize": 14,
        "legend.fontsize": 10, "axes.grid": True, "grid.alpha": 0.3, "lines.linewidth": 1.5,
        "savefig.facecolor": "white", "figure.facecolor": "white",
    })
    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _mark_end(ax: Any, f: Flown, x: Array, y: Array) -> None:
    """A cross where a run that did not complete stopped."""
    if f.metrics["status"] != "completed" and x.size:
        ax.plot(x[-1:], y[-1:], "x", color=COLOR[f.spec.controller], ms=10, mew=2)


def _window_shade(ax: Any, f: Flown) -> None:
    t0 = f.res.scenario.evaluation_start_s
    ax.axvspan(0.0, t0, color="0.9", zorder=0, lw=0)


def _ylim_from_window(ax: Any, runs: Iterable[Flown], values: Callable[[Flown], Array],
                      pad: float = 1.25) -> bool:
    """Scale the y axis to what the runs do inside the metrics window (after the 2 s
    transient); True when something before the window is off-scale."""
    lo, hi, clipped = math.inf, -math.inf, False
    for f in runs:
        v = values(f)
        win = f.res.t >= f.res.scenario.evaluation_start_s
        vw, vb = v[win], v[~win]
        vw, vb = vw[np.isfinite(vw)], vb[np.isfinite(vb)]
        if vw.size:
            lo, hi = min(lo, float(vw.min())), max(hi, float(vw.max()))
    if not math.isfinite(lo):
        return False
    half = max(abs(lo), abs(hi)) * pad or 1e-3
    for f in runs:
        v = values(f)
        vb = v[(f.res.t < f.res.scenario.evaluation_start_s) & np.isfinite(v)]
        clipped |= bool(vb.size and np.max(np.abs(vb)) > half)
    ax.set_ylim(-half, half)
    return clipped


def fig_altitude_step(runs: dict, out: Path) -> Path:
    plt = _plt()
    fs = [runs[("paper_altitude_step", "reduced", c)] for c in CONTROLLERS]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(FIG_WIDTH_IN, 5.0))
    ref = fs[0].res
    target = float(ref.p_ref[-1, 2])
    for ax in (a1, a2):
        ax.plot(ref.t, ref.p_ref[:, 2], label="reference $z_d$", **REF_STYLE)
        for f in fs:
            st = f.metrics.get("step") or {}
            note = (f"overshoot {_num(st.get('overshoot_pct'), 3)} %, "
                    f"2 % settling {_num(st.get('settling_time_s'), 3)} s")
            ax.plot(f.res.t, f.res.p_W[:, 2], color=COLOR[f.spec.controller],
                    label=run_label(f, note))
            _mark_end(ax, f, f.res.t, f.res.p_W[:, 2])
        ax.set_xlabel("time t [s]")
        ax.set_ylabel("altitude z [m]")
    a1.set_title("whole run")
    band = 0.02 * target
    a2.axhspan(target - band, target + band, color="0.85", zorder=0, label="±2 % band")
    a2.set_ylim(target * 0.9, target * 1.2)
    a2.set_xlim(0, min(ref.t[-1], 4.0))
    a2.set_title("zoom on the target (overshoot and 2 % band)")
    a1.legend(loc="lower right")
    a2.legend(loc="lower right")
    fig.suptitle("Article Fig. 3 reproduced: altitude step 0 → 5 m, no disturbance, "
                 "reduced plant")
    fig.tight_layout()
    return _save(fig, out / "fig03_altitude_step.png")


def _plot3d(ax: Any, fs: list[Flown], title: str, note: Callable[[Flown], str]) -> None:
    r = fs[0].res
    ax.plot(r.p_ref[:, 0], r.p_ref[:, 1], r.p_ref[:, 2], label="reference helix", **REF_STYLE)
    for f in fs:
        p = f.res.p_W
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=COLOR[f.spec.controller], lw=1.3,
                label=run_label(f, note(f)))
        if f.metrics["status"] != "completed" and p.shape[0]:
            ax.scatter(*p[-1], marker="x", color=COLOR[f.spec.controller], s=60)
    p0 = fs[0].res.p_W[0]
    ax.scatter(*p0, color="k", s=25, label=f"start ({p0[0]:g}, {p0[1]:g}, {p0[2]:g}) m")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=9)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
    ax.view_init(elev=22, azim=-60)


def _fig3d_pair(pairs: list[tuple[str, list[Flown]]], suptitle: str, path: Path,
                note: Callable[[Flown], str] = rmse_note) -> Path:
    plt = _plt()
    fig = plt.figure(figsize=(FIG_WIDTH_IN, 6.2))
    for i, (title, fs) in enumerate(pairs):
        ax = fig.add_subplot(1, len(pairs), i + 1, projection="3d")
        _plot3d(ax, fs, title, note)
    fig.suptitle(suptitle)
    fig.subplots_adjust(left=0.02, right=0.97, top=0.88, bottom=0.04, wspace=0.08)
    return _save(fig, path)


def _beat_samples(f: Flown) -> int:
    """Control periods per wingbeat (1 on the reduced plant: nothing to average)."""
    sc = f.res.scenario
    if sc.plant.kind != "mujoco":
        return 1
    return max(1, int(round(1.0 / (sc.aircraft.flap_frequency_hz * sc.control_period_s))))


def _error_scale(fs: Iterable[Flown]) -> tuple[float, str]:
    """(factor, unit) for position errors: mm unless the error after the transient exceeds 1 m."""
    top = 0.0
    for f in fs:
        win = f.res.t >= f.res.scenario.evaluation_start_s
        e = np.abs(f.res.p_W[win] - f.res.p_ref[win])
        if e.size and np.isfinite(e).any():
            top = max(top, float(np.nanmax(e)))
    return (1.0, "m") if top > 1.0 else (1000.0, "mm")


def _plot_series(ax: Any, f: Flown, y: Array, label: str | None, lw: float = 1.2) -> bool:
    """One run's curve; on the MuJoCo plant the raw (wingbeat ripple) faint, its average over
    one wingbeat bold. True when the averaged curve was drawn."""
    c = COLOR[f.spec.controller]
    n = _beat_samples(f)
    if n > 1:
        ax.plot(f.res.t, y, color=c, lw=0.6, alpha=0.35)
        ax.plot(f.res.t, _beat_average(y, n), color=c, lw=lw + 0.4, label=label)
    else:
        ax.plot(f.res.t, y, color=c, lw=lw, label=label)
    _mark_end(ax, f, f.res.t, y)
    return n > 1


def _fig_axes_grid(cols: list[tuple[str, list[Flown]]], suptitle: str, path: Path, *,
                   error: bool, note: Callable[[Flown], str] = rmse_note) -> Path:
    """3 rows (x, y, z) x len(cols) columns: positions with their reference, or errors."""
    plt = _plt()
    fig, axes = plt.subplots(3, len(cols), figsize=(FIG_WIDTH_IN, 8.0), sharex="col",
                             squeeze=False)
    clipped_any = averaged_any = False
    for j, (title, fs) in enumerate(cols):
        scale, unit = _error_scale(fs)
        for i, ax_name in enumerate("xyz"):
            ax = axes[i, j]
            if error:
                _window_shade(ax, fs[0])
                ax.axhline(0.0, **{**REF_STYLE, "lw": 1.0})
            else:
                r = fs[0].res
                ax.plot(r.t, r.p_ref[:, i], label="reference" if i == 0 else None,
                        zorder=3, **REF_STYLE)  # on top: the curves cover it otherwise

            def values(f: Flown, i: int = i, scale: float = scale) -> Array:
                if error:
                    return scale * (f.res.p_W[:, i] - f.res.p_ref[:, i])
                return f.res.p_W[:, i]

            for f in fs:
                averaged_any |= _plot_series(ax, f, values(f),
                                             run_label(f, note(f)) if i == 0 else None)
            if error:
                clipped_any |= _ylim_from_window(ax, fs, values)
                ax.set_ylabel(f"$e_{ax_name} = {ax_name} - {ax_name}_d$ [{unit}]")
            else:
                ax.set_ylabel(f"{ax_name} [m]")
            if i == 0:
                ax.set_title(title)
                ax.legend(loc="best", fontsize=9)
        axes[-1, j].set_xlabel("time t [s]")
    notes = []
    if error:
        t0 = cols[0][1][0].res.scenario.evaluation_start_s
        notes.append(f"grey band: first {t0:g} s (start-up transient, excluded from the RMSE)")
        if clipped_any:
            notes.append("y axes scaled to the window after it (the transient runs off-scale)")
    if averaged_any:
        notes.append("MuJoCo plant: faint = raw (wingbeat ripple), bold = averaged over one "
                     "wingbeat")
    if notes:
        fig.text(0.5, 0.005, "\n".join(notes), ha="center", va="bottom", fontsize=9,
                 color="0.3")
    fig.suptitle(suptitle)
    fig.tight_layout(rect=(0, 0.018 * len(notes), 1, 1))
    return _save(fig, path)


def _fig_euler(fs: list[Flown], suptitle: str, path: Path) -> Path:
    """Roll, pitch, yaw with their references, and the yaw error (yaw itself ramps through
    several turns on the helix, which hides how well it is tracked)."""
    plt = _plt()
    fig, axes = plt.subplots(4, 1, figsize=(FIG_WIDTH_IN, 9.5), sharex=True,
                             gridspec_kw={"height_ratios": [1, 1, 1.2, 1]})
    names = (("roll", r"$\phi$"), ("pitch", r"$\theta$"), ("yaw", r"$\psi$"))
    r0 = fs[0].res
    for i, (name, sym) in enumerate(names):
        ax = axes[i]
        ax.plot(r0.t, np.degrees(r0.euler_ref[:, i]),
                label=f"reference {sym}$_{{ref}}$ ({CONTROLLER_LABEL[fs[0].spec.controller]})",
                **REF_STYLE)
        for f in fs[1:]:  # the other controller's reference, only where it differs
            n = min(f.res.n, r0.n)
            d = np.abs(f.res.euler_ref[:n, i] - r0.euler_ref[:n, i])
            if n and np.nanmax(d) > 1e-6:
                ax.plot(f.res.t, np.degrees(f.res.euler_ref[:, i]), color="0.45", ls=":",
                        lw=1.4, label=f"reference {sym}$_{{ref}}$ "
                                      f"({CONTROLLER_LABEL[f.spec.controller]})")
        top = 0.0
        for f in fs:
            rm = f.metrics["attitude_rmse_rad"][name]
            note = f"RMSE {_num(None if rm is None else math.degrees(rm), 3)} deg after 2 s"
            y = np.degrees(f.res.euler[:, i])
            top = max(top, float(np.nanmax(np.abs(y))) if y.size else 0.0)
            _plot_series(ax, f, y, run_label(f, note))
        ax.set_ylabel(f"{name} {sym} [deg]")
        if i < 2 and top < 1e-9:  # exactly level: say so instead of plotting rounding noise
            ax.set_ylim(-0.1, 0.1)
            ax.text(0.01, 0.08, f"{name} stays at exactly 0 for both controllers",
                    transform=ax.transAxes, fontsize=9, color="0.3")
        ax.legend(loc="upper right" if i < 2 else "lower right", fontsize=9)
    ax = axes[3]
    _window_shade(ax, fs[0])
    ax.axhline(0.0, **{**REF_STYLE, "lw": 1.0})
    for f in fs:
        _plot_series(ax, f, np.degrees(f.res.euler[:, 2] - f.res.euler_ref[:, 2]), None)
    _ylim_from_window(ax, fs, lambda f: np.degrees(f.res.euler[:, 2] - f.res.euler_ref[:, 2]))
    ax.set_ylabel(r"yaw error $\psi - \psi_{ref}$ [deg]")
    ax.text(0.01, 0.06, "grey band: start-up turn from 0 to the helix heading (off-scale)",
            transform=ax.transAxes, fontsize=9, color="0.3")
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(suptitle)
    fig.tight_layout()
    return _save(fig, path)


def fig_torques(runs: dict, out: Path) -> Path:
    plt = _plt()
    cols = [("without disturbance", "paper_spiral"),
            ("with disturbance (article Eq. 29)", "paper_spiral_disturbed")]
    fig, axes = plt.subplots(3, 2, figsize=(FIG_WIDTH_IN, 8.0), sharex="col", sharey="row")
    for j, (title, scen) in enumerate(cols):
        fs = [runs[(scen, "reduced", c)] for c in CONTROLLERS]
        lim = np.asarray(fs[0].res.scenario.plant.limits.moment_Nm)
        for i, ax_name in enumerate("xyz"):
            ax = axes[i, j]
            for f in fs:
                y = f.res.M_cmd[:, i]
                rms = float(np.sqrt(np.mean(y[np.isfinite(y)] ** 2))) if y.size else math.nan
                ax.plot(f.res.t, y, color=COLOR[f.spec.controller], lw=1.0,
                        label=run_label(f, f"RMS {_num(rms, 3)} N m"))
                _mark_end(ax, f, f.res.t, y)
            top = max(float(np.nanmax(np.abs(f.res.M_cmd[:, i]))) if f.res.n else 0.0
                      for f in fs)
            if top > 0.5 * lim[i]:  # draw the limit only when the torque comes near it
                for s in (-1, 1):
                    ax.axhline(s * lim[i], color="k", ls=":", lw=1.0,
                               label="torque limit" if s == 1 else None)
            ax.set_ylabel(f"$M_{ax_name}$ command [N m]")
            ax.legend(loc="upper right", fontsize=9)
            if i == 0:
                ax.set_title(title)
        axes[-1, j].set_xlabel("time t [s]")
    fig.suptitle("Article Fig. 9 reproduced: attitude control torques $M_B$ (commanded), "
                 "helix, reduced plant")
    fig.tight_layout()
    return _save(fig, out / "fig09_torques.png")


def fig_hover_wingbeat(runs: dict, out: Path) -> Path:
    plt = _plt()
    fs = [runs[("mujoco_hover", "mujoco", c)] for c in CONTROLLERS]
    sc = fs[0].res.scenario
    f_hz = sc.aircraft.flap_frequency_hz
    n_beats = 4
    t_end = min(f.res.t_end_s for f in fs)
    t1 = max(t_end - 0.5, n_beats / f_hz)
    t0 = t1 - n_beats / f_hz
    fig, axes = plt.subplots(4, 1, figsize=(FIG_WIDTH_IN, 9.0), sharex=True)
    wa = fs[0].res.extra.get("wing_angles", {})
    sel0 = (fs[0].res.t >= t0) & (fs[0].res.t <= t1)
    if "flap_left" in wa:
        axes[0].plot(fs[0].res.t[sel0], np.degrees(wa["flap_left"][sel0]), ".-", color="0.2",
                     label="left-wing flap angle (schedule, tip up +)")
    axes[0].set_ylabel("flap angle [deg]")
    for f in fs:
        r, wb = f.res, f.metrics.get("wingbeat") or {}
        sel = (r.t >= t0) & (r.t <= t1)
        pa = wb.get("position_amplitude_m", {})
        aa = wb.get("attitude_amplitude_rad", {})
        c = COLOR[f.spec.controller]
        for ax, i, amp in ((axes[1], 0, pa.get("x")), (axes[2], 2, pa.get("z"))):
            ax.plot(r.t[sel], 1000 * (r.p_W[sel, i] - r.p_ref[sel, i]), ".-", color=c,
                    label=run_label(f, f"{f_hz:g} Hz amplitude {_mm(amp)}"))
        amp_p = aa.get("pitch")
        axes[3].plot(r.t[sel], np.degrees(r.euler[sel, 1]), ".-", color=c,
                     label=run_label(f, f"{f_hz:g} Hz amplitude "
                                     f"{_num(None if amp_p is None else math.degrees(amp_p), 3)}"
                                     " deg"))
    for ax in axes[1:3]:
        ax.axhline(0.0, **{**REF_STYLE, "lw": 1.0}, label="set-point")
    axes[1].set_ylabel("$x - x_d$ [mm]")
    axes[2].set_ylabel("$z - z_d$ [mm]")
    axes[3].plot(fs[0].res.t[sel0], np.degrees(fs[0].res.euler_ref[sel0, 1]),
                 label=r"reference $\theta_{ref}$", **REF_STYLE)
    axes[3].set_ylabel(r"pitch $\theta$ [deg]")
    for k in range(n_beats + 1):  # one vertical line per wingbeat period
        for ax in axes:
            ax.axvline(t0 + k / f_hz, color="0.75", lw=0.8, zorder=0)
    for ax in axes:  # headroom above the curves for a one-line legend
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.45 * (hi - lo))
        ax.legend(loc="upper center", fontsize=9, ncol=3)
    axes[-1].set_xlabel(f"time t [s]  (vertical lines: one wingbeat = {1000 / f_hz:.0f} ms; "
                        f"samples at the {1 / sc.control_period_s:g} Hz control rate)")
    fig.suptitle(f"MuJoCo plant: hover at (0, 0, {fs[0].res.p_ref[0, 2]:g}) m, "
                 f"{n_beats} wingbeats — the fuselage bobs at the flapping frequency")
    fig.tight_layout()
    return _save(fig, out / "mj_hover_wingbeat.png")


def _beat_average(x: Array, n: int) -> Array:
    """Centred moving average over n samples (one wingbeat), NaN where the window is short."""
    if n <= 1 or x.size < n:
        return x.copy()
    y = np.convolve(x, np.ones(n) / n, mode="valid")
    out = np.full(x.shape, np.nan)
    out[n // 2: n // 2 + y.size] = y
    return out


def fig_leso(runs: dict, out: Path) -> Path:
    plt = _plt()
    f = runs[("mujoco_hover", "mujoco", "ladrc_mpc")]
    r, sc = f.res, f.res.scenario
    f_hz = sc.aircraft.flap_frequency_hz
    n_beat = max(1, int(round(1.0 / (f_hz * sc.control_period_s))))
    t_end = r.t_end_s
    z1 = max(t_end - 0.5, 3 / f_hz)
    z0 = z1 - 3 / f_hz
    gains = (f.metrics.get("wingbeat") or {}).get("eso_gain_at_wingbeat") or {}
    eso_rmse = (f.metrics.get("eso") or {}).get("z3_rmse_mps2") or {}
    # a channel whose true disturbance is zero to rounding (the symmetric hover's y) says
    # nothing: leave it out and say so
    rms = np.sqrt(np.nanmean(r.disturbance_true ** 2, axis=0))
    chans = [i for i in range(3) if rms[i] > 1e-9] or [0, 1, 2]
    dropped = [a for i, a in enumerate("xyz") if i not in chans]
    fig, axes = plt.subplots(len(chans), 2, figsize=(FIG_WIDTH_IN, 2.9 * len(chans) + 1.0),
                             sharex="col", squeeze=False,
                             gridspec_kw={"width_ratios": [1.6, 1.0]})
    for row, i in enumerate(chans):
        a = "xyz"[i]
        d, z3 = r.disturbance_true[:, i], r.telemetry["eso_z"][:, i, 2]
        ax = axes[row, 0]
        ax.plot(r.t, d, color="0.65", lw=0.8, label="true total disturbance (per period)")
        ax.plot(r.t, z3, color=COLOR["ladrc_mpc"], lw=0.8, alpha=0.6, label="LESO $z_3$")
        ax.plot(r.t, _beat_average(d, n_beat), color="k", lw=1.8,
                label="true, averaged over a wingbeat")
        ax.plot(r.t, _beat_average(z3, n_beat), color=COLOR["ladrc_mpc"], lw=1.8, ls="--",
                label="$z_3$, averaged over a wingbeat")
        ax.set_ylabel(f"{a} channel [m/s²]")
        g = gains.get(a)
        ax.set_title(f"{a}: z3 RMSE {_num(eso_rmse.get(a), 3)} m/s², "
                     f"|z3|/|true| at {f_hz:g} Hz = {_num(g, 2)}", fontsize=11)
        ax2 = axes[row, 1]
        sel = (r.t >= z0) & (r.t <= z1)
        ax2.plot(r.t[sel], d[sel], ".-", color="0.45", label="true total disturbance")
        ax2.plot(r.t[sel], z3[sel], ".-", color=COLOR["ladrc_mpc"], label="LESO $z_3$")
        ax2.set_ylabel(f"{a} channel [m/s²]")
        if row == 0:
            ax2.set_title("zoom: 3 wingbeats")
            ax2.legend(loc="upper right", fontsize=9)
            ax.legend(loc="upper right", fontsize=9, ncol=2)
    axes[-1, 0].set_xlabel("time t [s]")
    axes[-1, 1].set_xlabel("time t [s]")
    extra = (f" ({', '.join(dropped)}: zero to rounding, not shown)" if dropped else "")
    fig.suptitle("MuJoCo plant, hover, LADRC-MPC: LESO estimate $z_3$ against the true total "
                 f"disturbance\n$f = a_W - b_0 U_{{applied}}$ per channel{extra}")
    fig.tight_layout()
    return _save(fig, out / "mj_leso_disturbance.png")


def fig_noise_diagnosis(runs: dict, out: Path) -> Path:
    """What the LESO does with sigma = 0.5 m position noise (the article's Figs. 10-11 case)."""
    plt = _plt()
    f = runs[("paper_spiral_noise", "reduced", "ladrc_mpc")]
    g = runs[("paper_spiral", "reduced", "ladrc_mpc")]
    r = f.res
    sigma = float(np.max(r.scenario.noise.position_sigma_m))
    lim = float(r.scenario.plant.limits.force_N[2])
    fig, axes = plt.subplots(3, 1, figsize=(FIG_WIDTH_IN, 8.5), sharex=True)
    t_max = min(r.t_end_s, 5.0)
    sel, selg = r.t <= t_max, g.res.t <= t_max
    ax = axes[0]
    ax.plot(r.t[sel], r.meas_p[sel, 2], color="0.7", lw=0.6,
            label=f"measured z (true + noise, σ = {sigma:g} m)")
    ax.plot(r.t[sel], r.p_ref[sel, 2], label="reference", **REF_STYLE)
    ax.plot(r.t[sel], r.p_W[sel, 2], color=COLOR["ladrc_mpc"], label="true z, with noise")
    ax.plot(g.res.t[selg], g.res.p_W[selg, 2], color=COLOR["ladrc_mpc"], ls=":",
            label="true z, without noise")
    ax.set_ylabel("z [m]")
    ax.legend(loc="upper right", fontsize=9, framealpha=0.95)
    ax = axes[1]
    ax.plot(r.t[sel], r.telemetry["eso_z"][sel, 2, 2], color=COLOR["ladrc_mpc"], lw=0.8,
            label="LESO $z_3$ (z channel), with noise")
    ax.plot(g.res.t[selg], g.res.telemetry["eso_z"][selg, 2, 2], color="k", lw=1.2,
            label="LESO $z_3$, without noise")
    ax.set_ylabel("$z_3$ [m/s²]")
    ax.legend(loc="upper left", fontsize=9)
    ax = axes[2]
    sat = f.metrics["control"]["saturation_fraction"]
    ax.plot(r.t[sel], r.F_cmd[sel, 2], color=COLOR["ladrc_mpc"], lw=0.8,
            label=f"body $F_z$ command, with noise (saturated on {_pct(sat)} of ticks)")
    n_avg = max(1, int(round(0.5 / r.scenario.control_period_s)))
    ax.plot(r.t[sel], _beat_average(r.F_cmd[:, 2], n_avg)[sel], color="#7a0177", lw=2.0,
            label=f"with noise, running mean over {n_avg * r.scenario.control_period_s:g} s")
    ax.plot(g.res.t[selg], g.res.F_cmd[selg, 2], color="k", lw=1.2,
            label="body $F_z$ command, without noise")
    weight = r.scenario.aircraft.mass_kg * r.scenario.aircraft.gravity_mps2
    ax.axhline(weight, color="k", ls="--", lw=1.0, label=f"weight m g = {weight:.3g} N")
    for s in (-1, 1):
        ax.axhline(s * lim, color="k", ls=":", lw=1.0, label="force limit" if s == 1 else None)
    ax.set_ylabel("$F_z$ [N]")
    ax.set_xlabel("time t [s]")
    ax.legend(loc="lower left", fontsize=9, ncol=2, framealpha=0.95)
    w0 = r.scenario.controller.ladrc.w0_radps
    fig.suptitle(f"Sensor-noise case (article Figs. 10-11), LADRC-MPC, reduced plant, "
                 f"w0 = {w0:g} rad/s: first {t_max:g} s")
    fig.tight_layout()
    return _save(fig, out / "noise_diagnosis.png")


def fig_gust(runs: dict, out: Path) -> Path:
    plt = _plt()
    fs = [runs[("mujoco_spiral", "mujoco", c)] for c in CONTROLLERS]
    fig, axes = plt.subplots(3, 1, figsize=(FIG_WIDTH_IN, 7.5), sharex=True)
    terms = fs[0].res.scenario.plant.mujoco.wind.terms
    t_end = max(f.res.t_end_s for f in fs)
    for i, a in enumerate("xyz"):
        ax = axes[i]
        _window_shade(ax, fs[0])
        for term in terms:
            on, dur = getattr(term, "onset_s", None), getattr(term, "duration_s", None)
            if on is not None and dur is not None and on < t_end:
                amp = np.asarray(term.amplitude)
                ax.axvspan(on, on + dur, color="#f4d35e", alpha=0.35, lw=0,
                           label=f"gust {tuple(float(v) for v in amp)} m/s" if i == 0 else None)
        for f in fs:
            y = 1000 * (f.res.p_W[:, i] - f.res.p_ref[:, i])
            _plot_series(ax, f, y, run_label(f, rmse_note(f)) if i == 0 else None)
        _ylim_from_window(ax, fs, lambda f, i=i: 1000 * (f.res.p_W[:, i] - f.res.p_ref[:, i]))
        ax.axhline(0.0, **{**REF_STYLE, "lw": 1.0})
        ax.set_ylabel(f"$e_{a}$ [mm]")
    axes[0].legend(loc="upper right", fontsize=9)
    axes[-1].set_xlabel("time t [s]  (grey band: start-up transient, off-scale; faint: raw, "
                        "bold: averaged over one wingbeat)")
    late = [t for t in terms if getattr(t, "onset_s", 0.0) >= t_end]
    fig.suptitle("MuJoCo plant: helix with a side gust (scenario mujoco_spiral), position errors"
                 + (" — this run ends before the gust" if late and len(late) == len(terms)
                    else ""))
    fig.tight_layout()
    return _save(fig, out / "mj_gust_errors.png")


def make_figures(runs: dict, img: Path) -> dict[str, Path]:
    img.mkdir(parents=True, exist_ok=True)
    R = "reduced"

    def pair(scen: str, plant: str = R) -> list[Flown]:
        return [runs[(scen, plant, c)] for c in CONTROLLERS]

    nodist, dist = "without disturbance", "with disturbance (article Eq. 29)"
    figs: dict[str, Path] = {}
    figs["fig03"] = fig_altitude_step(runs, img)
    figs["fig04"] = _fig3d_pair(
        [(nodist, pair("paper_spiral")), (dist, pair("paper_spiral_disturbed"))],
        "Article Fig. 4 reproduced: 3-D helix tracking, reduced plant",
        img / "fig04_spiral_3d.png")
    cols = [(nodist, pair("paper_spiral")), (dist, pair("paper_spiral_disturbed"))]
    figs["fig05"] = _fig_axes_grid(
        cols, "Article Fig. 5 reproduced: x, y, z positions, helix, reduced plant",
        img / "fig05_positions.png", error=False, note=lambda f: "")
    figs["fig06"] = _fig_axes_grid(
        cols, "Article Fig. 6 reproduced: position errors, helix, reduced plant",
        img / "fig06_errors.png", error=True)
    figs["fig07"] = _fig_euler(
        pair("paper_spiral"),
        "Article Fig. 7 reproduced: Euler angles without disturbance, helix, reduced plant",
        img / "fig07_euler_undisturbed.png")
    figs["fig08"] = _fig_euler(
        pair("paper_spiral_disturbed"),
        "Article Fig. 8 reproduced: Euler angles with disturbance (Eq. 29), helix, reduced plant",
        img / "fig08_euler_disturbed.png")
    figs["fig09"] = fig_torques(runs, img)
    sigma = float(np.max(runs[("paper_spiral_noise", R, "pid")].res.scenario.noise
                         .position_sigma_m))
    noise_cols = [("without sensor noise", pair("paper_spiral")),
                  (f"with position noise σ = {sigma:g} m", pair("paper_spiral_noise"))]
    figs["fig10"] = _fig3d_pair(
        noise_cols, "Article Fig. 10 reproduced: 3-D helix tracking with and without sensor "
        "noise, reduced plant", img / "fig10_noise_3d.png")
    figs["fig11"] = _fig_axes_grid(
        noise_cols, "Article Fig. 11 reproduced: position errors with and without sensor "
        "noise, reduced plant", img / "fig11_noise_errors.png", error=True)
    figs["noise"] = fig_noise_diagnosis(runs, img)
    plant_cols = [("reduced plant (the article's model)", pair("paper_spiral")),
                  ("MuJoCo plant (flapping wings)", pair("paper_spiral", "mujoco"))]
    figs["mj3d"] = _fig3d_pair(
        plant_cols, "Helix without disturbance (as Fig. 4): reduced plant vs MuJoCo plant",
        img / "mj_spiral_3d.png")
    figs["mjerr"] = _fig_axes_grid(
        plant_cols, "Helix position errors (as Fig. 6): reduced plant vs MuJoCo plant",
        img / "mj_spiral_errors.png", error=True)
    figs["hover"] = fig_hover_wingbeat(runs, img)
    figs["leso"] = fig_leso(runs, img)
    figs["gust"] = fig_gust(runs, img)
    made = {p.name for p in figs.values()}
    for old in img.glob("*.png"):  # the folder mirrors the report: no stale figures
        if old.name not in made:
            old.unlink()
    return figs


# ----------------------------------------------------------------------------- the report

TABLE1_HEADER = ("scenario", "plant", "controller", "status", "RMSE x [m]", "RMSE y [m]",
                 "RMSE z [m]", "RMSE norm [m]", "max error [m]", "RMSE whole run [m]",
                 "converged at [s]")
TABLE2_HEADER = ("scenario", "plant", "controller", "roll RMSE [deg]", "pitch RMSE [deg]",
                 "yaw RMSE [deg]", "overshoot [%]", "settling 2 % [s]", "saturation [%]",
                 "force RMS [N]", "torque RMS [N m]")


def _deg(x: float | None) -> float | None:
    return None if x is None else math.degrees(x)


def table_rows(runs: dict) -> tuple[list[list[str]], list[list[str]]]:
    t1, t2 = [], []
    for spec in run_matrix():
        f = runs[spec.key]
        m = f.metrics
        rm, mx, rw = m["position_rmse_m"], m["position_max_error_m"], m["position_rmse_whole_run_m"]
        status = m["status"] if m["status"] == "completed" else (
            f"{m['status']} at {f.res.t_end_s:.2f} s: {m['reason']}")
        conv = convergence_time(f)
        name = (spec.scenario, spec.plant, CONTROLLER_LABEL[spec.controller])
        t1.append([*name, status, _num(rm["x"]), _num(rm["y"]), _num(rm["z"]),
                   _num(rm["norm"]), _num(mx["norm"]), _num(rw["norm"]),
                   "never" if conv is None else _num(conv, 3)])
        att, st, ctl = m["attitude_rmse_rad"], m.get("step") or {}, m["control"]
        step_ok = spec.scenario == "paper_altitude_step"
        sat = ctl["saturation_fraction"]
        t2.append([*name, _num(_deg(att["roll"])), _num(_deg(att["pitch"])),
                   _num(_deg(att["yaw"])),
                   _num(st.get("overshoot_pct")) if step_ok else "",
                   _num(st.get("settling_time_s")) if step_ok else "",
                   _num(None if sat is None else 100 * sat), _num(ctl["force_rms_N"]),
                   _num(ctl["torque_rms_Nm"])])
    return t1, t2


def md_table(header: Iterable[str], rows: list[list[str]]) -> str:
    header = list(header)
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _cmp(a: Flown, b: Flown) -> str:
    """'<A> is lower than <B> by a factor of k' on the position RMSE (after 2 s)."""
    ra, rb = a.metrics["position_rmse_m"]["norm"], b.metrics["position_rmse_m"]["norm"]
    la, lb = CONTROLLER_LABEL[a.spec.controller], CONTROLLER_LABEL[b.spec.controller]
    if ra is None or rb is None:
        return f"{la} {_mm(ra)}, {lb} {_mm(rb)} (not comparable)"
    lo, hi = (a, b) if ra <= rb else (b, a)
    rlo, rhi = min(ra, rb), max(ra, rb)
    factor = rhi / rlo if rlo > 0 else math.inf
    if factor < SAME_FACTOR:
        return (f"{la} {_mm(ra)} and {lb} {_mm(rb)}: about the same "
                f"(within a factor of {SAME_FACTOR:g})")
    return (f"{CONTROLLER_LABEL[lo.spec.controller]} is lower, {_mm(rlo)} against "
            f"{_mm(rhi)} for {CONTROLLER_LABEL[hi.spec.controller]} (a factor of {factor:.3g})")


def _winner(a: Flown, b: Flown) -> str | None:
    ra, rb = a.metrics["position_rmse_m"]["norm"], b.metrics["position_rmse_m"]["norm"]
    if ra is None or rb is None or max(ra, rb) < SAME_FACTOR * min(ra, rb):
        return None
    return a.spec.controller if ra < rb else b.spec.controller


def _status_note(f: Flown) -> str:
    m = f.metrics
    if m["status"] == "completed":
        return ""
    return f" ({CONTROLLER_LABEL[f.spec.controller]} {m['status']} at {f.res.t_end_s:.2f} s: " \
           f"{m['reason']})"


def findings(runs: dict) -> list[str]:
    """The 'agrees / does not' bullets, each generated from this run's numbers."""
    R, M = "reduced", "mujoco"
    out: list[str] = []

    def f(s: str, p: str, c: str) -> Flown:
        return runs[(s, p, c)]

    # --- Fig. 3: the altitude step
    L, P = f("paper_altitude_step", R, "ladrc_mpc"), f("paper_altitude_step", R, "pid")
    sl, sp = L.metrics.get("step") or {}, P.metrics.get("step") or {}
    ol, op = sl.get("overshoot_pct"), sp.get("overshoot_pct")
    tl, tp = sl.get("settling_time_s"), sp.get("settling_time_s")
    if ol is not None and tl is not None:
        shape = ("no visible overshoot" if ol < 2.0 else f"an overshoot of {ol:.3g} %")
        verdict = ("**Agrees** with Fig. 3" if ol < 5.0 else "**Differs** from Fig. 3's smooth "
                   "rise")
        rl, rp = sl.get("rise_time_s"), sp.get("rise_time_s")
        pid_txt = (f"The PID overshoots by {op:.3g} %, rises in {_num(rp, 3)} s and settles in "
                   f"{_num(tp, 3)} s" if op is not None else "The PID has no step metrics")
        if op is not None and rl is not None and rp is not None and op > ol and rp < rl:
            pid_txt += (": it answers the raw step (it has no reference shaping), LADRC-MPC "
                        "the TD's profile, which asks for no more than the limits allow")
        out.append(f"{verdict}: on the altitude step LADRC-MPC reaches 5 m with {shape}, "
                   f"rises (10-90 %) in {_num(rl, 3)} s and settles within 2 % in {tl:.3g} s. "
                   f"{pid_txt}.")
    else:
        out.append("**Differs** from Fig. 3: the LADRC-MPC altitude step did not settle "
                   f"within the run{_status_note(L)}.")

    # --- Fig. 4-6: helix with and without disturbance: who wins
    for scen, fig in (("paper_spiral", "Figs. 4-6 (no disturbance)"),
                      ("paper_spiral_disturbed", "Figs. 4-6 (with disturbance)")):
        L, P = f(scen, R, "ladrc_mpc"), f(scen, R, "pid")
        w = _winner(L, P)
        verdict = {"ladrc_mpc": "**Agrees**", None: "**Does not confirm**",
                   "pid": "**Disagrees**"}[w]
        cl, cp = convergence_time(L), convergence_time(P)
        conv = (f"; error below {CONVERGED_BAND_M * 100:g} cm for good after "
                f"{'never' if cl is None else f'{cl:.3g} s'} (LADRC-MPC) and "
                f"{'never' if cp is None else f'{cp:.3g} s'} (PID)")
        faster = ""
        if cl is not None and cp is not None:
            faster = (" — LADRC-MPC converges sooner, as the article says" if cl < cp else
                      " — the PID converges no later than LADRC-MPC, unlike the article's "
                      "\"PID takes longer to reach equilibrium\"")
        out.append(f"{verdict} with {fig} that LADRC-MPC tracks the helix with the smaller "
                   f"error: position RMSE after 2 s, {_cmp(L, P)}{conv}{faster}."
                   f"{_status_note(L)}{_status_note(P)}")

    # --- what the helix error is made of
    parts = []
    for c in CONTROLLERS:
        x = f("paper_spiral", R, c)
        lag, rm = equivalent_lag(x), x.metrics["position_rmse_m"]["norm"]
        if lag is None or rm is None or rm <= 0:
            continue
        tau, left = lag
        kind = ("almost a pure time lag" if left < PURE_LAG * rm else "not a pure time lag")
        parts.append(f"{CONTROLLER_LABEL[c]}'s is {kind}: the reference delayed by "
                     f"{1000 * tau:.3g} ms leaves {_mm(left)} of its {_mm(rm)}")
    if parts:
        out.append("What the helix error is (no disturbance): " + "; ".join(parts) + ". A pure "
                   "lag is what a reference pre-filter such as LADRC's tracking differentiator "
                   "adds; the article's Fig. 6 does not say how much of its error is lag.")

    lag_l = equivalent_lag(f("paper_spiral", R, "ladrc_mpc"))
    rm_l = f("paper_spiral", R, "ladrc_mpc").metrics["position_rmse_m"]["norm"]
    lag_dominated = bool(lag_l is not None and rm_l and lag_l[1] < PURE_LAG * rm_l)

    # --- Fig. 6: the disturbance increases the error, which stays small
    for c in CONTROLLERS:
        a, b = f("paper_spiral", R, c), f("paper_spiral_disturbed", R, c)
        ra, rb = a.metrics["position_rmse_m"]["norm"], b.metrics["position_rmse_m"]["norm"]
        mb = b.metrics["position_max_error_m"]["norm"]
        dev = deviation(b, a)
        if ra is None or rb is None or mb is None or dev is None:
            out.append(f"{CONTROLLER_LABEL[c]}: the disturbed helix has no error metrics"
                       f"{_status_note(b)}.")
            continue
        grows = rb > ra * 1.02
        small = mb < SMALL_ERROR_M
        verdict = ("**Agrees**" if (grows and small) else
                   "**Partly agrees** (small, but no visible increase)" if small else
                   "**Disagrees**")
        out.append(f"{verdict} with Fig. 6 for {CONTROLLER_LABEL[c]}: the Eq. 29 disturbance "
                   f"{'raises' if grows else 'hardly changes'} the position RMSE "
                   f"({_mm(ra)} → {_mm(rb)}, ×{rb / ra:.3g}); it moves the path by "
                   f"{_mm(dev[0])} RMS ({_mm(dev[1])} at most) from the undisturbed run's, and "
                   f"the largest error after 2 s is {_mm(mb)}, "
                   f"{'within' if small else 'outside'} a {SMALL_ERROR_M * 100:g} cm "
                   f"\"small area\".")
    dl = deviation(f("paper_spiral_disturbed", R, "ladrc_mpc"), f("paper_spiral", R, "ladrc_mpc"))
    dp = deviation(f("paper_spiral_disturbed", R, "pid"), f("paper_spiral", R, "pid"))
    if dl is not None and dp is not None and dl[0] > 0 and dp[0] > 0:
        better = "LADRC-MPC" if dl[0] < dp[0] else "the PID"
        k = max(dl[0], dp[0]) / min(dl[0], dp[0])
        out.append(f"Disturbance rejection proper (the disturbed path against the undisturbed "
                   f"one, same controller): {better} is displaced less, by a factor of "
                   f"{k:.3g} ({_mm(dl[0])} RMS for LADRC-MPC, {_mm(dp[0])} for the PID). "
                   + ("This is the article's LESO argument, and it holds." if dl[0] < dp[0]
                      else "The article's LESO argument does not show here.")
                   + (" The helix RMSE is nonetheless dominated by LADRC-MPC's reference lag "
                      "above, not by the disturbance." if lag_dominated else ""))

    # --- Figs. 7-8: attitude
    parts, stable, grows = [], True, True
    for c in CONTROLLERS:
        a, b = f("paper_spiral", R, c), f("paper_spiral_disturbed", R, c)
        (ra, pa), (rb, pb) = max_tilt_deg(a), max_tilt_deg(b)
        stable &= all(x.metrics["status"] == "completed" for x in (a, b)) and \
            max(ra, pa, rb, pb) < STABLE_TILT_DEG
        grows &= max(rb, pb) >= max(ra, pa)
        parts.append(f"{CONTROLLER_LABEL[c]} max |roll|, |pitch| {ra:.3g}°, {pa:.3g}° without "
                     f"and {rb:.3g}°, {pb:.3g}° with the disturbance")
    tl, tp = (max(max_tilt_deg(f("paper_spiral_disturbed", R, c))) for c in CONTROLLERS)
    if tl > 0 and tp > 0 and max(tl, tp) > SAME_FACTOR * min(tl, tp):
        tighter = "the PID" if tp < tl else "LADRC-MPC"
        tiny = " (both tiny)" if max(tl, tp) < 1.0 else ""
        parts.append(f"under o2 {tighter} holds roll and pitch {max(tl, tp) / min(tl, tp):.3g} "
                     f"times tighter{tiny}")
    La = f("paper_spiral", R, "ladrc_mpc")
    mapping = La.res.scenario.controller.ladrc.force_mapping
    level_ref = bool(np.nanmax(np.abs(La.res.euler_ref[:, :2]), initial=0.0) == 0.0)
    verdict = ("**Agrees**" if stable and grows else "**Partly agrees**" if stable else
               "**Disagrees**")
    why = (f" On the reduced plant the roll/pitch references are zero and the {mapping} force "
           "mapping gives the body force any direction, so roll and pitch move only through "
           "o2 (Eq. 29); yaw follows the heading of the reference velocity." if level_ref else "")
    out.append(f"{verdict} with Figs. 7-8 that the attitude stays stable (below "
               f"{STABLE_TILT_DEG:g}° of roll and pitch) and that the disturbance adds a little "
               "error: " + "; ".join(parts) + "." + why)

    # --- Fig. 9: torques
    parts, lates = [], []
    for c in CONTROLLERS:
        a, b = f("paper_spiral", R, c), f("paper_spiral_disturbed", R, c)
        ta, tb = a.metrics["control"]["torque_rms_Nm"], b.metrics["control"]["torque_rms_Nm"]
        lim = float(np.max(a.res.scenario.plant.limits.moment_Nm))
        t0 = a.res.scenario.evaluation_start_s
        early = max(float(np.nanmax(np.abs(x.res.M_cmd[x.res.t < t0]), initial=0.0))
                    for x in (a, b))
        half = 0.5 * a.res.scenario.duration_s  # steady state: the run's second half
        late = max(float(np.nanmax(np.abs(x.res.M_cmd[x.res.t >= half]), initial=0.0))
                   for x in (a, b))
        lates.append(late / lim)
        parts.append(f"{CONTROLLER_LABEL[c]} torque RMS {_num(ta, 3)} → {_num(tb, 3)} N m, "
                     f"peak {early:.3g} N m in the first {t0:g} s (the start-up turn to the "
                     f"helix heading; {100 * early / lim:.3g} % of the {lim:g} N m limit) and "
                     f"{late:.3g} N m in the second half of the run")
    shape = (": a start-up transient, then a small torque following o2" if
             max(lates) < 0.1 else "")
    out.append("Fig. 9 (torques), without → with disturbance: " + "; ".join(parts) + ". The "
               f"article shows the torque histories without numbers or limits, so only the "
               f"shape compares{shape}.")

    # --- Figs. 10-11: sensor noise
    for c in CONTROLLERS:
        n, q = f("paper_spiral_noise", R, c), f("paper_spiral", R, c)
        rn = n.metrics["position_rmse_m"]["norm"]
        sat_n, sat_q = (n.metrics["control"]["saturation_fraction"],
                        q.metrics["control"]["saturation_fraction"])
        sigma = float(np.max(n.res.scenario.noise.position_sigma_m))
        ua, uq, auth = virtual_accel_rms(n), virtual_accel_rms(q), force_authority_mps2(n)
        label = CONTROLLER_LABEL[c]
        # tracking under noise: a position RMSE below the noise itself, and no divergence
        tracks = rn is not None and rn < sigma and n.metrics["status"] == "completed"
        head = "**Agrees**" if tracks else "**Disagrees**"
        below = "below" if rn is not None and rn < sigma else "not below"
        txt = (f"{head} with Figs. 10-11 for {label}: with σ = {sigma:g} m position noise the "
               f"position RMSE after 2 s is {_mm(rn)} ({below} "
               f"the noise σ; {_mm(q.metrics['position_rmse_m']['norm'])} without noise), "
               f"the actuators saturate on {_pct(sat_n)} of the ticks ({_pct(sat_q)} "
               f"without noise) and the commanded acceleration |U| has an RMS of "
               f"{ua:.3g} m/s² ({uq:.3g} m/s² without noise) against the {auth:.3g} m/s² "
               f"one axis's force limit allows{_status_note(n)}.")
        if c == "ladrc_mpc" and not tracks and sat_n is not None and sat_n > 0.5 and \
                ua > 10 * auth:
            w0 = n.res.scenario.controller.ladrc.w0_radps
            txt += (f" At w0 = {w0:g} rad/s the LESO's bandwidth is far above the helix's; "
                    "its velocity and disturbance estimates pass the measurement noise "
                    "straight into U, which rails the actuators: the article's claim of "
                    "robust tracking under this noise does not hold in the rig as specified.")
        out.append(txt)

    # --- the MuJoCo plant
    hover = {c: f("mujoco_hover", M, c) for c in CONTROLLERS}
    floor = {c: hover[c].metrics["position_rmse_m"]["norm"] for c in CONTROLLERS}
    for scen in PAPER_SCENARIOS:
        parts = []
        for c in CONTROLLERS:
            a, b = f(scen, R, c), f(scen, M, c)
            ra, rb = a.metrics["position_rmse_m"]["norm"], b.metrics["position_rmse_m"]["norm"]
            sa, sb = (a.metrics["control"]["saturation_fraction"],
                      b.metrics["control"]["saturation_fraction"])
            ratio = (f", ×{rb / ra:.3g}" if ra and rb else "")
            parts.append(f"{CONTROLLER_LABEL[c]} RMSE {_mm(ra)} → {_mm(rb)}{ratio}, saturation "
                         f"{_pct(sa)} → {_pct(sb)}{_status_note(b)}")
        w = _winner(f(scen, M, "ladrc_mpc"), f(scen, M, "pid"))
        who = ("LADRC-MPC has the lower RMSE on the MuJoCo plant" if w == "ladrc_mpc" else
               "the PID has the lower RMSE on the MuJoCo plant" if w == "pid" else
               f"the two controllers are within a factor of {SAME_FACTOR:g} on the MuJoCo plant")
        out.append(f"MuJoCo plant, `{scen}` (reduced → MuJoCo): " + "; ".join(parts) +
                   f"; {who}.")
    out.append("On the MuJoCo plant the wingbeat sets a floor: holding still in the hover "
               "already gives a position RMSE of " +
               " and ".join(f"{_mm(floor[c])} ({CONTROLLER_LABEL[c]})" for c in CONTROLLERS) +
               ", so MuJoCo errors of that size are the bobbing, not the tracking.")
    for c in CONTROLLERS:
        h = hover[c]
        wb = h.metrics.get("wingbeat") or {}
        pa, aa = wb.get("position_amplitude_m") or {}, wb.get("attitude_amplitude_rad") or {}
        gain = {k: v for k, v in (wb.get("eso_gain_at_wingbeat") or {}).items() if v is not None}
        gtxt = ""
        if c == "ladrc_mpc" and gain:
            listed = ", ".join(f"{k} {_num(v, 2)}" for k, v in gain.items())
            gtxt = (f"; the LESO's z3 passes the wingbeat's disturbance with a gain of {listed}"
                    + (" (below 1: z3 follows the beat-averaged disturbance and only part of "
                       "the ripple, see the LESO figure)" if all(v < 1 for v in gain.values())
                       else ""))
        fsat, msat = saturation_split(h)
        pitch = aa.get("pitch")
        out.append(f"MuJoCo hover, {CONTROLLER_LABEL[c]}: the wingbeat "
                   f"({h.res.scenario.aircraft.flap_frequency_hz:g} Hz) makes the fuselage "
                   f"bob by {_mm(pa.get('x'))} in x and {_mm(pa.get('z'))} in z and pitch by "
                   f"{_num(None if pitch is None else math.degrees(pitch), 3)}° (amplitudes at "
                   f"the flapping frequency); the force command is at a limit on {_pct(fsat)} "
                   f"of the ticks and the torque command on {_pct(msat)}{gtxt}"
                   f"{_status_note(h)}. The article has no counterpart: its model has no "
                   f"wingbeat.")
    sat_l, sat_p = (saturation_split(f("paper_spiral", M, c))[1] for c in CONTROLLERS)
    hov_l, hov_p = (saturation_split(hover[c])[1] for c in CONTROLLERS)
    if sat_p > 0.5 and sat_p > 2 * sat_l:
        bw = f("paper_spiral", M, "pid").res.scenario.controller.pid.attitude_bandwidth_radps
        why = (f" As in the hover ({_pct(hov_p)} against {_pct(hov_l)}), where the wingbeat is "
               f"the only disturbance, its {bw:g} rad/s attitude loop answers the wingbeat's "
               "pitching moment at full authority; the MPC's torque stays mostly off the limit."
               if hov_p > 0.5 and hov_p > 2 * hov_l else "")
        out.append(f"On the MuJoCo helix the PID's torque command sits at its limit on "
                   f"{_pct(sat_p)} of the ticks (LADRC-MPC's on {_pct(sat_l)}).{why} A PID "
                   "that rails its torque every wingbeat has no margin left for a gust or a "
                   "manoeuvre, whatever its position RMSE.")
    L, P = f("mujoco_spiral", M, "ladrc_mpc"), f("mujoco_spiral", M, "pid")
    gust_txt = []
    terms = L.res.scenario.plant.mujoco.wind.terms
    onset = min((getattr(t, "onset_s", math.inf) for t in terms), default=math.inf)
    for c, g in (("ladrc_mpc", L), ("pid", P)):
        base = f("paper_spiral", M, c)
        if onset >= g.res.t_end_s:
            continue  # the run ends before the gust (quick mode)
        pre = deviation(g, base, t0=0.0, t1=onset)
        after = deviation(g, base, t0=onset)
        if after is not None and (pre is None or pre[1] < 1e-9):  # identical until the gust
            gust_txt.append(f"{CONTROLLER_LABEL[c]} {_mm(after[1])}")
    gust = ("; the gust alone (the same run without it subtracted) displaces the path by at "
            "most " + " and ".join(gust_txt) if len(gust_txt) == 2 else "")
    out.append(f"MuJoCo helix with the side gust (`mujoco_spiral`): position RMSE after 2 s, "
               f"{_cmp(L, P)}; max error {_mm(L.metrics['position_max_error_m']['norm'])} "
               f"(LADRC-MPC) and {_mm(P.metrics['position_max_error_m']['norm'])} (PID)"
               f"{gust}.{_status_note(L)}{_status_note(P)}")
    return out


def interpretation(runs: dict) -> str:
    """The interpretation choices (fixed wording), with the values the runs actually used."""
    from fwa_mj.control.ladrc_mpc.ladrc import default_td_r
    from fwa_mj.sim import controller_context

    sc = runs[("paper_spiral", "reduced", "ladrc_mpc")].res.scenario
    pid_sc = runs[("paper_spiral", "reduced", "pid")].res.scenario
    noise_sc = runs[("paper_spiral_noise", "reduced", "ladrc_mpc")].res.scenario
    lad, mpc, pid, lim = sc.controller.ladrc, sc.controller.mpc, pid_sc.controller.pid, \
        sc.plant.limits
    r = (np.full(3, lad.td_r_mps2) if lad.td_r_mps2 is not None
         else default_td_r(controller_context(sc)))
    r_txt = ", ".join(f"{v:.3g}" for v in r)
    ref, p0 = sc.reference, sc.initial.position_m
    wc = lad.wc_ratio * lad.w0_radps
    sigma = ", ".join(f"{v:g}" for v in noise_sc.noise.position_sigma_m)

    def vec(v: Iterable[float]) -> str:
        return "(" + ", ".join(f"{x:g}" for x in v) + ")"

    ff = ("no reference feed-forward (LADRC's TD rebuilds a lagging reference rate from the "
          "reference position; the PID gets no reference rate at all)"
          if not pid.velocity_feedforward else "the reference velocity fed forward")
    return f"""\
## Interpretation choices that matter

The article leaves several things open or prints them inconsistently; docs/design.md fixes them, and
these runs use those choices (the values quoted are read from the scenarios flown):

- **Horizons swapped.** Table 2 prints Np = 10 and N = 50, but the control horizon cannot exceed
  the prediction horizon (Θ has Np block rows and Nc block columns). The runs use
  Np = {mpc.Np}, Nc = {mpc.Nc}.
- **LESO error sign.** The article's `e = z1 - y` with `+β e` is unstable; the rig uses
  `e = y - z1` (the standard LESO), w0 = {lad.w0_radps:g} rad/s as in Table 2,
  {lad.discretization} discretisation.
- **LESO fed the applied control.** The observer sees the control the saturated actuators
  actually delivered, not the raw command; otherwise z3 absorbs the shortfall during
  saturation and the loop winds up.
- **TD speed factor r from the limits.** The article gives no r; the rig derives it from the
  acceleration the force limits leave per axis (r = ({r_txt}) m/s² here), so the tracking
  differentiator never asks for more than the aircraft can do.
- **Helix numbers chosen by the rig.** The article gives no radius, rate or climb: the runs use
  r = {ref.radius_m:g} m, ω = {ref.omega_radps:g} rad/s, climb {ref.climb_mps:g} m/s, from the
  article's start point {vec(p0)} m, so every helix run opens with a transient (shaded in the
  error figures, excluded from the RMSE "after {sc.evaluation_start_s:g} s").
- **A fair PID.** The article's PID is not specified. The rig's cascaded PID is tuned at the
  same bandwidth as the LADRC loop (position {pid.position_bandwidth_radps:g} rad/s against
  LADRC's wc = {lad.wc_ratio:g} w0 = {wc:g} rad/s; attitude {pid.attitude_bandwidth_radps:g}
  rad/s), with the derivative on the measurement (no derivative kick), conditional-integration
  anti-windup on the delivered force, the same force mapping, and {ff}.
- **Actuator limits.** The article gives none; both plants use |F| ≤ {vec(lim.force_N)} N and
  |M| ≤ {vec(lim.moment_Nm)} N m per body axis, so saturation is possible on the reduced plant
  too.
- **Noise units.** The article's "standard deviation of 0.5" has no unit; the rig reads it as
  metres on each position axis (σ = ({sigma}) m), seeded.
- **MuJoCo plant.** Not in the article: the wings flap at
  {sc.aircraft.flap_frequency_hz:g} Hz and their lift is physics, not a command. The
  controllers are the same, designed on the rigid-body model; the wing ripple, wing inertia and
  aerodynamic moments are part of the total disturbance the LESO (or the PID's integrator)
  must handle.
"""


def git_describe() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"
    return f"commit {head}" + (" with uncommitted changes" if dirty else "")


FIGURE_TEXT = (
    ("fig03", "Fig. 3 — altitude step",
     "Altitude step 0 → 5 m on the reduced plant; right: zoom on the target with the ±2 % band."),
    ("fig04", "Fig. 4 — 3-D helix tracking",
     "The helix without and with the article's sinusoidal disturbances (Eq. 29)."),
    ("fig05", "Fig. 5 — x, y, z positions", "Positions against the reference, per axis."),
    ("fig06", "Fig. 6 — position errors",
     "Errors `p - p_ref`; the grey band is the start-up transient excluded from the RMSE."),
    ("fig07", "Fig. 7 — Euler angles without disturbance",
     "Roll, pitch and yaw against the references the position loop hands the attitude loop."),
    ("fig08", "Fig. 8 — Euler angles with disturbance", "The same with o1, o2 of Eq. 29."),
    ("fig09", "Fig. 9 — control torques",
     "Commanded body torques; the limit is drawn where a torque comes within half of it."),
    ("fig10", "Fig. 10 — 3-D tracking with sensor noise",
     "The helix without noise and with Gaussian position noise (the article's σ = 0.5)."),
    ("fig11", "Fig. 11 — position errors with sensor noise",
     "Errors of the true position (not the measurement) with and without the noise."),
    ("noise", "Why the sensor-noise case behaves as it does",
     "LADRC-MPC with the noise: measured and true altitude, the LESO's z3 and the body-z force "
     "command against its limit, with the noise-free run for comparison."),
    ("mj3d", "MuJoCo plant — helix, 3-D", "The undisturbed helix on both plants."),
    ("mjerr", "MuJoCo plant — helix errors", "Position errors on both plants."),
    ("hover", "MuJoCo plant — hover and the wingbeat",
     "A few wingbeats of the hover: the flap schedule, the position error in x and z and the "
     "pitch, for both controllers."),
    ("leso", "MuJoCo plant — LESO z3 against the true total disturbance",
     "Hover, LADRC-MPC: per channel the true total disturbance (period-mean acceleration minus "
     "b0 U applied) and the LESO's z3, raw and averaged over one wingbeat; right: 3 wingbeats."),
    ("gust", "MuJoCo plant — helix with a side gust",
     "Scenario `mujoco_spiral`: the helix with a 1 s, 2 m/s side gust (yellow band)."),
)


def write_report(runs: dict, figs: dict[str, Path], out: Path, quick: bool,
                 wall_s: float) -> Path:
    t1, t2 = table_rows(runs)
    mode = ("**quick mode** (`--quick`): durations shortened to "
            f"{QUICK_DEFAULT_DURATION_S:g} s ("
            + ", ".join(f"{k} {v:g} s" for k, v in QUICK_DURATION_S.items())
            + "); the numbers are a smoke test, not the reproduction"
            if quick else "full scenario durations")
    n_runs = len(runs)
    lines = [
        "# Reproducing the article's simulations on the rig",
        "",
        "Li, Gao, Geng, Yang, *Predictive Control of Trajectory Tracking for Flapping-Wing "
        "Aircraft Based on Linear Active Disturbance Rejection*, Electronics 2024, 13(14), 2735: "
        "LADRC position loop over an MPC attitude loop, against a PID.",
        "",
        f"Generated by `python tools/reproduce_paper.py` — do not edit by hand; re-run it. "
        f"This version: {datetime.date.today().isoformat()}, {git_describe()}, {mode}; "
        f"{n_runs} runs in {wall_s:.0f} s wall time. Every number below is computed from "
        "those runs (`fwa_mj.compute_metrics`), and the findings are generated from the same "
        "numbers with fixed thresholds.",
        "",
        "Scenarios: `scenarios/paper_*.yaml` (article §4) flown by both controllers on the "
        "**reduced** plant (the article's rigid-body model) and on the **MuJoCo** plant "
        "(flapping wings, which the article did not have), plus `mujoco_hover` and "
        "`mujoco_spiral` (side gust) on the MuJoCo plant only. Colours: "
        "LADRC-MPC blue, PID orange, reference grey dashed.",
        "",
        "## Where the rig agrees with the article and where it does not",
        "",
    ]
    lines += [f"- {s}" for s in findings(runs)]
    lines += ["", interpretation(runs).rstrip(), "", "## Numbers", "",
              "Position errors are `p - p_ref` of the true position, RMSE and max over the "
              "evaluation window (after the first 2 s), \"whole run\" includes the start-up "
              f"transient; \"converged at\" is when |e| falls below "
              f"{CONVERGED_BAND_M * 100:g} cm for good. Attitude RMSE is against the "
              "references the position loop produced. Saturation is the share of control "
              "ticks with any commanded force or torque at its limit. Step overshoot and 2 % "
              "settling time (after the step) only for the altitude step.", "",
              "### Tracking", "", md_table(TABLE1_HEADER, t1), "",
              "### Attitude, step response and effort", "", md_table(TABLE2_HEADER, t2), "",
              "## Figures", ""]
    for key, title, caption in FIGURE_TEXT:
        rel = figs[key].relative_to(out).as_posix()
        lines += [f"### {title}", "", caption, "", f"![{title}]({rel})", ""]
    path = out / REPORT_NAME
    tmp = path.with_suffix(".md.partial")
    tmp.write_text("\n".join(lines).rstrip() + "\n")
    tmp.replace(path)
    return path


# ----------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs",
                    help="folder for paper_reproduction.md; figures go to OUT/img/paper/ "
                         "(default: docs)")
    ap.add_argument("--quick", action="store_true",
                    help="shortened runs, for a smoke test")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="parallel worker processes (default: min(2, cores))")
    args = ap.parse_args(argv)
    try:
        _plt()
    except ImportError:
        print("matplotlib is needed: pip install -e .[figures]", file=sys.stderr)
        return 2
    out = args.out.resolve()
    t0 = time.perf_counter()
    specs = run_matrix()
    print(f"flying {len(specs)} runs ({'quick' if args.quick else 'full'}) on "
          f"{args.jobs} process(es)", flush=True)
    runs = fly_all(specs, args.quick, max(1, args.jobs), lambda s: print(s, flush=True))
    figs = make_figures(runs, out / IMG_DIR)
    report = write_report(runs, figs, out, args.quick, time.perf_counter() - t0)
    print(f"wrote {report} and {len(figs)} figures in {out / IMG_DIR} "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
