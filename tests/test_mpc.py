"""Attitude MPC (article §3.2, docs/design.md §6): oracles, constraints, failure policy, closed
loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import osqp
import pytest
import scipy.linalg

import fwa_mj.control.ladrc_mpc.mpc as mpc_mod
from fwa_mj.control.ladrc_mpc.config import MpcConfig
from fwa_mj.control.ladrc_mpc.mpc import AttitudeMpc

# Distinct principal moments so that every gyroscopic coupling is non-zero.
INERTIA = (0.015, 0.02, 0.03)
LIMIT_NM = (0.5, 0.5, 0.5)
TS = 0.01
WIDE = 1e3  # N m: bounds that never bind


def make(inertia=INERTIA, limit=LIMIT_NM, **cfg_kw) -> AttitudeMpc:
    return AttitudeMpc(dataclasses.replace(MpcConfig(), **cfg_kw), inertia, limit, TS)


def euler_dynamics(x: np.ndarray, u: np.ndarray, inertia=INERTIA) -> np.ndarray:
    """Article Eq. 18: Euler's equations written in the Euler rates (the MPC's own plant)."""
    Ix, Iy, Iz = inertia
    dphi, dtheta, dpsi = x[1], x[3], x[5]
    return np.array([dphi, (Iy - Iz) / Ix * dtheta * dpsi + u[0] / Ix,
                     dtheta, (Iz - Ix) / Iy * dphi * dpsi + u[1] / Iy,
                     dpsi, (Ix - Iy) / Iz * dphi * dtheta + u[2] / Iz])


def rk4_period(x: np.ndarray, u: np.ndarray, ts: float = TS, substeps: int = 10) -> np.ndarray:
    """Zero-order hold of u over one control period, RK4 sub-steps."""
    h = ts / substeps
    for _ in range(substeps):
        k1 = euler_dynamics(x, u)
        k2 = euler_dynamics(x + h / 2 * k1, u)
        k3 = euler_dynamics(x + h / 2 * k2, u)
        k4 = euler_dynamics(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def augment(Ad: np.ndarray, Bd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A~, B~, C~ of article Eq. 23, built here independently of the controller."""
    At = np.block([[Ad, Bd], [np.zeros((3, 6)), np.eye(3)]])
    Bt = np.vstack([Bd, np.eye(3)])
    Ct = np.zeros((3, 9))
    Ct[0, 0] = Ct[1, 2] = Ct[2, 4] = 1.0
    return At, Bt, Ct


def simulate_outputs(Ad, Bd, xi0, dU, Np):
    """(Np, 3) outputs y_1..y_Np of the augmented model for moves dU (Nc, 3), then du = 0."""
    At, Bt, Ct = augment(Ad, Bd)
    xi, out = np.array(xi0, float), []
    for j in range(Np):
        du = dU[j] if j < len(dU) else np.zeros(3)
        xi = At @ xi + Bt @ du
        out.append(Ct @ xi)
    return np.array(out)


def riccati_first_move(Ad, Bd, Q, S, R, Np, Nc, xi0, r):
    """First move of the finite-horizon LQ tracking problem by backward dynamic programming.

    State z = [xi; r] with r constant; output error e = C~ xi - r = E z; stage j = 1..Np-1 costs
    e'Qe, stage Np costs e'Se, moves du_0..du_{Nc-1} cost du'R du and du_j = 0 for j >= Nc.
    """
    At, Bt, Ct = augment(Ad, Bd)
    Az = scipy.linalg.block_diag(At, np.eye(3))
    Bz = np.vstack([Bt, np.zeros((3, 3))])
    E = np.hstack([Ct, -np.eye(3)])
    Qz, Sz = E.T @ np.diag(Q) @ E, E.T @ np.diag(S) @ E
    Rm = np.diag(R)
    P = Sz
    for j in range(Np - 1, 0, -1):
        if j < Nc:
            K = np.linalg.solve(Rm + Bz.T @ P @ Bz, Bz.T @ P @ Az)
            P = Qz + Az.T @ P @ (Az - Bz @ K)
        else:
            P = Qz + Az.T @ P @ Az
        P = 0.5 * (P + P.T)
    K0 = np.linalg.solve(Rm + Bz.T @ P @ Bz, Bz.T @ P @ Az)
    return -K0 @ np.concatenate([xi0, r])


