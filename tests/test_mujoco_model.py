"""The MuJoCo ornithopter model and plant (docs/design.md §9): mass properties, conventions,
safety."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from fwa_mj.config import ConstantDist, DisturbanceConfig, Scenario
from fwa_mj.disturbances import Disturbance
from fwa_mj.plants.base import PlantState
from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco.analysis.trim import trim_report, zoh_mean
from fwa_mj.plants.mujoco.config import physics_step
from fwa_mj.plants.mujoco.plant import MujocoPlant, flap_schedule
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat

TABLE1_I = np.diag([0.015, 0.015, 0.030])


def _scenario(*, limits: dict[str, Any] | None = None, flapping: dict[str, Any] | None = None,
              aero_kw: dict[str, Any] | None = None, **mj: Any) -> Scenario:
    sc = Scenario()
    p = sc.plant
    cfg = p.mujoco
    cfg = dataclasses.replace(
        cfg, flapping=dataclasses.replace(cfg.flapping, **(flapping or {})),
        aero=dataclasses.replace(cfg.aero, **(aero_kw or {})), **mj)
    plant = p.replace(kind="mujoco", mujoco=cfg,
                      limits=dataclasses.replace(p.limits, **(limits or {})))
    return dataclasses.replace(sc, plant=plant)


AERO_OFF = {"wings": False, "fuselage": False, "tail": False}


def _rest(p=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)) -> PlantState:
    return PlantState(np.array(p, float), np.zeros(3), np.array(q, float), np.zeros(3))


def _mid_stroke_data(plant: MujocoPlant) -> mujoco.MjData:
    m = plant.model
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    if not plant.hold:
        for name in ("flap_left", "flap_right"):
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = math.radians(
                plant.scenario.plant.mujoco.flapping.bias_deg)
    mujoco.mj_forward(m, d)
    return d


def _inertia_from_bodies(m: mujoco.MjModel, d: mujoco.MjData, origin: np.ndarray) -> np.ndarray:
    """Sum of MuJoCo's body inertias, rotated (ximat) and shifted (xipos), about origin."""
    total = np.zeros((3, 3))
    for b in range(1, m.nbody):
        R = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - origin
        total += R @ np.diag(m.body_inertia[b]) @ R.T + m.body_mass[b] * (
            r @ r * np.eye(3) - np.outer(r, r))
    return total


# ------------------------------------------------------------------ mass properties


