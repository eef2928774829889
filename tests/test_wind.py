"""Wind on both plants (docs/design.md §13): Dryden turbulence against its formulas, the reduced
plant's drag against the MuJoCo model it was derived from, the ``wind:`` section's checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import make_scenario
from scipy.signal import welch

from fwa_mj.config import Scenario
from fwa_mj.plants.reduced.drag import (
    DERIVATION_RUNS,
    DRAG,
    DragModel,
    body_frame_increment,
    body_wrench,
    derivation,
    drag_terms,
    drag_wrench_B,
    fit_drag,
    flying_wrench,
)
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat
from fwa_mj.scenario import ConfigError
from fwa_mj.sim import simulate
from fwa_mj.wind import KT, DrydenTurbulence, analytic_psd, dryden_low_altitude


def test_dryden_psd_and_sigma_match_the_formulas() -> None:
    """A long seeded realisation (moderate, h = 3 m, V = 5 m/s, 50 Hz, 80000 s): Welch PSD in
    five log bands over the decade around each break V / L within +-10 % of the analytic PSD,
    sigma within +-5 %, for u, v and w."""
    h, V, dt = 3.0, 5.0, 0.02
    w20 = 30 * KT
    L, sig = dryden_low_altitude(h, w20)
    tb = DrydenTurbulence(w20_mps=w20, dt_s=dt, rng=np.random.default_rng(0),
                          stationary_start=False)
    y = tb.realisation(4_000_000, h, V)[10_000:]  # drop the start from rest
    np.testing.assert_allclose(np.std(y, axis=0), sig, rtol=0.05)
    for axis in range(3):
        f, P = welch(y[:, axis], fs=1.0 / dt, nperseg=2 ** 13)
        omega, Pw = 2 * np.pi * f, P / (2 * np.pi)  # one-sided, per rad/s
        brk = V / L[axis]
        edges = brk * np.logspace(-0.5, 0.5, 6)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            sel = (omega >= a) & (omega < b)
            ratio = Pw[sel].mean() / analytic_psd(axis, L[axis], sig[axis], V, omega[sel]).mean()
            assert ratio == pytest.approx(1.0, abs=0.10), (axis, a, b)


def test_dryden_formulas_at_known_points() -> None:
    # h = 1000 ft: d = 1, so L_u = L_v = L_w = h and sigma_u = sigma_v = sigma_w = 0.1 W20
    L, sig = dryden_low_altitude(1000 * 0.3048, 10.0)
    np.testing.assert_allclose(L, 1000 * 0.3048, rtol=1e-12)
    np.testing.assert_allclose(sig, 1.0, rtol=1e-12)


def test_dryden_step_is_the_realisation() -> None:
    """The per-period path the plants use equals the vectorised one the PSD test checks."""
    a = DrydenTurbulence(w20_mps=10.0, dt_s=0.01, rng=np.random.default_rng(4),
                         stationary_start=False)
    b = DrydenTurbulence(w20_mps=10.0, dt_s=0.01, rng=np.random.default_rng(4),
                         stationary_start=False)
    np.testing.assert_allclose(np.array([a.step(5.0, 2.0) for _ in range(200)]),
                               b.realisation(200, 5.0, 2.0), rtol=0, atol=1e-12)


def test_dryden_floors_apply() -> None:
    a = DrydenTurbulence(w20_mps=10.0, dt_s=0.01, rng=np.random.default_rng(1),
                         stationary_start=False)
    b = DrydenTurbulence(w20_mps=10.0, dt_s=0.01, rng=np.random.default_rng(1),
                         stationary_start=False)
    np.testing.assert_array_equal([a.step(0.2, 0.0) for _ in range(20)],
                                  [b.step(3.0, 1.0) for _ in range(20)])


@pytest.mark.slow
def test_shipped_drag_is_what_the_model_gives() -> None:
    """The block in drag.py is what tools/derive_drag.py derives from today's MuJoCo model
    (rerun `python tools/derive_drag.py --write` after changing the wing model); and flying,
    the still-air body-frame wrench does not depend on the held pitch (measured: 0.5 mN, 0.4
    mN m apart between -10 and +5 deg), so one W(0) serves every attitude."""
    d = derivation(Scenario())
    for a, b in zip(d.model.arrays(), DRAG.arrays(), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-5)
    assert np.ptp(d.still_B, axis=0).max() < 2e-3


def test_the_tool_rewrites_exactly_the_shipped_block() -> None:
    """tools/derive_drag.py --write finds the one marked block in drag.py, and the block holds
    what the tool writes for the shipped model (4 significant digits)."""
    from pathlib import Path

    from toolmod import load_tool

    from fwa_mj.plants.reduced import drag as drag_module

    tool = load_tool("derive_drag")
    text = Path(drag_module.__file__).read_text()
    blocks = tool._BLOCK.findall(text)
    assert len(blocks) == 1 and tool.render(DRAG) in blocks[0]
    assert tool.rounded(DRAG) == DRAG  # the shipped numbers are what the tool's rounding keeps


def test_drag_wrench_is_its_definition() -> None:
    """drag_wrench_B against the model's own terms (docs/design.md §13): along an axis the odd
    part of the +-V pair is D V + E V^3 and the even part C V^2; a wind in the x-z plane adds
    K u_x u_z to the sum of its two axial winds' wrenches."""
    D, C, E, K = DRAG.arrays()
    for V in (1.0, 3.0):
        for axis in range(3):
            e = np.zeros(3)
            e[axis] = V
            wp = np.concatenate(drag_wrench_B(np.eye(3), np.zeros(3), e))
            wm = np.concatenate(drag_wrench_B(np.eye(3), np.zeros(3), -e))
            np.testing.assert_allclose((wp - wm) / 2, D[:, axis] * V + E[:, axis] * V ** 3,
                                       atol=1e-12)
            np.testing.assert_allclose((wp + wm) / 2, C[:, axis] * V * V, atol=1e-12)
    ux, uz = -2.0, 0.5
    both = np.concatenate(drag_wrench_B(np.eye(3), np.zeros(3), np.array([ux, 0.0, uz])))
    x = np.concatenate(drag_wrench_B(np.eye(3), np.zeros(3), np.array([ux, 0.0, 0.0])))
    z = np.concatenate(drag_wrench_B(np.eye(3), np.zeros(3), np.array([0.0, 0.0, uz])))
    np.testing.assert_allclose(both - x - z, K * ux * uz, atol=1e-12)
    # the aircraft moving at v in still air feels what still air moving at -v gives
    R = quat_to_rotmat(euler_to_quat(0.1, -0.2, 0.7))
    a = drag_wrench_B(R, np.array([1.0, -2.0, 0.5]), np.zeros(3))
    b = drag_wrench_B(R, np.zeros(3), np.array([-1.0, 2.0, -0.5]))
    np.testing.assert_allclose(np.concatenate(a), np.concatenate(b), atol=1e-12)


