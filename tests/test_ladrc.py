"""Tests of the LADRC position loop (fwa_mj.control.ladrc): analytic oracles and invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fwa_mj.control.base import ControllerContext
from fwa_mj.control.ladrc_mpc.config import LadrcConfig
from fwa_mj.control.ladrc_mpc.ladrc import (
    LadrcPosition,
    Leso,
    TrackingDifferentiator,
    closed_loop_matrix,
    closed_loop_spectral_radius,
    default_td_r,
    fhan,
    force_exact,
    force_small_angle,
    ladrc_gains,
    virtual_from_force,
)
from fwa_mj.rotations import euler_to_rotmat

G = 9.8
TS = 0.01


def make_ctx(mass: float = 0.6, force: float = 15.0) -> ControllerContext:
    return ControllerContext(mass_kg=mass, gravity_mps2=G, inertia_kgm2=(0.015, 0.015, 0.030),
                             force_limit_N=(force, force, force),
                             moment_limit_Nm=(0.5, 0.5, 0.5), control_period_s=TS)


def plant_step(p: np.ndarray, v: np.ndarray, a: np.ndarray, ts: float):
    """Exact ZOH step of the double integrator p'' = a."""
    return p + ts * v + 0.5 * ts * ts * a, v + ts * a


# ----------------------------------------------------------------------------------- fhan / TD


def test_fhan_hand_values():
    # r = 10, h = 0.1: d = 1, d0 = 0.1
    assert fhan(0.05, 0.0, 10.0, 0.1) == pytest.approx(-5.0)  # linear zone: a = y / h = 0.5
    assert fhan(1.0, 0.0, 10.0, 0.1) == pytest.approx(-10.0)  # a = (9 - 1) / 2 = 4 > d
    assert fhan(-1.0, 0.0, 10.0, 0.1) == pytest.approx(10.0)
    # y = 0.5 > d0, a0 = sqrt(41), a = -2.5 + (sqrt(41) - 1) / 2 = 0.20156 <= d: -r a / d
    assert fhan(0.75, -2.5, 10.0, 0.1) == pytest.approx(-2.0156211872, abs=1e-9)
    rng = np.random.default_rng(1)
    for x1, x2 in rng.normal(0.0, 3.0, (200, 2)):
        f = fhan(x1, x2, 4.0, 0.02)
        assert abs(f) <= 4.0
        assert fhan(-x1, -x2, 4.0, 0.02) == pytest.approx(-f, abs=1e-12)


@pytest.mark.parametrize("r, h, D", [(10.0, 1e-3, 2.0), (7.6, 0.01, 5.0), (12.5, 0.01, -0.3)])
def test_fhan_reaches_rest_in_minimum_time_without_overshoot(r, h, D):
    """x1' = x2, x2' = fhan(x1, x2, r, h) from rest at D: at rest at 0 in ~2 sqrt(|D| / r)."""
    td = TrackingDifferentiator([r] * 3, [h] * 3, h)
    td.reset([D, 0.0, 0.0], [0.0, 0.0, 0.0])
    t_min = 2.0 * math.sqrt(abs(D) / r)
    x1, x2, v2_prev, t_arrive = [D], [], 0.0, None
    for k in range(1, int(3 * t_min / h)):
        v1, v2 = td.step(np.zeros(3))
        x1.append(v1[0])
        x2.append(v2[0])
        assert abs(v2[0] - v2_prev) / h <= r * (1 + 1e-9)  # never asks for more than r
        v2_prev = v2[0]
        if t_arrive is None and abs(v1[0]) < 1e-12 and abs(v2[0]) < 1e-12:
            t_arrive = k * h
    assert t_arrive is not None
    assert t_min - h <= t_arrive <= t_min + 2 * h
    # monotone approach: overshoot below the linear zone r h^2 of fhan (one step's worth)
    assert np.min(np.sign(D) * np.array(x1)) >= -r * h * h
    assert np.all(np.sign(D) * np.array(x2) <= r * h)  # towards 0, but for the final step
    assert abs(x1[-1]) < 1e-12 and abs(x2[-1]) < 1e-12  # and stays at rest


@pytest.mark.parametrize("r, V", [(12.5, 0.56), (7.6, 0.25), (50.0, 2.0)])
def test_td_lag_on_a_ramp(r, V):
    """On v_d = V t the TD settles at v2 = V, trailing by V^2 / (2 r) + h V / 2 (fhan's a = 0)."""
    td = TrackingDifferentiator([r] * 3, [TS] * 3, TS)
    td.reset(np.zeros(3), np.zeros(3))
    for k in range(1, 800):
        v1, v2 = td.step(np.full(3, V * k * TS))
    assert v2 == pytest.approx(V, abs=1e-9)
    assert V * k * TS - v1 == pytest.approx(V * V / (2 * r) + 0.5 * TS * V, abs=1e-9)


# -------------------------------------------------------------------------------------- LESO


@pytest.mark.parametrize("w0", [20.0, 60.0, 150.0])
def test_leso_euler_poles_from_characteristic_polynomial(w0):
    leso = Leso(w0, TS, discretization="euler")
    b1, b2, b3 = 3 * w0, 3 * w0**2, w0**3
    # det(lam I - I - ts (A - L C)) with mu = lam - 1: mu^3 + ts b1 mu^2 + ts^2 b2 mu + ts^3 b3
    mu_poly = np.array([1.0, TS * b1, TS**2 * b2, TS**3 * b3])
    lam_expected = np.sort_complex(np.roots(mu_poly) + 1.0)
    lam = np.sort_complex(leso.poles())
    assert np.allclose(lam, lam_expected, atol=1e-4)
    assert np.allclose(lam.real, 1.0 - w0 * TS, atol=1e-4)
    # the coefficients of Ad's characteristic polynomial, from traces and determinant
    lam_poly = np.polynomial.polynomial.polyfromroots(np.roots(mu_poly) + 1.0)[::-1].real
    Ad = leso.Ad
    c2 = -np.trace(Ad)
    c1 = 0.5 * (np.trace(Ad) ** 2 - np.trace(Ad @ Ad))
    c0 = -np.linalg.det(Ad)
    assert np.allclose([1.0, c2, c1, c0], lam_poly, atol=1e-9)


@pytest.mark.parametrize("w0", [20.0, 60.0, 150.0])
def test_leso_zoh_poles_are_exp_of_minus_w0_ts(w0):
    leso = Leso(w0, TS, discretization="zoh")
    e = math.exp(-w0 * TS)
    assert np.allclose(leso.poles(), e, atol=1e-4)
    Ad = leso.Ad  # (lam - e)^3 = lam^3 - 3 e lam^2 + 3 e^2 lam - e^3
    assert -np.trace(Ad) == pytest.approx(-3 * e, abs=1e-9)
    assert 0.5 * (np.trace(Ad) ** 2 - np.trace(Ad @ Ad)) == pytest.approx(3 * e * e, abs=1e-9)
    assert np.linalg.det(Ad) == pytest.approx(e**3, abs=1e-12)


@pytest.mark.parametrize("disc", ["euler", "zoh"])
def test_leso_converges_to_step_disturbance(disc):
    """Double integrator y'' = f + u, known u, f a step: z3 -> f, z1 -> y, z2 -> y'."""
    w0, d = 40.0, np.array([3.0, -1.5, 0.7])
    leso = Leso(w0, TS, discretization=disc)
    p, v = np.array([0.5, -0.2, 1.0]), np.array([0.1, 0.0, -0.3])
    leso.reset(p, v)
    u_prev = np.zeros(3)
    for k in range(300):  # 3 s, the step at 0.5 s
        t = k * TS
        z = leso.update(p, u_prev) if k else leso.z
        u = np.array([0.3, -0.2, 0.1]) * math.sin(1.5 * t)  # known, slowly varying input
        f = d if t >= 0.5 else np.zeros(3)
        p, v = plant_step(p, v, u + f, TS)
        u_prev = u
    z = leso.update(p, u_prev)
    assert np.allclose(z[:, 2], d, atol=0.01 * np.abs(d).max())
    if disc == "zoh":  # consistent with the sampled plant: z estimates x(t_k)
        assert np.allclose(z[:, 0], p, atol=1e-4)
        assert np.allclose(z[:, 1], v, atol=1e-2)
    else:  # Euler with y_k in the correction: z1 is the one-step prediction y + ts y'
        assert np.allclose(z[:, 0], p + TS * v, atol=1e-3)
        assert np.allclose(z[:, 1], v, atol=0.05)


def test_zoh_leso_error_is_autonomous_and_the_held_y_form_is_biased():
    """'zoh': e_k = Ad e_{k-1} exactly on the sampled double integrator with constant f.

    The ZOH of the continuous observer itself ('zoh_observer') is not: its z3 is biased in
    proportion to the velocity, which is why the controller is not offered it.
    """
    w0, f = 40.0, np.array([3.0, -1.0, 0.5])
    leso = Leso(w0, TS, discretization="zoh")
    rng = np.random.default_rng(3)
    p, v = np.array([0.2, -0.1, 0.4]), np.array([1.0, 0.5, -0.2])
    leso.reset(p + 0.05, v - 0.3, f + 1.0)  # a wrong initial estimate
    e = np.column_stack([p, v, f]) - leso.z
    u = rng.normal(0.0, 2.0, 3)
    for _ in range(100):
        p, v = plant_step(p, v, u + f, TS)
        leso.update(p, u)
        e = e @ leso.Ad.T
        assert np.allclose(np.column_stack([p, v, f]) - leso.z, e, atol=1e-9)
        u = rng.normal(0.0, 2.0, 3)
    assert np.abs(e).max() < 1e-6

    biased = Leso(w0, TS, discretization="zoh_observer")
    p, v = np.zeros(3), np.zeros(3)
    biased.reset(p, v)
    for _ in range(300):  # constant f from rest: the velocity grows to 9 m/s on x
        p, v = plant_step(p, v, f, TS)
        z = biased.update(p, np.zeros(3))
    assert np.allclose(biased.poles(), math.exp(-w0 * TS), atol=1e-4)  # same poles ...
    assert abs(z[0, 2] - f[0]) > 0.3 * abs(v[0])  # ... but z3 off by ~0.5 s^-1 times y'


@pytest.mark.parametrize("disc", ["euler", "zoh"])
def test_leso_ramp_disturbance_steady_error(disc):
    """f = s t: steady error truth - z = s (1/w0^3, 3/w0^2, 3/w0) in continuous time.

    Both discretisations are first order in ts, so the ts -> 0 limit is taken by Richardson
    extrapolation from ts and ts / 2.
    """
    w0, s, t_end = 20.0, np.array([2.0, -1.0, 0.5]), 2.0
    expected = np.outer(s, [1 / w0**3, 3 / w0**2, 3 / w0])

    def steady_error(ts: float) -> np.ndarray:
        leso = Leso(w0, ts, discretization=disc)
        leso.reset(np.zeros(3), np.zeros(3))
        u = np.zeros(3)
        n = round(t_end / ts)
        for k in range(1, n + 1):
            z = leso.update(s * (k * ts) ** 3 / 6, u)  # y = s t^3 / 6 exactly (u = 0)
        t = n * ts
        truth = np.stack([s * t**3 / 6, s * t**2 / 2, s * t], axis=1)
        return truth - z

    e1, e2 = steady_error(2e-4), steady_error(1e-4)
    limit = 2 * e2 - e1
    assert np.allclose(limit, expected, rtol=1e-2)
    # the disturbance and rate estimates are already close without the extrapolation
    assert np.allclose(e2[:, 1:], expected[:, 1:], rtol=5e-2)


# ----------------------------------------------------------------------- closed-loop analysis


def test_closed_loop_radius_reproduces_spec_figures():
    rho60 = closed_loop_spectral_radius(60.0, 15.0, 1.0, TS, "euler")
    assert rho60 == pytest.approx(0.90, abs=0.01)
    assert closed_loop_spectral_radius(68.0, 15.0, 1.0, TS, "euler") < 1.0
    assert closed_loop_spectral_radius(70.0, 15.0, 1.0, TS, "euler") > 1.0
    lo, hi = 60.0, 80.0  # the edge, by bisection
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if closed_loop_spectral_radius(mid, 15.0, 1.0, TS) < 1 else (lo, mid)
    assert lo == pytest.approx(69.0, abs=0.5)
    # w0 ts < 2 (the observer alone) is not enough: at w0 = 100 its poles sit at 0
    assert closed_loop_spectral_radius(100.0, 15.0, 1.0, TS, "euler") > 1.0
    # the exact discretisation has far more margin at the article's w0
    assert closed_loop_spectral_radius(60.0, 15.0, 1.0, TS, "zoh") < rho60
    assert closed_loop_spectral_radius(100.0, 15.0, 1.0, TS, "zoh") < 1.0


def test_closed_loop_radius_sees_the_td_filter_factor():
    # the TD, linearised at rest, has the double pole 1 - ts / h: unstable for h < ts / 2
    assert closed_loop_spectral_radius(30.0, 7.5, 1.0, TS, td_h=0.4 * TS) > 1.0
    assert closed_loop_spectral_radius(30.0, 7.5, 1.0, TS, td_h=2 * TS) == pytest.approx(
        max(0.5, closed_loop_spectral_radius(30.0, 7.5, 1.0, TS)))


@pytest.mark.parametrize("w0, disc", [(60.0, "euler"), (72.0, "euler"), (60.0, "zoh")])
def test_controller_decays_at_the_predicted_radius(w0, disc):
    """LadrcPosition on an exact double integrator follows the analysis' timing convention."""
    ctrl = LadrcPosition(LadrcConfig(w0_radps=w0, discretization=disc), make_ctx())
    rho = closed_loop_spectral_radius(w0, 0.25 * w0, 1.0, TS, disc)
    assert ctrl.spectral_radius == pytest.approx(rho)
    p, v, u = np.array([0.01, -0.02, 0.015]), np.zeros(3), np.zeros(3)
    ctrl.reset(p, v)
    peaks = []
    for _ in range(1000):
        u = ctrl.update(p, np.zeros(3), u)
        p, v = plant_step(p, v, u, TS)
        peaks.append(np.abs(p).max())
    a, b = max(peaks[600:650]), max(peaks[950:1000])  # envelope of the dominant mode
    assert (b / a) ** (1 / 350) == pytest.approx(rho, rel=2e-3)


def test_zoh_closed_loop_obeys_the_separation_principle():
    """With the consistent ZOH observer the spectrum is the sampled PD loop's plus the
    observer's exp(-w0 ts) (and the deadbeat TD's zeros)."""
    for w0, wc in [(60.0, 15.0), (200.0, 15.0), (40.0, 10.0)]:
        M = closed_loop_matrix(w0, wc, 1.0, TS, "zoh")
        Ap = np.array([[1.0, TS], [0.0, 1.0]])
        Bp = np.array([[0.5 * TS * TS], [TS]])
        pd = np.linalg.eigvals(Ap - Bp @ np.array([[wc * wc, 2 * wc]]))
        expected = np.concatenate([pd, [math.exp(-w0 * TS)] * 3, [0.0, 0.0]])
        got = np.linalg.eigvals(M)
        # match as sets (the triple observer pole is only known to ~1e-5)
        for lam in expected:
            assert np.min(np.abs(got - lam)) < 1e-4
        assert max(abs(got)) == pytest.approx(max(abs(expected)), abs=1e-4)


# ------------------------------------------------------------------------------ force mappings


def test_force_exact_and_virtual_from_force_are_inverse():
    rng = np.random.default_rng(2)
    for _ in range(20):
        euler = rng.uniform(-1.2, 1.2, 3)
        R = euler_to_rotmat(*euler)
        U = rng.normal(0.0, 4.0, 3)
        F = force_exact(U, R, 0.6, G)
        assert np.allclose(virtual_from_force(F, R, 0.6, G), U, atol=1e-12)
        # and Eq. 12's translational dynamics reproduce U: p'' = R F / m - g e_z
        assert np.allclose(R @ F / 0.6 - [0, 0, G], U, atol=1e-12)
    assert np.allclose(force_exact(np.zeros(3), np.eye(3), 0.6, G), [0, 0, 0.6 * G])


@pytest.mark.parametrize("heading_frame, psi_scale", [(True, None), (False, 0.3)])
def test_small_angle_mapping_agrees_to_second_order(heading_frame, psi_scale):
    """Tilts of order eps, horizontal demand of order g eps: the error is O(eps^2)."""
    m = 0.6
    errors = []
    for eps in (0.02, 0.01, 0.005):
        psi = 2.0 if psi_scale is None else psi_scale * eps  # literal Eq. 14 needs small yaw
        euler = np.array([0.7 * eps, -0.5 * eps, psi])
        U = np.array([0.8 * G * eps, -0.6 * G * eps, 0.5])
        F_exact = force_exact(U, euler_to_rotmat(*euler), m, G)
        F_small = force_small_angle(U, euler, m, G, heading_frame=heading_frame)
        errors.append(np.abs(F_small - F_exact).max())
        assert errors[-1] < 0.2 * m * G * eps  # already far below the first-order terms
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.1)