def test_mass_and_inertia_equal_table1_with_a_planar_mid_stroke() -> None:
    """Bias 0: everything lies in the com plane, so Table 1 is met exactly (both ways)."""
    plant = MujocoPlant(_scenario(flapping={"bias_deg": 0.0}))
    m = plant.model
    d = _mid_stroke_data(plant)
    com = d.site("com").xpos
    assert mujoco.mj_getTotalmass(m) == pytest.approx(0.6, rel=1e-14)
    np.testing.assert_allclose(d.subtree_com[m.body("fuselage").id], com, atol=1e-15)
    np.testing.assert_allclose(_inertia_from_bodies(m, d, com), TABLE1_I, rtol=0, atol=1e-15)
    # the free joint's block of MuJoCo's mass matrix: m I3 and the inertia about the com site
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_allclose(M[:3, :3], 0.6 * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(M[:3, 3:6], 0.0, atol=1e-15)  # com at the joint origin
    np.testing.assert_allclose(M[3:6, 3:6], TABLE1_I, rtol=0, atol=1e-15)
    assert plant.mass_properties.deficit_kgm2 < 1e-15
    # the wings weigh 0.02 kg each (docs/design.md §11)
    for wing in ("wing_left", "wing_right"):
        assert m.body(wing).mass[0] == pytest.approx(0.02)


def test_mass_and_inertia_at_default_dihedral_bias() -> None:
    """Bias 5 deg lifts wing mass out of the com plane: Ix, Iy exact, Iz short by 2 sum m z^2."""
    plant = MujocoPlant(_scenario())
    m = plant.model
    d = _mid_stroke_data(plant)
    com = d.site("com").xpos
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    J = M[3:6, 3:6]
    np.testing.assert_allclose(M[:3, :3], 0.6 * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(M[:3, 3:6], 0.0, atol=1e-15)
    np.testing.assert_allclose(J, _inertia_from_bodies(m, d, com), atol=1e-15)
    np.testing.assert_allclose([J[0, 0], J[1, 1]], [0.015, 0.015], rtol=0, atol=1e-15)
    np.testing.assert_allclose(J - np.diag(np.diag(J)), 0.0, atol=1e-15)
    # Iz = Ix + Iy - 2 sum(m z^2) for any mass distribution: the deficit is the model's own
    # out-of-plane second moment, nothing else
    second_zz = 0.5 * (J[0, 0] + J[1, 1] - J[2, 2])
    assert plant.mass_properties.deficit_kgm2 == pytest.approx(2 * second_zz, rel=1e-9)
    assert J[2, 2] == pytest.approx(0.030 - plant.mass_properties.deficit_kgm2, abs=1e-15)
    assert 0 < plant.mass_properties.deficit_kgm2 < 1e-4  # 0.2 % of Iz at 5 deg


def test_mass_properties_follow_the_scenario_aircraft() -> None:
    sc = _scenario(flapping={"bias_deg": 0.0})
    sc = dataclasses.replace(sc, aircraft=dataclasses.replace(
        sc.aircraft, mass_kg=0.75, inertia_kgm2=(0.02, 0.017, 0.037)))
    plant = MujocoPlant(sc)
    d = _mid_stroke_data(plant)
    M = np.zeros((plant.model.nv, plant.model.nv))
    mujoco.mj_fullM(plant.model, d, M)
    assert M[0, 0] == pytest.approx(0.75, rel=1e-14)
    np.testing.assert_allclose(M[3:6, 3:6], np.diag([0.02, 0.017, 0.037]), atol=1e-15)


# ------------------------------------------------------------------ model set-up


def test_model_options_limits_and_visual_geoms() -> None:
    plant = MujocoPlant(_scenario(limits={"force_N": (10.0, 11.0, 12.0),
                                          "moment_Nm": (0.3, 0.4, 0.2)}))
    m = plant.model
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET
    assert m.opt.density == 0.0 and m.opt.viscosity == 0.0  # built-in fluid model off
    # the scenario's defaults (docs/timestep_study.md), not the MJCF's own 0.5 ms RK4 option
    assert m.opt.timestep == 0.001 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.8])
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    for name, lim in zip(("force_x", "force_y", "force_z", "moment_x", "moment_y", "moment_z"),
                         (10.0, 11.0, 12.0, 0.3, 0.4, 0.2), strict=True):
        a = m.actuator(name)
        np.testing.assert_allclose(a.ctrlrange, [-lim, lim])
        assert a.trntype[0] == mujoco.mjtTrn.mjTRN_SITE and m.site(a.trnid[0]).name == "com"
    for s in ("com_pos", "com_quat", "com_linvel", "com_vel_body", "com_gyro"):
        assert m.sensor(s).objid[0] == m.site("com").id
    # strips: 10 per wing, total area S
    strip_area = plant.elements.floats[plant.elements.ints[:, 3] == aero.WINGS, 0].sum()
    assert strip_area == pytest.approx(0.32, rel=1e-12)


def test_rejects_a_control_period_that_is_not_a_whole_number_of_steps() -> None:
    sc = dataclasses.replace(_scenario(timestep_s=0.0003), control_period_s=0.01)
    with pytest.raises(ValueError, match="not a whole multiple"):
        MujocoPlant(sc)
    MujocoPlant(dataclasses.replace(_scenario(timestep_s=0.00025), control_period_s=0.01))