def test_fit_recovers_a_known_model_and_refuses_too_few_winds() -> None:
    """fit_drag on increments a known model generates at the derivation's runs (each wind in
    the body axes of its pitch reference, tilted a little more, as the flying runs' relative
    air is) returns that model; six winds cannot fix ten terms per row."""
    rng = np.random.default_rng(3)
    truth = DragModel(linear=tuple(map(tuple, rng.normal(size=(6, 3)))),
                      quadratic=tuple(map(tuple, rng.normal(size=(6, 3)))),
                      cubic=tuple(map(tuple, rng.normal(size=(6, 3)))),
                      cross_xz=tuple(rng.normal(size=6)))
    tilt = quat_to_rotmat(euler_to_quat(0.02, 0.03, 0.0))
    U = np.array([(quat_to_rotmat(euler_to_quat(*np.radians(a))) @ tilt).T @ np.array(w)
                  for w, a in DERIVATION_RUNS])
    dW = np.array([np.concatenate(drag_wrench_B(np.eye(3), np.zeros(3), u, truth)) for u in U])
    for a, b in zip(fit_drag(U, dW).arrays(), truth.arrays(), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-9)
    with pytest.raises(ValueError, match="do not determine"):
        fit_drag(U[:6], dW[:6])


@pytest.mark.slow
@pytest.mark.parametrize("pitch_deg", [
    pytest.param(-5.0, id="nose-up-5"),
    pytest.param(10.0, id="nose-down-10", marks=pytest.mark.xfail(
        strict=True, reason="docs/design.md §13, 'The derivation grid': 10 deg nose-down lies "
        "beyond the derivation's +5 deg reference; there the y-z diagonal's pitching moment is "
        "off by 0.065 N m (model 0.102, flown 0.038; the updrafts' by 0.064), the forces along "
        "the wind within 2.8 % (measured)"))])