X0 = np.array([0.05, 0.4, -0.03, -0.3, 0.02, 0.5])  # rad, rad/s: all couplings active
U0 = np.array([0.02, -0.03, 0.01])  # N m, u_{k-1}
R0 = np.array([0.2, -0.1, 0.15])  # rad


# ----------------------------------------------------------------------------- (1) oracles


@pytest.mark.parametrize("Np, Nc", [(20, 20), (30, 8)])
@pytest.mark.parametrize("discretization", ["euler", "zoh"])
def test_unconstrained_first_move_equals_riccati(Np, Nc, discretization):
    mpc = make(limit=(WIDE,) * 3, Np=Np, Nc=Nc, du_max_Nm=(WIDE,) * 3, Q=(10.0, 4.0, 7.0),
               S=(20.0, 30.0, 5.0), R=(10.0, 3.0, 1.0), eps_abs=1e-9, eps_rel=1e-9,
               max_iter=200000, discretization=discretization)
    mpc.reset(U0)
    M_B, stats = mpc.solve(X0, R0)
    assert stats.status == "solved" and not stats.fallback
    # The controller linearised about X0's rates; the oracle uses the same discrete model.
    np.testing.assert_array_equal(mpc.linearization_rates, X0[1::2])
    _, _, Ad, Bd = mpc.model(X0[1::2])
    cfg = mpc.cfg
    du_dp = riccati_first_move(Ad, Bd, cfg.Q, cfg.S, cfg.R, Np, Nc, np.r_[X0, U0], R0)
    du_mpc = M_B - U0
    assert np.linalg.norm(du_mpc - du_dp) <= 1e-6 * np.linalg.norm(du_dp)


def test_condensed_prediction_matches_simulation():
    """Y = Psi xi + Theta dU (article Eqs. 24-26) against stepping the augmented model."""
    mpc = make(Np=15, Nc=6, relinearize_radps=0.0)
    mpc.solve(X0, R0)  # linearise about X0's rates
    Psi, Theta, H = mpc.condensed()
    _, _, Ad, Bd = mpc.model(X0[1::2])
    rng = np.random.default_rng(1)
    xi0, dU = rng.normal(size=9), rng.normal(size=(6, 3))
    Y_sim = simulate_outputs(Ad, Bd, xi0, dU, 15)
    np.testing.assert_allclose(Psi @ xi0 + Theta @ dU.ravel(), Y_sim.ravel(), rtol=1e-12,
                               atol=1e-12)
    for got, want in zip(mpc.augmented(), augment(Ad, Bd), strict=True):
        np.testing.assert_array_equal(got, want)
    # H = Theta' Qbar Theta + Rbar, S on the last output (article Eq. 27)
    qw = np.tile(mpc.cfg.Q, 15)
    qw[-3:] = mpc.cfg.S
    np.testing.assert_allclose(H, Theta.T @ np.diag(qw) @ Theta
                               + np.diag(np.tile(mpc.cfg.R, 6)), rtol=1e-12)