def test_state_conventions_match_mujoco_sensors() -> None:
    plant = MujocoPlant(_scenario())
    q = euler_to_quat(0.3, -0.2, 1.1)
    st = PlantState(np.array([1.0, 2.0, 3.0]), np.array([0.5, -0.4, 0.3]), q,
                    np.array([0.7, -0.2, 0.4]))
    plant.reset(st)
    got = plant.state()
    # the fuselage's velocity is the scenario's less the flapping wings' share of the momentum
    # (docs/design.md §9, tests/test_wing_model.py); the sensors must report the free joint's
    true = plant.true_state()
    v, w = true.v_W, true.omega_B
    for a, b in ((got.p_W, st.p_W), (got.v_W, v), (got.q_WB, q), (got.omega_B, w)):
        np.testing.assert_allclose(a, b, atol=1e-15)
    d = plant.data
    mujoco.mj_forward(plant.model, d)
    np.testing.assert_allclose(d.sensor("com_pos").data, st.p_W, atol=1e-15)
    np.testing.assert_allclose(d.sensor("com_quat").data, q, atol=1e-15)
    np.testing.assert_allclose(d.sensor("com_linvel").data, v, atol=1e-14)
    np.testing.assert_allclose(d.sensor("com_gyro").data, w, atol=1e-14)  # body frame
    np.testing.assert_allclose(d.sensor("com_vel_body").data, quat_to_rotmat(q).T @ v,
                               atol=1e-14)
    poses = plant.body_poses()
    assert set(poses) == {"fuselage", "wing_left", "wing_right", "tail"}
    np.testing.assert_allclose(poses["fuselage"][0], st.p_W, atol=1e-15)
    np.testing.assert_allclose(poses["fuselage"][1], q, atol=1e-15)


# ------------------------------------------------------------------ actuators


def test_wrench_is_clipped_and_the_lag_is_exact() -> None:
    """Constant command from rest through the lag: mean = c (1 - tau/ts (1 - e^(-ts/tau)))."""
    tau, ts = 0.03, 0.01
    plant = MujocoPlant(_scenario(limits={"lag_s": tau}, flapping={"hold": True},
                                  aero_kw=AERO_OFF))
    F, M = np.array([20.0, -3.0, 6.0]), np.array([0.1, -0.9, 0.2])
    plant.step(0.0, F, M)
    F_clip, M_clip = np.array([15.0, -3.0, 6.0]), np.array([0.1, -0.5, 0.2])
    frac = 1.0 - tau / ts * (1.0 - math.exp(-ts / tau))
    F_app, M_app = plant.applied()
    np.testing.assert_allclose(F_app, F_clip * frac, rtol=1e-12)
    np.testing.assert_allclose(M_app, M_clip * frac, rtol=1e-12)
    plant.step(ts, F, M)  # second period: from w(ts) = c (1 - e^(-ts/tau))
    frac2 = 1.0 - math.exp(-ts / tau) * tau / ts * (1.0 - math.exp(-ts / tau))
    np.testing.assert_allclose(plant.applied()[0], F_clip * frac2, rtol=1e-12)


@pytest.mark.parametrize("integrator", ["RK4", "implicitfast"])
def test_disturbance_acts_as_m_o1_and_I_o2_at_the_com(integrator: str) -> None:
    """Aero off, wings welded, gravity cancelled: omega = o2 t, and p = o1 t^2 / 2 exactly
    under RK4; under implicitfast (semi-implicit Euler: v += a dt, then p += v dt) exactly
    p = o1 (t^2 + t dt) / 2."""
    o1, o2 = np.array([0.3, -0.2, 0.1]), np.array([0.0, 0.0, 0.4])
    dist = Disturbance(DisturbanceConfig(force=(ConstantDist(tuple(o1)),),
                                         torque=(ConstantDist(tuple(o2)),)))
    sc = _scenario(flapping={"hold": True, "bias_deg": 0.0}, aero_kw=AERO_OFF,
                   integrator=integrator)
    dt = physics_step(sc.plant.mujoco)

    def per_step(t: float, state: PlantState) -> tuple[np.ndarray, np.ndarray]:
        return o1, o2

    for form in (dist, per_step):
        plant = MujocoPlant(sc, disturbance=form)
        for k in range(50):
            plant.step(0.01 * k, np.array([0.0, 0.0, 0.6 * 9.8]), np.zeros(3))
        t = 0.5
        st = plant.state()
        # xfrc_applied is held in the world frame over each physics step while the body turns
        # (omega dt ~ 1e-4 rad): the only error, a few 1e-6 relative
        np.testing.assert_allclose(st.omega_B, o2 * t, rtol=0, atol=1e-5)
        expected = 0.5 * o1 * (t * t if integrator == "RK4" else t * t + t * dt)
        np.testing.assert_allclose(st.p_W, expected, rtol=1e-5, atol=1e-9)