def test_fit_reproduces_the_flying_map_off_its_runs(pitch_deg: float) -> None:
    """Oracle: the flying MuJoCo hover's beat-mean wrench increment at winds (between its
    airspeeds, beyond them, diagonals it has no term for) and pitch references the fit never
    saw, against the model at the run's own relative air, in the run's mean body axes
    (measured at 5 deg nose-up, between the derivation's references: along the wind within
    2.3 %, moments within 0.021 N m)."""
    sc = Scenario()
    D, C, E, K = DRAG.arrays()
    att = (0.0, pitch_deg, 0.0)
    still = body_wrench(flying_wrench(sc, np.zeros(3), att))
    for w in ([-2.0, 0.0, 0.0], [0.0, 2.5, 0.0], [0.0, 0.0, -2.0], [-1.06, 0.0, -1.06],
              [0.0, 1.41, 1.41]):
        wind = np.array(w)
        run = flying_wrench(sc, wind, att)
        u, dW = body_frame_increment(still, run, wind)
        model = np.hstack([D, C, E, K[:, None]]) @ drag_terms(u)
        e = run[1].T @ (wind / np.linalg.norm(wind))
        assert model[0:3] @ e == pytest.approx(dW[0:3] @ e, rel=0.05), w
        np.testing.assert_allclose(model[3:6], dW[3:6], atol=0.05, err_msg=str(w))


HOVER = {"name": "wind", "duration_s": 8.0, "evaluation_start_s": 4.0,
         "initial": {"position_m": [0.0, 0.0, 1.0]},
         "reference": {"kind": "step", "start_m": [0, 0, 1], "target_m": [0, 0, 1]}}