def test_previewed_reference_matches_least_squares():
    """A (Np, 3) preview: row j-1 is the reference for y_j; oracle from simulated matrices."""
    Np, Nc = 12, 5
    mpc = make(limit=(WIDE,) * 3, Np=Np, Nc=Nc, du_max_Nm=(WIDE,) * 3, eps_abs=1e-10,
               eps_rel=1e-10, max_iter=200000)
    mpc.reset(U0)
    t = np.arange(1, Np + 1)[:, None] * TS
    preview = R0 * np.sin(4.0 * t + np.array([0.0, 1.0, 2.0]))
    M_B, stats = mpc.solve(X0, preview)
    assert not stats.fallback
    _, _, Ad, Bd = mpc.model(X0[1::2])
    xi0 = np.r_[X0, U0]
    free = simulate_outputs(Ad, Bd, xi0, np.zeros((0, 3)), Np).ravel()
    Theta = np.column_stack([  # response to one unit increment, column by column
        simulate_outputs(Ad, Bd, np.zeros(9), np.eye(3 * Nc)[c].reshape(Nc, 3), Np).ravel()
        for c in range(3 * Nc)])
    qw = np.tile(mpc.cfg.Q, Np)
    qw[-3:] = mpc.cfg.S
    sq, sr = np.sqrt(qw), np.sqrt(np.tile(mpc.cfg.R, Nc))
    lhs = np.vstack([sq[:, None] * Theta, np.diag(sr)])
    rhs = np.concatenate([sq * (preview.ravel() - free), np.zeros(3 * Nc)])
    dU = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    np.testing.assert_allclose(M_B - U0, dU[:3], rtol=1e-6, atol=1e-9)
    # a constant reference given as (3,) is the same QP as the tiled (Np, 3) preview
    a, b = make(Np=Np, Nc=Nc), make(Np=Np, Nc=Nc)
    np.testing.assert_array_equal(a.solve(X0, R0)[0], b.solve(X0, np.tile(R0, (Np, 1)))[0])


# ------------------------------------------------------------------------------- (2) model


def test_model_input_matrix_and_gyroscopic_terms():
    mpc = make()
    Ix, Iy, Iz = INERTIA
    rng = np.random.default_rng(2)
    x0 = rng.normal(size=6)
    A, B, Ad, Bd = mpc.model(x0[1::2])
    B_expected = np.zeros((6, 3))
    B_expected[1, 0], B_expected[3, 1], B_expected[5, 2] = 1 / Ix, 1 / Iy, 1 / Iz
    np.testing.assert_array_equal(B, B_expected)
    # the article's split form reproduces the nonlinear right-hand side at the operating point
    np.testing.assert_allclose(A @ x0, euler_dynamics(x0, np.zeros(3)), rtol=1e-14, atol=1e-15)
    # ... and is exactly half the Jacobian of each bilinear term (article Eq. 20 as printed)
    assert A[1, 3] == pytest.approx(0.5 * (Iy - Iz) / Ix * x0[5])
    assert A[3, 5] == pytest.approx(0.5 * (Iz - Ix) / Iy * x0[1])
    assert A[5, 1] == pytest.approx(0.5 * (Ix - Iy) / Iz * x0[3])
    np.testing.assert_allclose(Ad, np.eye(6) + A * TS, rtol=0, atol=0)  # article Eq. 22
    np.testing.assert_allclose(Bd, B * TS, rtol=0, atol=0)


def test_zoh_discretisation_is_exact_for_the_linear_model():
    mpc = make(discretization="zoh")
    rates = np.array([0.7, -0.4, 1.1])
    A, B, Ad, Bd = mpc.model(rates)
    x, u = np.array([0.1, 0.2, -0.3, 0.4, 0.5, -0.6]), np.array([0.03, -0.02, 0.05])
    h, xk = TS / 200, x.copy()
    for _ in range(200):  # RK4 of x' = A x + B u, error ~ h^4
        k1 = A @ xk + B @ u
        k2 = A @ (xk + h / 2 * k1) + B @ u
        k3 = A @ (xk + h / 2 * k2) + B @ u
        k4 = A @ (xk + h * k3) + B @ u
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(Ad @ x + Bd @ u, xk, rtol=1e-12, atol=1e-14)
    assert np.abs(Ad - (np.eye(6) + A * TS)).max() > 1e-6  # it is not the Euler form