def test_flap_schedule_strokes_and_derivatives() -> None:
    """phi = A sin(2 pi f t) + bias; feathered (pitch_up) on the upstroke, flat on the down."""
    plant = MujocoPlant(_scenario(flapping={"amplitude_deg": 30.0, "bias_deg": 5.0,
                                            "pitch_up_deg": 45.0, "pitch_down_deg": 0.0}))
    f = 5.5
    A, bias, w = math.radians(30.0), math.radians(5.0), 2 * math.pi * f
    up = plant.schedule(0.0)  # mid-upstroke
    np.testing.assert_allclose(up[:3], [bias, A * w, 0.0], atol=1e-12)
    np.testing.assert_allclose(up[3:5], [math.radians(45.0), 0.0], atol=1e-12)
    down = plant.schedule(0.5 / f)  # mid-downstroke
    np.testing.assert_allclose(down[:3], [bias, -A * w, 0.0], atol=1e-9)
    np.testing.assert_allclose(down[3:5], [0.0, 0.0], atol=1e-9)
    out = np.zeros(6)
    h = 1e-6
    for t in np.linspace(0.0, 1.0 / f, 37):
        plus, minus = plant.schedule(t + h), plant.schedule(t - h)
        flap_schedule(float(t), plant._fb[:8], out)
        np.testing.assert_allclose(out, plant.schedule(t), atol=1e-15)
        np.testing.assert_allclose((plus[[0, 1, 3, 4]] - minus[[0, 1, 3, 4]]) / (2 * h),
                                   out[[1, 2, 4, 5]], rtol=1e-5, atol=1e-3)
    # the pitch is monotone in cos(2 pi f t): at each level on the up half, above the down half
    assert plant.schedule(0.2 / f)[3] > plant.schedule(0.3 / f)[3]


def test_wings_follow_the_flapping_schedule() -> None:
    plant = MujocoPlant(_scenario())
    worst = np.zeros(2)
    for k in range(40):
        plant.step(0.01 * k, np.array([0.0, 0.0, 5.88]), np.zeros(3))
        out = plant.schedule(0.01 * (k + 1))
        a = plant.flap_angles()
        assert a["flap_left"] == pytest.approx(a["flap_right"], abs=1e-9)  # mirror symmetric
        worst = np.maximum(worst, np.abs([a["flap_left"] - out[0], a["pitch_left"] - out[3]]))
    assert np.all(np.degrees(worst) < 1.5)
    assert plant.warnings() is None


# ------------------------------------------------------------------ xfrc_applied and NaN