def test_small_angle_mapping_level_attitude_and_yaw():
    m = 0.6
    U = np.array([2.0, -3.0, 1.0])
    # level, no yaw: both forms equal the exact mapping even for a large horizontal demand
    assert np.allclose(force_small_angle(U, np.zeros(3), m, G), force_exact(U, np.eye(3), m, G))
    assert np.allclose(force_small_angle(U, np.zeros(3), m, G, heading_frame=False),
                       force_exact(U, np.eye(3), m, G))
    # level at 60 deg of yaw: the heading-frame form is exact, the literal Eq. 14 is not
    euler = np.array([0.0, 0.0, math.radians(60.0)])
    F = force_exact(U, euler_to_rotmat(*euler), m, G)
    assert np.allclose(force_small_angle(U, euler, m, G), F)
    assert np.abs(force_small_angle(U, euler, m, G, heading_frame=False) - F).max() > 1.0
    # signs in FLU: a nose-down (positive) pitch tilts thrust forward, so hover needs F_x < 0
    F_pitch = force_small_angle(np.zeros(3), np.array([0.0, 0.05, 0.0]), m, G)
    assert F_pitch[0] < 0 and F_pitch[0] == pytest.approx(-m * G * math.tan(0.05) / math.cos(0.05))
    F_roll = force_small_angle(np.zeros(3), np.array([0.05, 0.0, 0.0]), m, G)
    assert F_roll[1] > 0 and F_roll[1] == pytest.approx(m * G * math.tan(0.05) / math.cos(0.05))


