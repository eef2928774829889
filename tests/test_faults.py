"""Fault injection: each shipped fault scenario ends as its file says, never with a traceback
or NaN in the metrics, for the article's controller and the PID alike (issue #6 item 3)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fwa_mj import compute_metrics, load_scenario, simulate
from fwa_mj.sim import ExitStatus

FAULTS = sorted((Path(__file__).resolve().parent.parent / "scenarios" / "faults").glob("*.yaml"))


def test_every_fault_kind_is_shipped():
    names = {p.stem for p in FAULTS}
    assert {"weak_actuators", "tumbling_gust", "dropout_hold", "dropout_missing", "outliers",
            "sensor_delay", "actuator_delay", "model_mismatch"} <= names


@pytest.mark.parametrize("path", FAULTS, ids=lambda p: p.stem)
def test_fault_scenario_meets_its_expectation(path):
    sc = load_scenario(path)
    m = compute_metrics(simulate(sc))
    assert m["expectation"]["met"], m["expectation"]["misses"]
    json.dumps(m, allow_nan=False)  # strict JSON: never NaN


@pytest.mark.parametrize("path", FAULTS, ids=lambda p: p.stem)
def test_fault_scenario_with_pid_ends_cleanly(path):
    r = simulate(load_scenario(path, {"controller.kind": "pid"}))
    assert r.status in (ExitStatus.COMPLETED, ExitStatus.DIVERGED)
    assert (r.status is ExitStatus.COMPLETED) == (r.reason == "")
    json.dumps(compute_metrics(r), allow_nan=False)


def test_faults_make_the_numbers_worse_than_the_clean_run():
    clean = compute_metrics(simulate(load_scenario(
        FAULTS[0].parent.parent / "paper_spiral_disturbed.yaml")))["position_rmse_m"]["norm"]
    for name in ("outliers", "sensor_delay", "actuator_delay", "dropout_hold"):
        faulty = compute_metrics(simulate(load_scenario(
            FAULTS[0].parent / f"{name}.yaml")))["position_rmse_m"]["norm"]
        assert faulty > clean, name


def test_dropout_hold_repeats_and_missing_blanks_the_readings():
    base = FAULTS[0].parent / "dropout_hold.yaml"
    r = simulate(load_scenario(base, {"duration_s": 11.0}))
    k0 = 1000  # t = 10 s
    assert np.all(r.meas_p[k0:k0 + 20] == r.meas_p[k0 - 1])
    assert not np.all(r.meas_p[k0 + 20] == r.meas_p[k0 - 1])
    r = simulate(load_scenario(base, {"duration_s": 11.0, "faults.dropout_mode": "missing",
                                      "controller.mpc.max_failures": 1000}))
    assert np.isnan(r.meas_p[k0:k0 + 20]).all() and np.isfinite(r.meas_p[k0 + 20]).all()
    assert r.status is ExitStatus.COMPLETED  # with a larger failure budget it rides it out
    fb = r.telemetry["mpc_fallback"]
    assert fb[k0:k0 + 20].all() and not fb[k0 + 21:].any()


def test_delays_shift_the_signals_by_whole_periods():
    base = FAULTS[0].parent / "sensor_delay.yaml"
    r = simulate(load_scenario(base, {"duration_s": 3.0}))
    assert np.allclose(r.meas_p[10:], r.p_W[7:-3])  # no noise: reading = truth 3 periods ago
    r = simulate(load_scenario(FAULTS[0].parent / "actuator_delay.yaml", {"duration_s": 3.0}))
    assert np.allclose(r.F_applied[13:], np.clip(r.F_cmd[10:-3], -15, 15))
    assert np.all(r.F_applied[:3] == 0)


def test_outliers_are_100_sigma_and_seeded():
    sc = load_scenario(FAULTS[0].parent / "outliers.yaml", {"duration_s": 10.0})
    r = simulate(sc)
    dev = np.abs(r.meas_p - r.p_W)
    big = dev > 0.25  # 50 sigma
    assert 0.004 < big.any(axis=1).mean() < 0.02  # about 1 % of the periods
    assert np.allclose(dev[big], 0.5, atol=0.03)  # 100 x 5 mm, plus the noise
    r2 = simulate(sc)
    assert np.array_equal(r.meas_p, r2.meas_p)


@pytest.mark.parametrize("case", ["infeasible", "iteration limit 1"])
def test_forced_mpc_failures_fall_back_are_counted_and_never_applied(case):
    # An impossible terminal constraint (y(t+Nc+1) = y_ref with |du| <= 1e-6) or an
    # iteration limit of 1: the QP fails, the fallback (plan shift, then hold) flies instead,
    # every fallback is counted in the metrics, and no non-finite moment is ever applied.
    ov = {"duration_s": 3.0,
          "controller.mpc.max_failures": 10**6}
    if case == "infeasible":
        ov.update({"controller.mpc.terminal_constraint": True,
                   "controller.mpc.du_max_Nm": 1e-6,
                   "initial.euler_deg": [20.0, 0.0, 0.0]})
    else:
        ov["controller.mpc.max_iter"] = 1
    r = simulate(load_scenario(FAULTS[0].parent.parent / "paper_spiral.yaml", ov))
    m = compute_metrics(r)
    assert m["mpc"]["fallbacks"] > 0.5 * m["mpc"]["solves"]
    assert m["mpc"]["fallbacks"] == int(r.telemetry["mpc_fallback"].sum())
    assert np.isfinite(r.M_applied).all() and np.isfinite(r.M_cmd).all()
    assert np.all(np.abs(r.M_cmd) <= 0.5 + 1e-12)
    json.dumps(m, allow_nan=False)


def test_mpc_failure_streak_ends_the_run_with_its_reason():
    sc = load_scenario(FAULTS[0].parent.parent / "paper_spiral.yaml",
                       {"duration_s": 3.0, "controller.mpc.max_iter": 1,
                        "controller.mpc.max_failures": 5})
    r = simulate(sc)
    assert r.status is ExitStatus.DIVERGED and "MPC failure streak" in r.reason
    assert r.t_end_s < 0.2