def test_xfrc_applied_is_overwritten_every_step() -> None:
    """Held aircraft, wings welded, steady headwind: the wrench is the same every step, never
    the sum of steps, and stale values in xfrc_applied are wiped."""
    plant = MujocoPlant(_scenario(flapping={"hold": True}))
    wind = np.array([-6.0, 1.0, -0.5])
    plant.hold_run(1, wind_W=wind)
    once = plant.data.xfrc_applied.copy()
    assert np.abs(once[1:]).max() > 0.1
    plant.data.xfrc_applied[:] = 1e3  # garbage a careless caller might leave
    rec = plant.hold_run(25, wind_W=wind)
    np.testing.assert_allclose(plant.data.xfrc_applied, once, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(rec, np.broadcast_to(rec[0], rec.shape), rtol=1e-12,
                               atol=1e-14)


def test_nan_command_ends_the_run_without_a_reset() -> None:
    plant = MujocoPlant(_scenario())
    plant.reset(_rest((1.0, 2.0, 3.0)))
    plant.step(0.0, np.array([0.0, 0.0, 5.88]), np.zeros(3))
    before = plant.state()
    plant.step(0.01, np.array([0.0, np.nan, 5.88]), np.zeros(3))
    reason = plant.warnings()
    assert reason is not None and "non-finite command" in reason
    after = plant.state()
    np.testing.assert_array_equal(after.p_W, before.p_W)  # not stepped, and not reset
    plant.step(0.02, np.array([0.0, 0.0, 5.88]), np.zeros(3))
    np.testing.assert_array_equal(plant.state().p_W, before.p_W)  # a broken run stays ended


def test_nan_state_ends_with_a_mujoco_warning_not_a_reset() -> None:
    def blow_up(t: float, state: PlantState) -> tuple[np.ndarray, np.ndarray]:
        bad = np.nan if t >= 0.045 else 0.0
        return np.array([0.0, 0.0, bad]), np.zeros(3)

    plant = MujocoPlant(_scenario(), disturbance=blow_up)
    plant.reset(_rest((1.0, 2.0, 3.0)))
    for k in range(10):
        plant.step(0.01 * k, np.array([0.0, 0.0, 5.88]), np.zeros(3))
        if plant.warnings():
            break
    reason = plant.warnings()
    assert reason is not None and "MuJoCo warning" in reason and "BADQACC" in reason
    assert k == 4
    st = plant.state()
    assert not np.all(np.isfinite(st.p_W))  # the NaN is there: MuJoCo did not reset to qpos0
    assert plant.data.time > 0.04


def test_runner_telemetry_rows_match_the_state_history() -> None:
    """simulate() keeps the plant's body poses per row: the fuselage is the state at t_k."""
    from fwa_mj.config import StepRef
    from fwa_mj.sim import simulate

    sc = dataclasses.replace(_scenario(), duration_s=0.3, evaluation_start_s=0.1,
                             reference=StepRef(target_m=(0.0, 0.0, 0.2)))
    res = simulate(sc)
    poses = res.extra["body_poses"]
    n = res.p_W.shape[0]
    assert set(poses) == {"fuselage", "wing_left", "wing_right", "tail"}
    np.testing.assert_allclose(poses["fuselage"][:n, :3], res.p_W, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(poses["fuselage"][:n, 3:] * res.q_WB, axis=1)),
                               1.0, atol=1e-12)
    flap = res.extra["wing_angles"]["flap_left"]
    plant_sched = MujocoPlant(sc).schedule
    expect = np.array([plant_sched(k * sc.control_period_s)[0] for k in range(n)])
    np.testing.assert_allclose(flap[:n], expect, atol=math.radians(1.5))
    wings = res.extra["aero_wrench_W"]["wings"]
    assert wings.shape == (n, 6) and np.abs(wings[:, 0:3]).max() > 1.0


# ------------------------------------------------------------------ flapping forces and trim


@pytest.mark.parametrize("cop, off_harmonic", [("quarter_chord", 1e-6), ("moving", 1e-4)])
def test_held_flapping_force_is_periodic_at_the_wingbeat_and_matches_trim(
        cop: str, off_harmonic: float) -> None:
    """The held wings' force lies on the wingbeat's harmonics. With the moving centre of
    pressure 5e-6 of its variance does not (measured; 1e-13 with the quarter chord): the fit's
    0.08 c jump where the flow turns broadside (docs/design.md §9) kicks the feathering servo
    each half-stroke, and the wing's response is not exactly periodic."""
    sc = _scenario()
    mj = sc.plant.mujoco
    sc = dataclasses.replace(sc, plant=sc.plant.replace(mujoco=dataclasses.replace(
        mj, aero=dataclasses.replace(mj.aero, center_of_pressure=cop))))
    plant = MujocoPlant(sc)
    f = sc.aircraft.flap_frequency_hz
    dt = plant.timestep_s
    n_settle, n = round(0.2 / dt), round(2.0 / dt)  # 2 s = 11 wingbeats exactly at 5.5 Hz
    rec = plant.hold_run(n_settle + n, wind_W=np.zeros(3))[n_settle:]
    assert plant.warnings() is None
    F = rec[:, :, 0:3].sum(axis=1)  # total force, world = body (held level)
    spec = np.abs(np.fft.rfft(F - F.mean(axis=0), axis=0)) ** 2
    freqs = np.fft.rfftfreq(n, dt)
    harmonic = np.isclose(np.mod(freqs / f + 0.5, 1.0) - 0.5, 0.0, atol=1e-9)
    for axis in (0, 2):
        share = spec[harmonic, axis].sum() / spec[:, axis].sum()
        assert share > 1.0 - off_harmonic, f"axis {axis}: {share}"
    assert np.abs(F[:, 1]).max() < 1e-9  # left-right symmetric
    assert freqs[np.argmax(spec[:, 2])] == pytest.approx(f)
    # the cycle mean over whole beats equals the trim report's hover value
    trim = trim_report(sc)
    np.testing.assert_allclose(trim.hover.aero_force_B, F.mean(axis=0), atol=2e-4)
    M = rec[:, :, 3:6].sum(axis=1)
    # one beat against eleven: the moving centre of pressure's beat means of M_y spread over
    # 3.8e-4 N m of 0.31 (the wing as first placed) and 4.9e-4 of 0.29 (placed by the pitch
    # balance, docs/design.md §12), measured beat by beat; the quarter chord's do not (1e-13)
    rtol_M = off_harmonic if cop == "quarter_chord" else 1e-3
    np.testing.assert_allclose(trim.hover.aero_moment_B, M.mean(axis=0), atol=2e-5,
                               rtol=rtol_M)