# ------------------------------------------------------------------------- the position loop


def test_gains_and_default_td_r():
    assert ladrc_gains(60.0, 0.25) == pytest.approx((225.0, 30.0))
    r = default_td_r(make_ctx())
    assert r == pytest.approx([12.5, 12.5, 0.5 * (25.0 - G)])
    # limits below the weight: no climb authority, vertical r falls back to the horizontal rule
    assert default_td_r(make_ctx(force=5.0))[2] == pytest.approx(0.5 * 5.0 / 0.6)
    ctrl = LadrcPosition(LadrcConfig(), make_ctx())
    assert ctrl.r == pytest.approx(r) and ctrl.h == pytest.approx([TS] * 3)
    ctrl = LadrcPosition(LadrcConfig(td_r_mps2=3.0, td_h_s=0.02), make_ctx())
    assert ctrl.r == pytest.approx([3.0] * 3) and ctrl.h == pytest.approx([0.02] * 3)


def test_first_update_keeps_reset_state_and_hover_is_quiet():
    ctrl = LadrcPosition(LadrcConfig(), make_ctx())
    p, v = np.array([1.0, 2.0, 3.0]), np.zeros(3)
    ctrl.reset(p, v)
    # at t = 0 the actuators delivered nothing: virtual_from_force(0) = -g e_z, to be ignored
    U = ctrl.update(p, p, virtual_from_force(np.zeros(3), np.eye(3), 0.6, G))
    assert np.allclose(ctrl.z, np.column_stack([p, v, np.zeros(3)]))
    assert np.allclose(U, 0.0)
    for _ in range(50):
        U = ctrl.update(p, p, U)
        p, v = plant_step(p, v, U, TS)
    assert np.allclose(p, [1.0, 2.0, 3.0], atol=1e-12) and np.allclose(U, 0.0, atol=1e-12)
    assert ctrl.z.shape == (3, 3) and ctrl.v1.shape == (3,) and ctrl.v2.shape == (3,)