def _steady_force(plant: str, wind: list[float], controller: str = "pid",
                  attitude_deg: list[float] | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """What the aircraft's propulsion holds against the wind over the last 4 s of a hover,
    minus the same in still air: (world-frame force (3,) N, the windy hover's mean Euler
    angles (3,) deg); attitude_deg: a constant (roll, pitch, yaw) reference for the
    controller, else the scenario's (level).

    Propulsion: on the reduced plant its actuators; on the MuJoCo plant its motors plus the
    wings' still-air beat-mean force, which in still air is fixed in the body (it does not
    depend on the attitude) and which the reduced plant's actuators carry (docs/design.md
    §13, "The same steady response"). Without it the MuJoCo figure also holds the turning of
    that 1.9 N force with the attitude the wind sets, which is no wind force.
    The world frame, because there the beat-mean momentum balance holds exactly (actuators +
    aerodynamics + weight = 0, on both plants); the body-frame mean also carries m g sin(roll)
    of whatever roll the attitude loop settles at, and on the MuJoCo plant the correlation of
    the wingbeat's attitude oscillation with its force oscillation."""
    out, wings_B = [], np.zeros(3)
    for w in (np.zeros(3), np.asarray(wind)):
        over: dict[str, object] = {"plant.kind": plant, "controller.kind": controller,
                                   "wind.terms": [{"kind": "constant", "value": list(w)}]}
        if attitude_deg is not None:
            over["controller.attitude_reference.constant_deg"] = list(attitude_deg)
        res = simulate(make_scenario(HOVER, over))
        assert res.status.value == "completed"
        sel = res.t >= 4.0
        R = np.array([quat_to_rotmat(q) for q in res.q_WB[sel]])
        q = res.q_WB[sel].mean(axis=0)
        R_mean = quat_to_rotmat(q / np.linalg.norm(q))
        if "aero_wrench_W" in res.extra and not w.any():
            wings_B = R_mean.T @ sum(res.extra["aero_wrench_W"].values())[sel, 0:3].mean(axis=0)
        out.append((np.einsum("nij,nj->ni", R, res.F_applied[sel]).mean(axis=0)
                    + R_mean @ wings_B, np.degrees(res.euler[sel].mean(axis=0))))
    return out[1][0] - out[0][0], out[1][1]


def _push_alike(wind: list[float], controller: str) -> None:
    """The along-wind force both plants' propulsion holds against a steady wind, flown by
    controller on each, agrees within 10 %, and pushes against the wind."""
    axis = int(np.argmax(np.abs(wind)))
    (r, _), (m, _) = (_steady_force("reduced", wind, controller),
                      _steady_force("mujoco", wind, controller))
    assert r[axis] == pytest.approx(m[axis], rel=0.10)
    assert np.sign(m[axis]) == -np.sign(wind[axis])


_PID_BEHIND = ("docs/design.md §13, 'The same steady response': flown by the PID the MuJoCo "
               "hover does not settle at its level reference in a wind from behind: its pitch "
               "motor sits at the 0.5 N m limit on 84-88 % of the ticks (the wingbeat's "
               "ripple), the integrator integrates only on the others, and the mean pitch "
               "settles {pitch} deg nose-down (on the unsaturated ticks {unsat} deg) where the "
               "reduced hover is level; from behind the force along the wind falls 0.08 N per "
               "degree nose-down (the derivation's runs), so reduced {r} N against MuJoCo {m} N "
               "({d} more); at the MuJoCo hover's attitude the reduced plant holds {match} N "
               "(test_at_one_attitude_both_plants_push_alike, measured)")


@pytest.mark.slow
@pytest.mark.parametrize("wind", [
    pytest.param([-3.0, 0.0, 0.0], id="headwind"),
    pytest.param([0.0, 3.0, 0.0], id="side"),
    pytest.param([3.0, 0.0, 0.0], id="behind", marks=pytest.mark.xfail(
        strict=True, reason=_PID_BEHIND.format(pitch="3.7", unsat="0.8", r="-1.31",
                                               m="-1.03", d="28 %", match="-1.07"))),
    pytest.param([2.0, 0.0, 0.0], id="behind-2", marks=pytest.mark.xfail(
        strict=True, reason=_PID_BEHIND.format(pitch="2.8", unsat="0.4", r="-0.73",
                                               m="-0.61", d="20 %", match="-0.62"))),
    pytest.param([0.0, 0.0, 1.0], id="up-1"),
    pytest.param([0.0, 0.0, 3.0], id="up"),
    pytest.param([0.0, 0.0, -3.0], id="down")])
def test_steady_wind_both_plants_push_alike(wind: list[float]) -> None:
    """A steady wind, both plants flown by the cascaded PID (its integral action holds both
    hovers near one attitude): the along-wind force their propulsion holds against it agrees
    within 10 % (measured, reduced / MuJoCo, N: headwind 1.05 / 1.02, side -0.96 / -0.96,
    up 1 m/s -1.82 / -1.78, up -6.18 / -6.46, down 5.45 / 5.46). docs/design.md §13."""
    _push_alike(wind, "pid")


@pytest.mark.slow
@pytest.mark.parametrize("wind", [[3.0, 0.0, 0.0], [2.0, 0.0, 0.0], [-3.0, 0.0, 0.0]],
                         ids=["behind", "behind-2", "headwind"])
def test_at_one_attitude_both_plants_push_alike(wind: list[float]) -> None:
    """The same wind met at the same attitude: the MuJoCo hover flown by the PID with a level
    reference, the reduced one with the constant reference of the MuJoCo hover's measured mean
    roll and pitch; the along-wind forces agree within 10 % (measured, reduced / MuJoCo, N:
    from behind -1.07 / -1.03 at 3.7 deg, 2 m/s -0.62 / -0.61 at 2.8 deg, headwind 1.06 /
    1.02 at -0.1 deg). docs/design.md §13."""
    axis = int(np.argmax(np.abs(wind)))
    m, euler = _steady_force("mujoco", wind)
    r, r_euler = _steady_force("reduced", wind, attitude_deg=[euler[0], euler[1], 0.0])
    np.testing.assert_allclose(r_euler[:2], euler[:2], atol=0.1)  # one attitude
    assert r[axis] == pytest.approx(m[axis], rel=0.10)


_LADRC = ("docs/design.md §13, 'The same steady response': the article's LADRC-MPC, whose "
          "attitude law has no integral action, settles the two plants at different pitches "
          "(the MuJoCo one carries the wings' still-air nose-down moment, the reduced one does "
          "not): {why} (measured)")


@pytest.mark.slow
@pytest.mark.parametrize("wind", [
    pytest.param([-3.0, 0.0, 0.0], id="headwind", marks=pytest.mark.xfail(
        strict=True, reason=_LADRC.format(why="in the 3 m/s headwind the reduced hover at "
                                          "-5.4 deg, the MuJoCo one at +1.0 deg; 1.37 N "
                                          "against 0.97 N, 42 % more"))),
    pytest.param([0.0, 3.0, 0.0], id="side"),
    pytest.param([3.0, 0.0, 0.0], id="behind", marks=pytest.mark.xfail(
        strict=True, reason="docs/design.md §13, 'Wind from behind': the MuJoCo aircraft "
        "flown by the LADRC-MPC tumbles in a 3 m/s wind from behind. Not the motors' "
        "authority: held level it needs 0.30 N m nose-up of the 0.5, and with a -12 deg "
        "pitch reference it holds; the attitude law has no integral action, so the wings' "
        "nose-down moment tips it until the reversed flow's instability (+0.53 N m/rad) and "
        "the 5.5 Hz ripple rail the motor (measured)")),
    pytest.param([2.0, 0.0, 0.0], id="behind-2", marks=pytest.mark.xfail(
        strict=True, reason=_LADRC.format(why="in 2 m/s from behind the reduced hover at "
                                          "+0.7 deg, the MuJoCo one at +15.3 deg; -0.70 N "
                                          "against -0.36 N, 95 % more"))),
    pytest.param([0.0, 0.0, 1.0], id="up-1")])
def test_steady_wind_the_article_controller_on_both_plants(wind: list[float]) -> None:
    """The same comparison flown by the article's LADRC-MPC (measured, reduced / MuJoCo, N:
    side -0.99 / -0.93, up 1 m/s -1.86 / -1.92); its misses are a property of that
    controller's settling attitudes on the two plants, not of the drag (docs/design.md §13)."""
    _push_alike(wind, "ladrc_mpc")


@pytest.mark.slow
def test_wind_from_behind_tips_the_hover_through_its_attitude_law() -> None:
    """Why the 3 m/s wind from behind tumbles the MuJoCo hover (docs/design.md §13): held at
    a pitch, the aircraft's beat-mean pitching moment is fixed in the body in still air and in
    that wind grows as the nose goes down (statically unstable); flown with a pitch reference
    of -12 deg, which stands in for the integral action the attitude law lacks, the same hover
    holds, its mean pitch motor moment inside the 0.5 N m limit."""
    from fwa_mj.plants.base import PlantState
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    plant = MujocoPlant(Scenario())
    steps = int(round(1.0 / (Scenario().aircraft.flap_frequency_hz * plant.timestep_s)))  # a beat

    def held_My(pitch_deg: float, wind_W: list[float]) -> float:
        q = euler_to_quat(0.0, math.radians(pitch_deg), 0.0)
        plant.reset(PlantState(np.array([0.0, 0.0, 1.0]), np.zeros(3), q, np.zeros(3)))
        plant.hold_run(steps, wind_W=np.asarray(wind_W))
        return float(plant.hold_run(2 * steps, wind_W=np.asarray(wind_W)).sum(axis=1)[:, 4]
                     .mean())

    still = [held_My(p, [0.0, 0.0, 0.0]) for p in (0.0, 20.0)]
    behind = [held_My(p, [3.0, 0.0, 0.0]) for p in (0.0, 20.0)]
    assert still[1] == pytest.approx(still[0], abs=1e-3)
    slope = (behind[1] - behind[0]) / math.radians(20.0)
    assert slope > 0.3  # N m/rad, nose-down moment growing nose-down (measured 0.53)
    assert behind[0] < 0.5  # level, the motors could hold it (measured 0.30)
    sc = make_scenario(HOVER, {"plant.kind": "mujoco",
                               "controller.attitude_reference.constant_deg": [0, -12, 0],
                               "wind.terms": [{"kind": "constant", "value": [3.0, 0, 0]}]})
    res = simulate(sc)
    assert res.status.value == "completed"
    assert abs(res.M_applied[res.t >= 4.0, 1].mean()) < 0.5


def test_wind_reaches_the_reduced_plant_and_is_recorded() -> None:
    sc = make_scenario(HOVER, {"duration_s": 1.0, "evaluation_start_s": 0.0,
                               "wind.turbulence.severity": "moderate"})
    res = simulate(sc)
    assert res.extra["wind_W"].shape == (100, 3) and np.std(res.extra["wind_W"]) > 0
    still = simulate(make_scenario(HOVER, {"duration_s": 1.0, "evaluation_start_s": 0.0}))
    assert "wind_W" not in still.extra  # drawn only where there is wind
    assert not np.array_equal(res.p_W, still.p_W)


def test_wind_written_twice_is_refused() -> None:
    with pytest.raises(ConfigError) as err:
        make_scenario(HOVER, {"wind.terms": [{"kind": "constant", "value": [1, 0, 0]}],
                              "plant.mujoco.wind.terms": [{"kind": "constant",
                                                           "value": [1, 0, 0]}]})
    assert any(i.path == "wind.terms" for i in err.value.issues)


def test_turbulence_severity_sets_w20() -> None:
    from fwa_mj.wind import WindModel

    sc = make_scenario(HOVER, {"wind.turbulence.severity": "severe"})
    wm = WindModel(sc.wind, sc.control_period_s, sc.seed)
    assert wm.dryden is not None and wm.dryden.w20 == pytest.approx(45 * KT)
    assert math.isclose(KT, 1852 / 3600, rel_tol=1e-5)