def test_symmetric_strokes_give_no_mean_force_in_hover() -> None:
    """No feathering: down- and upstroke mirror each other, the mean force vanishes; the
    feathered upstroke gives thrust and a net upward drag asymmetry (docs/design.md §9).

    Not exactly zero: the strip forces act at the quarter chord, ahead of the feathering hinge
    (mid-chord), so the finite-stiffness pitch servo gives a little (nose up on the downstroke,
    nose down on the upstroke, ~0.2 deg): both tilt the normal force backward, a small drag.
    """
    flat = trim_report(_scenario(flapping={"pitch_up_deg": 0.0, "pitch_down_deg": 0.0}))
    assert flat.hover.peak_force_N > 5.0
    assert np.abs(flat.hover.aero_force_B).max() < 0.005 * flat.hover.peak_force_N
    assert flat.hover.aero_force_B[0] < 0.0
    feathered = trim_report(_scenario()).hover
    assert feathered.aero_force_B[0] > 0.5  # thrust from the feathered upstroke
    assert 0.0 < feathered.aero_force_B[2] < 0.6 * 9.8  # drag asymmetry lifts, less than m g


def test_trim_report_forward_speed_tilts_lift_upward() -> None:
    sc = _scenario()
    rep = trim_report(sc, speed_mps=2.0, sweep_mps=(4.0,))
    lifts = [c.aero_force_B[2] for c in rep.cases]
    assert lifts[0] < lifts[1] < lifts[2]
    lvl = rep.level
    assert lvl is not None and lvl.airspeed_mps == 2.0
    np.testing.assert_allclose(lvl.actuator_force_B, [0, 0, 0.6 * 9.8] - lvl.aero_force_B)
    np.testing.assert_allclose(lvl.force_use, np.abs(lvl.actuator_force_B) / 15.0)
    text = rep.format()
    assert "hover" in text and "level 2.00 m/s" in text and "% of limit" in text


def test_zoh_mean_of_a_held_signal() -> None:
    x = np.array([1.0, 2.0, 4.0, 8.0])
    assert zoh_mean(x, 0.5, 0.25, 1.25) == pytest.approx((0.25 * 1 + 0.5 * 2 + 0.25 * 4) / 1.0)
    with pytest.raises(ValueError):
        zoh_mean(x, 0.5, 0.0, 3.0)


def test_measurements_come_from_the_mjcf_sensors_and_are_current():
    # state() reads framepos/framelinvel/framequat/gyro at the com site; after a period of
    # flapping flight they must equal the free joint's current state (not the stale values
    # mj_step leaves in sensordata from before its last integration).
    from fwa_mj.scenario import load_scenario
    from fwa_mj.sim import initial_state, make_plant

    root = Path(__file__).resolve().parent.parent
    sc = load_scenario(root / "scenarios" / "mujoco_hover.yaml")
    plant = make_plant(sc, Disturbance(sc.disturbance))
    plant.reset(initial_state(sc))
    for k in range(7):
        plant.step(k * 0.01, np.array([0.3, -0.2, 6.0]), np.array([0.01, 0.02, -0.01]))
    s, true = plant.state(), plant.true_state()
    for a, b in ((s.p_W, true.p_W), (s.v_W, true.v_W), (s.omega_B, true.omega_B)):
        assert np.allclose(a, b, atol=1e-12)
    assert np.allclose(np.abs(s.q_WB @ true.q_WB), 1.0, atol=1e-12)
    assert np.linalg.norm(s.v_W) > 1e-3  # it moved: a stale read would differ