def test_controller_rejects_constant_disturbance_on_all_axes():
    ctrl = LadrcPosition(LadrcConfig(), make_ctx())
    f = np.array([1.0, -0.5, -2.0])  # m/s^2, e.g. a wind load and a heavier-than-nominal body
    p, v, U = np.zeros(3), np.zeros(3), np.zeros(3)
    ref = np.array([0.3, -0.2, 0.5])
    ctrl.reset(p, v)
    for _ in range(400):
        U = ctrl.update(p, ref, U)
        p, v = plant_step(p, v, U + f, TS)
    assert np.allclose(p, ref, atol=1e-4)
    assert np.allclose(ctrl.z[:, 2], f, atol=1e-3)
    assert np.allclose(U, -f, atol=1e-3)


def fly_saturated(feed: str, r: float, u_max: float, step: float = 5.0, t_end: float = 10.0):
    """1-D step on x with |U| <= u_max; the LESO gets the applied or the raw command."""
    ctrl = LadrcPosition(LadrcConfig(td_r_mps2=r), make_ctx(mass=1.0))
    p, v = np.zeros(3), np.zeros(3)
    ctrl.reset(p, v)
    ref = np.array([step, 0.0, 0.0])
    U_cmd, U_app = np.zeros(3), np.zeros(3)
    x, z3, saturated = [], [], 0
    for _ in range(round(t_end / TS)):
        U_cmd = ctrl.update(p, ref, U_app if feed == "applied" else U_cmd)
        U_app = np.clip(U_cmd, -u_max, u_max)
        saturated += abs(U_cmd[0]) > u_max
        p, v = plant_step(p, v, U_app, TS)
        x.append(p[0])
        z3.append(ctrl.z[0, 2])
    return np.array(x), np.array(z3), saturated


