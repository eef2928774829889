"""The dense QP backend (``controller.mpc.solver: daqp``) solves the same attitude QP as OSQP.

Reference implementation check on QPs recorded from real closed-loop runs (docs/design.md §6,
§11): each recorded QP (state, previewed reference, linearisation rates, previous input) is
solved by a DAQP-backed MPC and by an OSQP-backed one at a far tighter tolerance than the
rig's default; their first moves agree to 1e-4 of the increment limit.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from conftest import make_scenario

from fwa_mj import simulate
from fwa_mj.control.ladrc_mpc.mpc import AttitudeMpc
from fwa_mj.sim import make_controller

pytest.importorskip("daqp")


def _record(scenario: str, overrides: dict[str, Any]) -> tuple[Any, list[tuple[Any, ...]]]:
    """Fly a scenario, keeping every QP the MPC was asked: (x, y_ref, lin_rates, u_prev)."""
    sc = make_scenario(scenario, overrides)
    ctrl = make_controller(sc)
    mpc = ctrl.attitude  # type: ignore[attr-defined]
    calls: list[tuple[Any, ...]] = []
    solve = mpc.solve

    def recording(x: Any, y_ref: Any, lin_rates: Any = None) -> Any:
        calls.append((np.array(x), np.array(y_ref), None if lin_rates is None
                      else np.array(lin_rates), mpc.u_prev))
        return solve(x, y_ref, lin_rates)

    mpc.solve = recording
    simulate(sc, controller=ctrl)
    return sc, calls


@pytest.mark.parametrize("scenario, overrides", [
    ("paper_spiral_disturbed", {"duration_s": 4.0}),
    ("paper_spiral_noise", {"duration_s": 2.5}),  # moves on their limits: active constraints
    ("paper_spiral_disturbed", {"duration_s": 1.0, "evaluation_start_s": 0.0,
                                "plant.kind": "mujoco"}),
])
def test_daqp_first_moves_equal_a_tight_osqp_on_recorded_qps(scenario: str,
                                                            overrides: dict[str, Any]) -> None:
    sc, calls = _record(scenario, overrides)
    cfg = sc.controller.mpc
    ctx = (sc.aircraft.inertia_kgm2, sc.plant.limits.moment_Nm, sc.control_period_s)
    tight = dataclasses.replace(cfg, solver="osqp", eps_abs=1e-10, eps_rel=1e-10,
                                max_iter=200_000)
    dense = dataclasses.replace(cfg, solver="daqp")
    ref, fast = AttitudeMpc(tight, *ctx), AttitudeMpc(dense, *ctx)
    du_max, u_max = np.asarray(cfg.du_max_Nm), np.asarray(sc.plant.limits.moment_Nm)
    worst, on_limit = 0.0, 0
    for x, y_ref, lin, u_prev in calls:
        moves = []
        for mpc in (ref, fast):
            mpc.reset(u_prev)  # the same previous input and a cold start for both
            M, stats = mpc.solve(x, y_ref, lin)
            assert not stats.fallback, stats.status
            moves.append(M - u_prev)
        worst = max(worst, float(np.max(np.abs(moves[0] - moves[1]) / du_max)))
        at_du = np.abs(moves[1]) >= du_max * (1 - 1e-6)
        at_u = np.abs(u_prev + moves[1]) >= u_max * (1 - 1e-6)
        on_limit += int(np.any(at_du | at_u))
    assert len(calls) >= 100
    assert worst <= 1e-4, f"largest first-move difference {worst:.2e} of du_max"
    if scenario == "paper_spiral_noise":
        assert on_limit > 0.2 * len(calls)  # constrained QPs really were exercised


def test_daqp_flies_the_headline_scenario_like_osqp() -> None:
    osqp = simulate(make_scenario("paper_spiral_disturbed", {"duration_s": 6.0}))
    daqp = simulate(make_scenario("paper_spiral_disturbed", {"duration_s": 6.0,
                                                           "controller.mpc.solver": "daqp"}))
    np.testing.assert_allclose(daqp.p_W, osqp.p_W, atol=1e-6)
    # the default OSQP stops at eps 1e-5, so its moves carry errors of that order; the paths
    # (what the moves do) agree to a micrometre
    np.testing.assert_allclose(daqp.M_cmd, osqp.M_cmd, atol=1e-3 * 0.1)


@pytest.mark.parametrize("overrides, starve", [
    ({"duration_s": 1.5}, False),
    ({"duration_s": 1.0, "controller.mpc.relinearize_radps": 0.0,  # new matrices every step
      "controller.mpc.linearize_about": "state"}, False),
    ({"duration_s": 1.5}, True),  # every 7th solve allowed one iteration: real failures
])
def test_daqp_workspace_answers_as_a_fresh_solve(monkeypatch: pytest.MonkeyPatch,
                                                 overrides: dict[str, Any],
                                                 starve: bool) -> None:
    """The persistent DAQP workspace (set up once, then updated, each solve starting from
    the last one's working set) against ``daqp.solve`` from a cold start, which sets every QP
    up afresh: the same moves to rounding over a flight's QPs in order (docs/performance.md,
    "The reduced loop"), and a solve after a failed one starts cold, never from the failed
    working set."""
    import daqp

    from fwa_mj.control.ladrc_mpc import mpc as mpc_mod

    asked: list[tuple[Any, ...]] = []
    solve = mpc_mod._DaqpQp.solve

    def recording(self: Any, q: Any, lo: Any, hi: Any) -> Any:
        inputs = (self._H.copy(), q.copy(), self._Ag.copy(), hi.copy(), lo.copy())
        cold = self._seeded and np.array_equal(self._sense, self._sense0)
        starved = starve and len(asked) % 7 == 3
        if starved:  # DAQP stops at its iteration limit, its workspace mid-way
            self._model.settings = {"iter_limit": 1}
        out = solve(self, q, lo, hi)
        if starved:
            self._model.settings = {"iter_limit": self.max_iter}
        asked.append((inputs, cold, self._sense0.copy(), out))
        return out

    monkeypatch.setattr(mpc_mod._DaqpQp, "solve", recording)
    sc = make_scenario("paper_spiral_noise", {**overrides, "evaluation_start_s": 0.0,
                                              "controller.mpc.solver": "daqp"})
    simulate(sc)
    assert len(asked) >= 100
    assert asked[0][1]  # the first solve starts cold (the MPC's reset)
    failed = 0
    for i, ((H, q, A, hi, lo), _, sense0, (status, _, _, x, _)) in enumerate(asked):
        if status != mpc_mod._DaqpQp.solved:
            failed += 1
            if i + 1 < len(asked):
                assert asked[i + 1][1], f"solve {i + 1} after a failure did not start cold"
            continue
        x_ref, _, flag, _ = daqp.solve(H, q, A, hi, lo, sense0.copy(), iter_limit=10**6)
        assert flag == 1
        np.testing.assert_allclose(x, x_ref, rtol=0, atol=1e-10)
    if starve:
        assert failed > 10  # the failure path (and its cold re-seed) was exercised
    else:
        assert failed == 0
    if sc.controller.mpc.relinearize_radps == 0.0:
        assert len({H.tobytes() for (H, *_), *_ in asked}) > 10  # and the matrix updates


def test_a_daqp_controller_does_not_import_osqp() -> None:
    """A DAQP run needs neither OSQP nor scipy.sparse (some 40 ms of imports, jinja2 among
    them, inside realtime_factor); a fresh process shows whether they came in."""
    import subprocess
    import sys

    code = ("import sys; from fwa_mj import load_scenario, simulate\n"
            "sc = load_scenario('paper_spiral_disturbed', {'controller.mpc.solver': 'daqp',"
            " 'duration_s': 0.1, 'evaluation_start_s': 0.0})\n"
            "assert simulate(sc).status.value == 'completed'\n"
            "print(sorted(m for m in ('osqp', 'jinja2', 'scipy.sparse') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr
