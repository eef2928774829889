"""Run metrics (docs/design.md §10): one JSON-serialisable dict per run.

The core metrics are the same for every run; each component adds its own through the hook it
registers (:mod:`fwa_mj.registry`): the LADRC-MPC its LESO and MPC figures (``eso``, ``mpc``),
the MuJoCo plant what the wingbeat does (``wingbeat``) and what its actuators did
(``actuation``, in either actuation mode). Those keys are always present, null
where the run has none, so sweeps and comparisons have one set of columns.

Every number is finite or null: a metric that cannot be computed (an empty window, a run that
ended before the window) is null, never NaN, so metrics.json always parses as strict JSON.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import CruiseRef, StepRef
from fwa_mj.registry import (
    MetricDoc,
    controller_component,
    estimator_component,
    plant_component,
)
from fwa_mj.rotations import wrap_angle
from fwa_mj.sim import RunResult

Array = NDArray[np.float64]

__all__ = ["compute_metrics", "step_metrics", "saturation_axes", "SATURATION_TOL",
           "METRICS_VERSION", "COMPONENT_KEYS", "finite", "tone", "AXES", "METRICS_DOC"]

METRICS_VERSION = 1
AXES = ("x", "y", "z")
#: metrics that components fill in (null in a run whose components have none)
COMPONENT_KEYS = ("eso", "wingbeat", "mpc", "actuation", "reference_feasibility")


#: every key :func:`compute_metrics` writes itself (the components document theirs in their
#: registration: fwa_mj/registry.py MetricDoc); docs/reference/metrics.md is made of these
METRICS_DOC: tuple[MetricDoc, ...] = (
    MetricDoc("metrics_version", "", "version of this file's layout (bumped when a key "
              "changes meaning)"),
    MetricDoc("scenario", "", "the scenario's name"),
    MetricDoc("plant", "", "plant.kind that flew"),
    MetricDoc("controller", "", "controller.kind that flew"),
    MetricDoc("seed", "", "the run's seed"),
    MetricDoc("status", "", "completed, diverged, interrupted or invalid"),
    MetricDoc("reason", "", "why a run that did not complete ended ('' when it completed)"),
    MetricDoc("t_end_s", "s", "simulated time when the run ended"),
    MetricDoc("duration_s", "s", "the scenario's duration"),
    MetricDoc("evaluation_start_s", "s", "start of the metrics window: every '(window)' "
              "metric is over the periods from here to the end"),
    MetricDoc("position_rmse_m", "m", "RMS of the position error p_W - p_ref per axis {x, y, "
              "z} and of its norm (window)"),
    MetricDoc("position_max_error_m", "m", "largest |error| per axis and of the norm "
              "(window)"),
    MetricDoc("position_rmse_whole_run_m", "m", "position_rmse_m over the whole run, the "
              "start-up transient included"),
    MetricDoc("position_max_error_whole_run_m", "m", "position_max_error_m over the whole run"),
    MetricDoc("attitude_rmse_rad", "rad", "RMS of the wrapped difference between the attitude "
              "and the controller's attitude reference {roll, pitch, yaw} (window; null when "
              "the controller gives none)"),
    MetricDoc("control.force_rms_N", "N", "RMS of |F_B| commanded"),
    MetricDoc("control.torque_rms_Nm", "N m", "RMS of |M_B| commanded"),
    MetricDoc("control.saturation_fraction", "", "share of periods with any force or moment "
              "axis at its plant.limits bound (a plant may count its own actuators' bounds "
              "instead: the MuJoCo plant's flapping mode)"),
    MetricDoc("step", "", "for a step reference, or a cruise reference's height step: the "
              "stepped axis, overshoot_pct (%), rise_time_s (10-90 %, s) and settling_time_s "
              "(2 % band, s)"),
    MetricDoc("speed_step", "m/s, s", "for a cruise reference's speed step: target_mps, the "
              "beat-mean airspeed_after_mps and error_after_mps judged_after_s after the step, "
              "settling_time_s into a band_mps band"),
    MetricDoc("expectation", "", "when the scenario has an expect: section: met (bool) and the "
              "misses (text), checked against these metrics"),
    MetricDoc("wall_s", "s", "wall time of simulate(): building the plant, controller and "
              "estimator, the kernels' first calls, the flight (README, 'Speed')"),
    MetricDoc("sim_s", "s", "simulated seconds (t_end_s)"),
    MetricDoc("realtime_factor", "", "sim_s / wall_s"),
)


def finite(x: float | np.floating[Any] | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _rmse_axes(err: Array) -> dict[str, float | None]:
    if err.shape[0] == 0:
        return {**{a: None for a in AXES}, "norm": None}
    out: dict[str, float | None] = {a: finite(np.sqrt(np.mean(err[:, i] ** 2)))
                                    for i, a in enumerate(AXES)}
    out["norm"] = finite(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))
    return out


def _max_axes(err: Array) -> dict[str, float | None]:
    if err.shape[0] == 0:
        return {**{a: None for a in AXES}, "norm": None}
    out: dict[str, float | None] = {a: finite(np.max(np.abs(err[:, i])))
                                    for i, a in enumerate(AXES)}
    out["norm"] = finite(np.max(np.linalg.norm(err, axis=1)))
    return out


def step_metrics(t: Array, y: Array, y0: float, y1: float, t_step: float,
                 band: float = 0.02) -> dict[str, float | None]:
    """Overshoot (% of the step), 10-90 % rise time and 2 % settling time (s after the step)."""
    span = y1 - y0
    if span == 0 or t.size == 0:
        return {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
    after = t >= t_step
    ta, ya = t[after] - t_step, (y[after] - y0) / span
    if ta.size == 0:
        return {"overshoot_pct": None, "rise_time_s": None, "settling_time_s": None}
    overshoot = max(0.0, float(np.max(ya)) - 1.0) * 100.0
    i10 = np.argmax(ya >= 0.1) if np.any(ya >= 0.1) else None
    i90 = np.argmax(ya >= 0.9) if np.any(ya >= 0.9) else None
    rise = float(ta[i90] - ta[i10]) if i10 is not None and i90 is not None else None
    outside = np.abs(ya - 1.0) > band
    if not outside[-1]:
        last_out = np.nonzero(outside)[0]
        settle = float(ta[last_out[-1] + 1]) if last_out.size else 0.0
    else:
        settle = None  # never settled within the run
    return {"overshoot_pct": finite(overshoot), "rise_time_s": finite(rise),
            "settling_time_s": finite(settle)}


#: airspeed band of the speed step's settling, m/s (docs/autopilot.md)
SPEED_BAND_MPS = 0.2
#: the speed step is judged this long after it, s
SPEED_STEP_WINDOW_S = 5.0
#: the moving mean's window without a flap frequency in the run, s
_DEFAULT_BEAT_S = 0.2


def beat_mean_airspeed(res: RunResult) -> Array:
    """(n,) airspeed averaged over the last wingbeat at each period, m/s: the norm of the
    velocity relative to the plant's wind (``extra['wind_W']``, still air without one),
    averaged over 1 / f at the flap frequency the run's actuators report (a 0.2 s window
    without one)."""
    v = res.v_W - np.asarray(res.extra.get("wind_W", np.zeros((res.n, 3))))[:res.n]
    speed = np.linalg.norm(v, axis=1)
    ts = res.scenario.control_period_s
    act = res.extra.get("actuators") or {}
    names = tuple(act.get("names", ()))
    f = (np.asarray(act["achieved"], dtype=float)[:, names.index("frequency")]
         if "frequency" in names and "achieved" in act else np.array([]))
    out = np.empty_like(speed)
    c = np.concatenate([[0.0], np.cumsum(speed)])
    for k in range(speed.size):
        fk = f[k] if k < f.size and np.isfinite(f[k]) and f[k] > 0 else 1.0 / _DEFAULT_BEAT_S
        n = max(1, min(k + 1, int(round(1.0 / (fk * ts)))))
        out[k] = (c[k + 1] - c[k + 1 - n]) / n
    return out


def cruise_step_metrics(res: RunResult, ref: CruiseRef) -> dict[str, Any]:
    """The steps of a cruise reference: ``step`` (the height step's overshoot, rise and 2 %
    settling, as a step reference's) and ``speed_step`` (the beat-mean airspeed
    SPEED_STEP_WINDOW_S after the step against the new speed, and when it last left the
    SPEED_BAND_MPS band)."""
    out: dict[str, Any] = {}
    t = res.t
    if ref.height_step_m != 0.0:
        z = res.p_W[:, 2] - ref.climb_mps * t
        z0 = ref.start_m[2]
        out["step"] = {"axis": "z", **step_metrics(t, z, z0, z0 + ref.height_step_m,
                                                   ref.height_step_time_s)}
    if ref.speed_step_mps != 0.0:
        target = math.hypot(ref.speed_mps + ref.speed_step_mps, ref.climb_mps)
        V = beat_mean_airspeed(res) if res.n else np.zeros(0)
        t_judge = ref.speed_step_time_s + SPEED_STEP_WINDOW_S
        k = int(round(t_judge / res.scenario.control_period_s))
        after = V[k] if 0 <= k < V.size else None
        late = t >= ref.speed_step_time_s
        outside = np.abs(V - target) > SPEED_BAND_MPS
        settle = None
        if late.any() and not outside[-1]:
            bad = np.nonzero(outside & late)[0]
            settle = float(t[bad[-1] + 1] - ref.speed_step_time_s) if bad.size else 0.0
        out["speed_step"] = {"target_mps": target, "airspeed_after_mps": finite(after),
                             "error_after_mps": finite(None if after is None
                                                       else after - target),
                             "judged_after_s": SPEED_STEP_WINDOW_S,
                             "settling_time_s": finite(settle), "band_mps": SPEED_BAND_MPS}
    return out


def tone(t: Array, x: Array, f: float) -> complex:
    """Complex amplitude of x at frequency f (Hz) over the samples (single-bin DFT, mean
    removed), so that x ~ |A| cos(2 pi f t + arg A)."""
    x = x - np.mean(x)
    return complex(2.0 / x.size * np.sum(x * np.exp(-2j * np.pi * f * t)))


def check_expectation(sc_expect: Any, m: dict[str, Any]) -> list[str]:
    """The ways a run's metrics miss the scenario's `expect` section (empty: it held)."""
    misses = []
    if sc_expect.status != "any" and m["status"] != sc_expect.status:
        misses.append(f"status {m['status']} (expected {sc_expect.status})")
    if sc_expect.reason_contains and sc_expect.reason_contains not in (m["reason"] or ""):
        misses.append(f"reason {m['reason']!r} does not contain {sc_expect.reason_contains!r}")
    bound = sc_expect.max_position_rmse_m
    rmse = m["position_rmse_m"]["norm"]
    if bound is not None and (rmse is None or rmse > bound):
        misses.append(f"position RMSE {rmse} m above {bound:g} m")
    return misses


#: a command within this fraction of its limit counts as saturated: the MPC's moment meets
#: its bound only to the QP tolerance (~1e-5), and whether 0.49999 N m "is" the limit must not
#: depend on the solver's last iterate
SATURATION_TOL = 1e-3


def saturation_axes(res: RunResult) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(n, 3) masks of the force and moment command axes at their limits, per period."""
    lim = res.scenario.plant.limits
    F_lim = np.asarray(lim.force_N, float) * (1 - SATURATION_TOL)
    M_lim = np.asarray(lim.moment_Nm, float) * (1 - SATURATION_TOL)
    return np.abs(res.F_cmd) >= F_lim, np.abs(res.M_cmd) >= M_lim