@pytest.mark.parametrize("r", [50.0, 5.0])
def test_saturation_applied_control_settles_raw_command_winds_up(r):
    """docs/design.md §4, §11: the LESO must see the saturated control, or z3 absorbs the
    shortfall."""
    u_max, step = 5.0, 5.0
    x, z3, n_sat = fly_saturated("applied", r, u_max, step)
    assert n_sat > 100  # the limit really binds
    assert x.max() < 1.7 * step  # bounded overshoot (the TD asks for up to r)
    assert np.abs(x[-200:] - step).max() < 1e-3  # settled for the last 2 s
    assert np.abs(z3).max() < 5.0  # no true disturbance: z3 only sees discretisation mismatch

    x_raw, z3_raw, _ = fly_saturated("raw", r, u_max, step)
    grossly_off = x_raw.max() > 2.0 * step or np.abs(x_raw[-200:] - step).max() > step
    assert grossly_off
    assert np.abs(z3_raw).max() > 100 * np.abs(z3).max()  # the wound-up disturbance estimate


def test_leso_runs_open_loop_through_a_missing_reading():
    # A NaN reading (sensor dropout) must not poison the estimate: that channel predicts on the
    # model for the period, the others update as usual, and the estimate stays finite.
    leso = Leso(60.0, TS)
    leso.reset(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    z0 = leso.z.copy()
    z = leso.update(np.array([np.nan, 0.0, 0.0]), np.array([2.0, 0.0, 0.0]))
    assert np.isfinite(z).all()
    assert z[0, 0] == pytest.approx(z0[0, 0] + TS * 1.0 + 0.5 * TS * TS * 2.0)
    assert z[0, 1] == pytest.approx(1.0 + TS * 2.0)
    ref = Leso(60.0, TS)
    ref.reset(np.zeros(3), np.array([1.0, 0.0, 0.0]))
    assert np.allclose(z[1:], ref.update(np.zeros(3), np.array([2.0, 0.0, 0.0]))[1:])