def test_relinearisation_threshold():
    mpc = make(relinearize_radps=0.1)
    x = np.zeros(6)
    mpc.solve(x, R0)
    assert mpc.relinearizations == 0
    x[1::2] = (0.05, -0.09, 0.0)  # within 0.1 rad/s of the point (0, 0, 0)
    mpc.solve(x, R0)
    assert mpc.relinearizations == 0
    x[3] = -0.11
    mpc.solve(x, R0)
    assert mpc.relinearizations == 1
    np.testing.assert_array_equal(mpc.linearization_rates, x[1::2])
    every = make(relinearize_radps=0.0)
    for _ in range(3):
        every.solve(np.zeros(6), R0)
    assert every.relinearizations == 3


def test_rejects_bad_horizons_and_shapes():
    with pytest.raises(ValueError, match="Nc <= Np"):
        make(Np=10, Nc=50)
    mpc = make(Np=10, Nc=5)
    with pytest.raises(ValueError, match="x of shape"):
        mpc.solve(np.zeros(5), R0)
    with pytest.raises(ValueError, match="y_ref of shape"):
        mpc.solve(np.zeros(6), np.zeros((9, 3)))


# ------------------------------------------------------------------------- (3) constraints


def test_tight_limits_hold_and_bind():
    u_lim, du_lim = 0.05, 0.01
    mpc = make(limit=(u_lim,) * 3, du_max_Nm=(du_lim,) * 3)
    x, ref = np.zeros(6), np.array([0.3, -0.3, 0.3])
    U, prev = [], mpc.u_prev
    for _ in range(150):
        u_before = mpc.u_prev
        M_B, stats = mpc.solve(x, ref)
        assert not stats.fallback
        # the QP's own plan respects Eq. 28 before any clipping, to OSQP's primal tolerance
        # eps_abs + eps_rel max|A dU| (unscaled termination)
        plan = mpc.plan
        tol = 1.1 * (mpc.cfg.eps_abs + mpc.cfg.eps_rel * u_lim)
        assert np.abs(plan).max() <= du_lim + tol
        assert np.abs(u_before + np.cumsum(plan, axis=0)).max() <= u_lim + tol
        U.append(M_B)
        x = rk4_period(x, M_B)
    U = np.array(U)
    dU = np.diff(np.vstack([prev, U]), axis=0)
    assert np.abs(U).max() <= u_lim and np.abs(dU).max() <= du_lim * (1 + 1e-12)
    # the limits really bind, so the checks above test something
    assert np.abs(U).max() >= 0.999 * u_lim and np.abs(dU).max() >= 0.999 * du_lim


def test_terminal_equality_holds_when_feasible():
    mpc = make(terminal_constraint=True, Np=20, Nc=8)
    x = np.array([0.0, 0.3, 0.0, 0.2, 0.0, -0.4])
    ref = np.array([0.03, 0.02, -0.04])
    _, stats = mpc.solve(x, ref)
    assert stats.status == "solved"
    _, _, Ad, Bd = mpc.model(x[1::2])
    Y = simulate_outputs(Ad, Bd, np.r_[x, np.zeros(3)], mpc.plan, 20)
    np.testing.assert_allclose(Y[8], ref, atol=1e-4)  # y(t + Nc + 1)
    assert np.abs(Y[7] - ref).max() > 1e-3  # only that sample is pinned


# -------------------------------------------------------------------------- (4) failures