def compute_metrics(res: RunResult) -> dict[str, Any]:
    """The metrics dict of a run (keys of docs/design.md §10, plus a few more)."""
    sc = res.scenario
    t = res.t
    win = t >= sc.evaluation_start_s
    err = res.p_W - res.p_ref
    att_err = wrap_angle(res.euler - res.euler_ref)  # yaw: truth and reference unwrap apart
    finite_att = np.all(np.isfinite(att_err), axis=1)
    att_win = win & finite_att
    F_cmd = res.F_cmd
    F_sat, M_sat = saturation_axes(res)
    sat = F_sat.any(axis=1) | M_sat.any(axis=1)
    ok_rows = np.all(np.isfinite(res.F_applied), axis=1)
    m: dict[str, Any] = {
        "metrics_version": METRICS_VERSION,
        "scenario": sc.name,
        "plant": sc.plant.kind,
        "controller": sc.controller.kind,
        "seed": sc.seed,
        "status": res.status.value,
        "reason": res.reason,
        "t_end_s": finite(res.t_end_s),
        "duration_s": sc.duration_s,
        "evaluation_start_s": sc.evaluation_start_s,
        "position_rmse_m": _rmse_axes(err[win]),
        "position_max_error_m": _max_axes(err[win]),
        "position_rmse_whole_run_m": _rmse_axes(err),
        "position_max_error_whole_run_m": _max_axes(err),
        "attitude_rmse_rad": {
            name: (finite(np.sqrt(np.mean(att_err[att_win, i] ** 2))) if att_win.any() else None)
            for i, name in enumerate(("roll", "pitch", "yaw"))},
        "control": {
            "force_rms_N": finite(np.sqrt(np.mean(np.sum(F_cmd[ok_rows] ** 2, axis=1))))
            if ok_rows.any() else None,
            "torque_rms_Nm": finite(np.sqrt(np.mean(np.sum(res.M_cmd[ok_rows] ** 2, axis=1))))
            if ok_rows.any() else None,
            "saturation_fraction": finite(np.mean(sat)) if res.n else None,
        },
    }
    if isinstance(sc.reference, StepRef):
        ref = sc.reference
        d = np.asarray(ref.target_m) - np.asarray(ref.start_m)
        axis = int(np.argmax(np.abs(d)))
        m["step"] = {"axis": AXES[axis], **step_metrics(t, res.p_W[:, axis], ref.start_m[axis],
                                                        ref.target_m[axis], ref.time_s)}
    if isinstance(sc.reference, CruiseRef):
        m.update(cruise_step_metrics(res, sc.reference))
    m.update(dict.fromkeys(COMPONENT_KEYS))
    for hook in (controller_component(sc).metrics, plant_component(sc).metrics,
                 estimator_component(sc).metrics):  # truth has none: its runs keep their keys
        if hook is not None:
            out = dict(hook(res, win))
            m["control"].update(out.pop("control", None) or {})  # a component's say on it
            m.update(out)
    exp = sc.expect
    if exp.status != "any" or exp.reason_contains or exp.max_position_rmse_m is not None:
        misses = check_expectation(exp, m)
        m["expectation"] = {"met": not misses, "misses": misses}
    m["wall_s"] = finite(res.wall_s)
    m["sim_s"] = finite(res.t_end_s)
    m["realtime_factor"] = finite(res.t_end_s / res.wall_s) if res.wall_s > 0 else None
    return m