def _forbid_solver(mpc: AttitudeMpc, monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("the QP must not be solved with non-finite data")

    monkeypatch.setattr(mpc._qp, "solve", boom)


def _fake_result(mpc: AttitudeMpc, monkeypatch, status, name, x):
    monkeypatch.setattr(mpc._qp, "solve",
                        lambda *_: (int(status), name, 7, np.asarray(x, float),
                                    np.zeros(mpc._m)))


def test_nan_state_shifts_the_plan_then_holds(monkeypatch):
    mpc = make(Nc=4, Np=20)
    M0, stats = mpc.solve(np.zeros(6), R0)
    assert not stats.fallback
    plan = mpc.plan
    assert np.abs(plan[1:]).min() > 1e-6  # a plan worth shifting
    _forbid_solver(mpc, monkeypatch)
    bad = np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])
    du_max, u_max = mpc.du_max, mpc.u_max
    expected = M0.copy()
    for k in range(1, 7):
        M_B, stats = mpc.solve(bad, R0)
        if k < 4:  # shift: apply the plan's next move (clipped: it meets Eq. 28 to ~eps only)
            expected = np.clip(expected + np.clip(plan[k], -du_max, du_max), -u_max, u_max)
        # k >= 4: plan exhausted, hold
        np.testing.assert_allclose(M_B, expected, rtol=0, atol=1e-15)
        assert np.all(np.isfinite(M_B))
        assert stats.fallback and stats.status == mpc_mod.STATUS_NONFINITE_INPUT
        assert stats.iterations == 0
        assert mpc.fallbacks == k and mpc.consecutive_failures == k
    monkeypatch.undo()
    _, stats = mpc.solve(np.zeros(6), R0)  # recovery resets the streak, not the total
    assert not stats.fallback and mpc.consecutive_failures == 0 and mpc.fallbacks == 6


@pytest.mark.parametrize("bad_ref", [np.array([0.0, np.nan, 0.0]),
                                     np.full((50, 3), np.inf)])
def test_non_finite_reference_is_a_failure(monkeypatch, bad_ref):
    mpc = make()
    mpc.reset(U0)
    _forbid_solver(mpc, monkeypatch)
    M_B, stats = mpc.solve(X0, bad_ref)
    np.testing.assert_array_equal(M_B, U0)  # no plan yet: hold
    assert stats.fallback and mpc.fallbacks == 1 and mpc.consecutive_failures == 1


def test_infeasible_qp_falls_back_and_recovers():
    # Terminal equality y(t+Nc+1) = r with tiny input authority (article Eq. 28): a reference
    # 1e-4 rad away is reachable, one 1 rad away is not.
    mpc = make(terminal_constraint=True, limit=(2e-3,) * 3, du_max_Nm=(1e-3,) * 3)
    x = np.zeros(6)
    M0, stats = mpc.solve(x, np.full(3, 1e-4))
    assert stats.status == "solved"
    plan = mpc.plan
    M1, stats = mpc.solve(x, np.ones(3))
    assert stats.status == "primal infeasible" and stats.fallback
    assert mpc.fallbacks == 1 and mpc.consecutive_failures == 1
    np.testing.assert_allclose(M1, np.clip(M0 + np.clip(plan[1], -1e-3, 1e-3), -2e-3, 2e-3),
                               rtol=0, atol=1e-15)
    M2, stats = mpc.solve(x, np.ones(3))
    assert stats.fallback and mpc.consecutive_failures == 2
    np.testing.assert_allclose(M2, np.clip(M1 + np.clip(plan[2], -1e-3, 1e-3), -2e-3, 2e-3),
                               rtol=0, atol=1e-15)
    _, stats = mpc.solve(x, np.full(3, 1e-4))  # OSQP's infeasible iterate was discarded
    assert stats.status == "solved" and mpc.consecutive_failures == 0 and mpc.fallbacks == 2


def test_iteration_limit_holds_the_previous_input():
    mpc = make(max_iter=1)
    u_prev = np.array([0.1, -0.2, 0.05])
    mpc.reset(u_prev)
    M_B, stats = mpc.solve(np.zeros(6), np.ones(3))
    assert stats.status == "maximum iterations reached" and stats.fallback
    assert stats.iterations == 1
    np.testing.assert_array_equal(M_B, u_prev)
    assert mpc.fallbacks == 1 and mpc.consecutive_failures == 1


def test_non_finite_solution_is_rejected(monkeypatch):
    mpc = make()
    mpc.reset(U0)
    _fake_result(mpc, monkeypatch, osqp.SolverStatus.OSQP_SOLVED, "solved",
                 np.full(mpc._n, np.nan))
    M_B, stats = mpc.solve(X0, R0)
    np.testing.assert_array_equal(M_B, U0)
    assert stats.fallback and stats.status == mpc_mod.STATUS_NONFINITE_SOLUTION


@pytest.mark.parametrize("accept", [True, False])
def test_solved_inaccurate_policy(monkeypatch, accept):
    mpc = AttitudeMpc(MpcConfig(), INERTIA, LIMIT_NM, TS, accept_inaccurate=accept)
    mpc.reset(U0)
    plan = np.full(mpc._n, 0.01)
    _fake_result(mpc, monkeypatch, osqp.SolverStatus.OSQP_SOLVED_INACCURATE,
                 "solved inaccurate", plan)
    M_B, stats = mpc.solve(X0, R0)
    assert stats.fallback is not accept and stats.status == "solved inaccurate"
    np.testing.assert_allclose(M_B, U0 + 0.01 if accept else U0, rtol=0, atol=1e-15)


def test_interrupt_inside_osqp_raises(monkeypatch):
    mpc = make()
    _fake_result(mpc, monkeypatch, osqp.SolverStatus.OSQP_SIGINT, "interrupted",
                 np.zeros(mpc._n))
    with pytest.raises(KeyboardInterrupt):
        mpc.solve(X0, R0)


def test_failure_streak_marks_divergence():
    mpc = make(max_failures=3)
    bad = np.full(6, np.nan)
    for _ in range(3):
        assert not mpc.diverged
        M_B, _ = mpc.solve(bad, R0)
        assert np.all(np.isfinite(M_B))
    assert mpc.diverged
    mpc.reset()
    assert not mpc.diverged and mpc.fallbacks == 0


# ---------------------------------------------------------------------- (5) closed loop


@pytest.mark.parametrize("discretization", ["euler", "zoh"])
def test_attitude_step_settles_within_limits(discretization):
    """0.2 rad step on all three axes, nonlinear Euler-rate dynamics (article Eq. 18)."""
    mpc = make(discretization=discretization)  # paper weights, Np = 50, Nc = 10
    step = 0.2
    x, ref, Y, U = np.zeros(6), np.full(3, step), [], []
    for _ in range(200):
        M_B, stats = mpc.solve(x, ref)
        assert not stats.fallback
        x = rk4_period(x, M_B)
        Y.append(x[0::2])
        U.append(M_B)
    Y, U = np.array(Y), np.array(U)
    err = np.abs(Y - ref).max(axis=1)
    outside = np.nonzero(err > 0.02 * step)[0]  # 2 % band
    settling_s = (outside.max() + 1) * TS
    assert settling_s < 1.0
    assert Y.max() <= step * 1.05  # overshoot below 5 %
    assert np.abs(U).max() <= LIMIT_NM[0]
    assert np.abs(np.diff(np.vstack([np.zeros(3), U]), axis=0)).max() <= 0.1 * (1 + 1e-12)
    assert np.abs(x[1::2]).max() < 1e-2  # at rest at the end


def test_fast_path_matches_public_api():
    """The hot path that drives OSQP's compiled object directly gives the same iterates."""
    fast = AttitudeMpc(MpcConfig(), INERTIA, LIMIT_NM, TS, fast_path=True)
    slow = AttitudeMpc(MpcConfig(), INERTIA, LIMIT_NM, TS, fast_path=False)
    assert fast._qp.fast and not slow._qp.fast
    x = np.zeros(6)
    for k in range(60):
        ref = np.array([0.2, -0.1, 0.3]) if k < 30 else np.zeros(3)
        a, sa = fast.solve(x, ref)
        b, sb = slow.solve(x, ref)
        np.testing.assert_array_equal(a, b)
        assert (sa.status, sa.iterations) == (sb.status, sb.iterations)
        x = rk4_period(x, a)
    assert fast.relinearizations == slow.relinearizations > 0
