"""Physically actuated flight (docs/design.md §12): the flap drive, the tail, the wrench map and
the control allocator, checked against what the plant itself does and against independent
solvers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import SCENARIOS, make_scenario
from scipy.optimize import minimize

from fwa_mj.plants.base import PlantState
from fwa_mj.plants.flapping.allocator import WeightedLeastSquares
from fwa_mj.plants.flapping.wrench_map import MIRROR, MapGrids, WrenchMap
from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
from fwa_mj.plants.mujoco.analysis.trim import zoh_mean
from fwa_mj.plants.mujoco.analysis.tunnel import (
    build_wrench_map,
    element_wrench,
    load_or_build,
    map_key,
)
from fwa_mj.plants.mujoco.config import MujocoPlantConfig
from fwa_mj.plants.mujoco.plant import MujocoPlant

REST = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
WEIGHT_N = 0.6 * 9.8
DEG = math.pi / 180


def _scenario(tmp_path, **ov):
    return make_scenario(SCENARIOS / "flapping_cruise.yaml",
                         {"plant.mujoco.allocation.cache_dir": str(tmp_path), **ov})


def _tunnel(sc) -> tuple[MujocoPlant, FlappingActuation]:
    plant = MujocoPlant(sc, wind_tunnel=True)
    act = plant.actuation
    assert isinstance(act, FlappingActuation)
    plant.reset(REST)
    return plant, act


@pytest.fixture(scope="module")
def cruise_map(tmp_path_factory):
    """The shipped cruise scenario's map (default grid), built once into a fresh cache."""
    sc = _scenario(tmp_path_factory.mktemp("maps"))
    return sc, load_or_build(sc)


def _held_mean(plant: MujocoPlant, act: FlappingActuation, u, V: float) -> np.ndarray:
    """(6,) the whole aircraft's aerodynamic wrench over the second beat of a held run."""
    plant.reset(REST)
    act.set_settings(np.asarray(u, float), immediate=True)
    beat = 1.0 / u[0]
    dt = plant.timestep_s
    rec = plant.hold_run(int(math.ceil(2 * beat / dt)) + 1, wind_W=np.array([-V, 0.0, 0.0]))
    return zoh_mean(rec, dt, beat, 2 * beat).sum(axis=0)


def test_actuation_flapping_has_no_motors_and_hinged_tail_servos(tmp_path) -> None:
    plant, _ = _tunnel(_scenario(tmp_path))
    m = plant.model
    names = {m.actuator(i).name for i in range(m.nu)}
    assert names == {"flap_left_servo", "flap_right_servo", "pitch_left_servo",
                     "pitch_right_servo", "elevator_servo", "rudder_servo"}
    for s in ("elevator_servo", "rudder_servo"):
        assert np.allclose(m.actuator(s).ctrlrange, [-30 * DEG, 30 * DEG])
    assert np.allclose(m.actuator("flap_left_servo").forcerange, [-6.0, 6.0])
    # the composite still equals Table 1 (the fuselage is fitted around the new bodies)
    assert plant.mass_properties.mass_kg == pytest.approx(0.6, rel=1e-9)


def test_frequency_step_keeps_the_wing_angle_continuous(tmp_path) -> None:
    plant, act = _tunnel(_scenario(tmp_path))
    dt = plant.timestep_s
    qa = plant._joint_qadr["flap_left"]
    A = act.settings()[1]
    angles, phases, freqs = [], [], []
    k_step = round(0.1 / dt)  # the step at 0.1 s, watched for 0.4 s
    for k in range(4 * k_step):
        if k == k_step:
            act.set_settings(np.array([7.0, A, A, 0.0, 0.0]))  # a step 5.5 -> 7 Hz
        phases.append(act.phase())
        freqs.append(act.settings()[0])
        plant.hold_run(1)
        angles.append(float(plant.data.qpos[qa]))
    jumps = np.abs(np.diff(angles))
    # no step moves the wing by more than one physics step's worth of flapping at 7 Hz
    assert jumps.max() <= 1.05 * A * 2 * math.pi * 7.0 * dt
    # phase' = 2 pi f (trapezoid), wrapped to [0, 2 pi)
    f = np.array(freqs)
    dphi = np.mod(np.diff(phases), 2 * math.pi)
    assert np.allclose(dphi, math.pi * (f[:-1] + f[1:]) * dt, rtol=1e-12, atol=1e-12)
    # the frequency slews first order with tau = 0.15 s
    tau = 0.15
    k = k_step + int(round(tau / dt))
    assert f[k] == pytest.approx(7.0 - 1.5 * math.exp(-1.0), abs=0.01)
    assert f[k_step - 1] == pytest.approx(5.5)


def test_sign_of_elevator_rudder_and_amplitude_asymmetry(tmp_path) -> None:
    plant, act = _tunnel(_scenario(tmp_path))
    V, f, A = 5.0, 5.5, 30 * DEG
    base = _held_mean(plant, act, [f, A, A, 0.0, 0.0], V)
    elev = _held_mean(plant, act, [f, A, A, 10 * DEG, 0.0], V) - base
    rud = _held_mean(plant, act, [f, A, A, 0.0, 10 * DEG], V) - base
    roll = _held_mean(plant, act, [f, A + 5 * DEG, A - 5 * DEG, 0.0, 0.0], V) - base
    assert elev[4] > 0.01 and elev[2] > 0  # leading edge up: tail lift up, nose down
    assert rud[5] > 0.005 and rud[1] < 0  # leading edge right: tail pushed right, nose left
    assert roll[3] > 0.01  # more amplitude on the left: left wing up


def test_map_matches_the_delivered_beat_average(cruise_map) -> None:
    sc, wmap = cruise_map
    plant, act = _tunnel(sc)
    for V, u in ((4.6, [5.7, 35 * DEG, 28 * DEG, 7 * DEG, -5 * DEG]),
                 (2.3, [6.4, 22 * DEG, 41 * DEG, -12 * DEG, 9 * DEG])):
        delivered = _held_mean(plant, act, u, V)
        W = wmap.wrench(V, np.array(u))
        assert np.all(np.abs(delivered[0:3] - W[0:3]) <= 0.02 * WEIGHT_N), (V, delivered, W)
        # moments: 2 % of the weight at the arm of a wing's centroid (b / 2 = 0.275 m)
        assert np.all(np.abs(delivered[3:6] - W[3:6]) <= 0.02 * WEIGHT_N * 0.275), (
            V, delivered, W)


def test_right_wing_is_the_mirror_of_the_left(cruise_map) -> None:
    sc, _ = cruise_map
    plant, act = _tunnel(sc)
    act.set_settings(np.array([5.5, 30 * DEG, 30 * DEG, 0.0, 0.0]), immediate=True)
    n = 400
    rec = np.zeros((n, plant.elements.count, 6))
    plant.hold_run(n, wind_W=np.array([-4.0, 0.0, 0.0]), elements=rec)
    names = np.array(plant.elements.names)
    left = element_wrench(rec, np.char.startswith(names, "wing_left"))
    right = element_wrench(rec, np.char.startswith(names, "wing_right"))
    assert np.allclose(right, MIRROR * left, atol=1e-9)


def test_allocator_meets_a_feasible_demand(cruise_map) -> None:
    sc, wmap = cruise_map
    lo, hi = FlappingActuation(sc, None).bounds()
    alloc = WeightedLeastSquares(wmap, lo, hi)
    u_star = np.array([6.2, 33 * DEG, 29 * DEG, 6 * DEG, -4 * DEG])
    V = 5.0
    demand = wmap.wrench(V, u_star)
    out = alloc.allocate(demand, np.array([-V, 0.0, 0.0]), np.array([5.5, 30 * DEG, 30 * DEG,
                                                                     0.0, 0.0]))
    assert np.all(np.abs(out.residual[[0, 2]]) <= 0.01 * WEIGHT_N), out
    assert np.all(np.abs(out.residual[3:6]) <= 0.01 * WEIGHT_N * 0.1), out
    assert np.allclose(out.residual, demand - out.achievable)


def test_body_y_force_is_reported_as_residual(cruise_map) -> None:
    sc, wmap = cruise_map
    lo, hi = FlappingActuation(sc, None).bounds()
    alloc = WeightedLeastSquares(wmap, lo, hi)
    u0 = np.array([6.0, 32 * DEG, 32 * DEG, 0.0, 0.0])
    demand = wmap.wrench(5.0, u0) + np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    out = alloc.allocate(demand, np.array([-5.0, 0.0, 0.0]), u0)
    assert out.residual[1] == pytest.approx(1.0, abs=0.05)


def _linear_map() -> tuple[WrenchMap, Array]:
    """A map that is linear in the settings (the interpolant reproduces a linear function
    exactly): the allocator's problem is a convex bounded least squares with a known
    structure."""
    rng = np.random.default_rng(3)
    grids = MapGrids(airspeeds=np.array([0.0, 10.0]), alphas=np.array([-0.2, 0.2]),
                     sideslips=np.array([-0.3, 0.0, 0.3]), frequencies=np.array([3.0, 9.0]),
                     amplitudes=np.array([0.0, 1.0]), deflections=np.array([-0.5, 0.5]),
                     rate_frequencies=np.array([6.0]), rate_amplitudes=np.array([0.5]))
    f, A, d = grids.frequencies, grids.amplitudes, grids.deflections
    c_f, c_A, c_0 = rng.normal(size=6), rng.normal(size=6), rng.normal(size=6)
    wing = np.zeros((2, 2, 3, 2, 2, 8))
    for j in range(2):
        for k in range(2):
            wing[:, :, :, j, k, :6] = c_0 + c_f * f[j] + c_A * A[k]
    e_el, e_ru = rng.normal(size=6), rng.normal(size=6)
    elev = np.broadcast_to(np.outer(d, e_el), (2, 2, 3, 2, 6))
    rud = np.broadcast_to(np.outer(d, e_ru), (2, 2, 3, 2, 6))
    J = np.column_stack([c_f + MIRROR * c_f, c_A, MIRROR * c_A, e_el, e_ru])
    return WrenchMap(grids, wing, elev, rud, np.zeros((2, 2, 3, 6)), np.zeros((2, 1, 1, 6, 3)),
                     0.6, 9.8), J


Array = np.ndarray


def test_allocator_returns_the_weighted_least_squares_optimum_of_an_infeasible_demand() -> None:
    wmap, J = _linear_map()
    lo = np.array([3.0, 0.0, 0.0, -0.5, -0.5])
    hi = np.array([9.0, 1.0, 1.0, 0.5, 0.5])
    alloc = WeightedLeastSquares(wmap, lo, hi, null_weight=0.0)
    demand = np.array([40.0, -3.0, 25.0, 2.0, -1.0, 0.5])  # far beyond the bounds
    u_prev = 0.5 * (lo + hi)
    out = alloc.allocate(demand, np.array([-5.0, 0.0, 0.0]), u_prev)
    # the map is linear: W(u) = W(u_prev) + J (u - u_prev)
    assert np.allclose(wmap.wrench(5.0, out.settings),
                       wmap.wrench(5.0, u_prev) + J @ (out.settings - u_prev), atol=1e-9)
    # an independent solver (L-BFGS-B) on the same objective, from another start
    ref = minimize(lambda u: alloc.objective(demand, 5.0, u, u_prev), x0=lo + 0.1 * (hi - lo),
                   bounds=list(zip(lo, hi, strict=True)), method="L-BFGS-B",
                   options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000})
    assert alloc.objective(demand, 5.0, out.settings, u_prev) <= ref.fun * (1 + 1e-6) + 1e-9
    assert np.allclose(out.settings, ref.x, atol=1e-4 * (hi - lo).max())
    assert np.any(np.isclose(out.settings, lo) | np.isclose(out.settings, hi))  # on a bound


@pytest.mark.parametrize(("integrator", "timestep_s", "f", "amplitude_deg"), [
    ("RK4", None, 5.5, 30.0), ("RK4", 0.0005, 5.5, 30.0), ("Euler", None, 5.5, 30.0),
    ("implicit", None, 5.5, 30.0), ("implicitfast", None, 5.5, 30.0),
    ("RK4", None, 9.0, 45.0), ("implicitfast", None, 9.0, 45.0)])
def test_power_balance_over_a_held_beat(tmp_path, integrator: str, timestep_s: float | None,
                                        f: float, amplitude_deg: float) -> None:
    """Drive work over one held beat = work done on the air + change of the wings' energy,
    within 2 %, under each integrator the plant accepts.

    The fuselage is made a thousand times heavier: the hold pins it between physics steps, but
    within a step the wings' reaction moves a 0.5 kg fuselage enough (and the pin then throws
    that motion away) to blur the balance by several per cent; a 600 kg one does not move.
    The wings, their servos and their aerodynamics are the same. The servo work is booked per
    physics step as the integrator applied it (fwa_mj.plants.mujoco.actuation.servos._book_work).
    The semi-implicit integrators (Euler, implicit, implicitfast) book the held torque times
    the mean rate, the torque's exact share of the step's kinetic energy, and close the
    balance to about 0.01 % at the shipped 0.25 ms (None: plant.mujoco.timestep_s's default).
    RK4 books the spring's path integral and the damping along the step's Hermite path, and
    closes to about 0.02 % at 0.25 ms (0.04 % at 0.5 ms, also checked). Booked at the mean
    rate, the damping missed the dissipation of the rate bending under the held target, and
    the balance was 3.7 % high at 0.25 ms, 15 % at 0.5 ms. At 9 Hz and 45 deg the flap
    servos sit at their torque limit for nearly the whole beat (the limit's booking)."""
    ov: dict[str, object] = {"aircraft.mass_kg": 600.0,
                             "aircraft.inertia_kgm2": [15.0, 15.0, 30.0],
                             "plant.mujoco.integrator": integrator}
    if timestep_s is not None:
        ov["plant.mujoco.timestep_s"] = timestep_s
    sc = _scenario(tmp_path, **ov)
    if timestep_s is None:
        assert sc.plant.mujoco.timestep_s == MujocoPlantConfig().timestep_s
    plant, act = _tunnel(sc)
    A = amplitude_deg * DEG
    act.set_settings(np.array([f, A, A, 0.0, 0.0]), immediate=True)
    dt = plant.timestep_s
    n_beat = int(round(1.0 / f / dt))
    plant.hold_run(n_beat, wind_W=np.array([-3.0, 0.0, 0.0]))  # settle
    n = n_beat
    rec = np.zeros((n, plant.elements.count, 6))
    act.clear_work()
    E0 = _wing_energy(plant)
    plant.hold_run(n, wind_W=np.array([-3.0, 0.0, 0.0]), elements=rec)
    drive = float(act.work().sum())
    E1 = _wing_energy(plant)
    nxt = np.zeros((1, plant.elements.count, 6))  # where the points are one step later
    plant.hold_run(1, wind_W=np.array([-3.0, 0.0, 0.0]), elements=nxt)
    # work on the air: minus the aerodynamic forces' work on the points they act at (a strip's
    # centre of pressure slides along the chord, across the flat plate's normal force, so the
    # sliding itself does no work)
    names = np.array(plant.elements.names)
    wing = np.char.startswith(names, "wing")
    pts = np.concatenate([rec[:, wing, 3:6], nxt[:, wing, 3:6]])
    # a force held over a step does F . (p_(k+1) - p_k) of work on its point
    air = -float(np.sum(rec[:, wing, 0:3] * np.diff(pts, axis=0)))
    assert drive > 0
    assert drive == pytest.approx(air + (E1 - E0), rel=0.02)
    # the regime each case claims: flap torque at its limit on most steps at 9 Hz, 45 deg (MuJoCo
    # clamps actuator_force to the force range), on none at 5.5 Hz, 30 deg
    flap = [plant.model.actuator(f"flap_{side}_servo").id for side in ("left", "right")]
    tlim = float(plant.model.actuator_forcerange[flap[0], 1])
    at_limit = 0
    for _ in range(n):
        plant.hold_run(1, wind_W=np.array([-3.0, 0.0, 0.0]))
        at_limit += bool(np.any(np.abs(plant.data.actuator_force[flap]) >= tlim - 1e-9))
    assert (at_limit > n // 2) if f > 6.0 else (at_limit == 0)


def _wing_energy(plant: MujocoPlant) -> float:
    import mujoco

    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    qv = d.qvel.copy()
    ke = 0.5 * qv @ M @ qv
    pe = sum(float(m.body_mass[b]) * 9.8 * float(d.xipos[b, 2])
             for b in (m.body("wing_left").id, m.body("wing_right").id))
    return float(ke + pe)


def test_cached_map_equals_a_fresh_one_and_the_key_tracks_its_inputs(tmp_path) -> None:
    sc = _scenario(tmp_path, **{"plant.mujoco.allocation.airspeed_points": 2,
                                "plant.mujoco.allocation.frequency_points": 2,
                                "plant.mujoco.allocation.amplitude_points": 2,
                                "plant.mujoco.allocation.deflection_points": 3})
    fresh = load_or_build(sc)
    cached = load_or_build(sc)
    assert cached.build_s == fresh.build_s  # read back, not rebuilt
    for name in ("wing_left", "elevator", "rudder", "fuselage"):
        assert np.array_equal(getattr(fresh, name), getattr(cached, name))
    rebuilt = build_wrench_map(sc)
    assert np.array_equal(rebuilt.wing_left, fresh.wing_left)  # deterministic
    other = _scenario(tmp_path, **{"plant.mujoco.aero.coefficients": "wang2004"})
    assert map_key(other) != map_key(_scenario(tmp_path))
    mismatch = _scenario(tmp_path, **{"plant.mujoco.allocation.coefficients": "wang2004"})
    assert map_key(mismatch) != map_key(_scenario(tmp_path))


def test_flapping_plant_reports_the_allocation_every_period(tmp_path) -> None:
    from fwa_mj import simulate

    sc = _scenario(tmp_path, duration_s=0.3, evaluation_start_s=0.0,
                   **{"controller.kind": "ladrc_mpc"})  # a wrench law: the allocator is asked
    res = simulate(sc)
    al = res.extra["allocation"]
    n = res.n
    assert al["residual"].shape == (n, 6) and al["settings"].shape == (n, 5)
    assert np.allclose(al["residual"], al["demand"] - al["achievable"])
    assert np.allclose(al["demand"][:, 0:3], res.F_cmd) and np.allclose(al["demand"][:, 3:6],
                                                                          res.M_cmd)
    assert res.extra["tail_angles"].shape == (n, 2)
    # the drive's state never leaves its ranges
    lo, hi = FlappingActuation(sc, None).bounds()
    assert np.all(al["settings"] >= lo - 1e-12) and np.all(al["settings"] <= hi + 1e-12)
    # the actuation metrics are the histories' statistics over the metrics window
    from fwa_mj import compute_metrics

    act = compute_metrics(res)["actuation"]
    win = res.t >= sc.evaluation_start_s
    assert act["residual_rms"]["Fz"] == pytest.approx(
        float(np.sqrt(np.mean(al["residual"][win, 2] ** 2))), rel=1e-12)
    assert act["mean_power_W"]["wing_left"] == pytest.approx(  # flap + feathering servo
        float(np.mean(al["power_W"][win, 0] + al["power_W"][win, 2])), rel=1e-12)
    assert act["mean_power_W"]["wing_left"] > 0  # the drive works against the air


def test_force_direction_leaves_no_body_y_force_and_banks_a_turn() -> None:
    from fwa_mj.config import AttitudeRefConfig
    from fwa_mj.control.attitude_ref import AttitudeReference
    from fwa_mj.control.base import Reference
    from fwa_mj.rotations import euler_to_rotmat

    rng = np.random.default_rng(7)
    law = AttitudeReference(AttitudeRefConfig(mode="force_direction",
                                              constant_deg=(0.0, 8.0, 0.0)), 9.8)
    for _ in range(20):
        v = rng.normal(size=2) * 3
        ref = Reference(np.zeros(3), np.array([v[0], v[1], 0.0]), np.zeros(3))
        F = np.array([rng.normal() * 2, rng.normal() * 2, 5.88 + rng.normal()])
        e = law(ref, 0.0, F)
        F_B = euler_to_rotmat(*e).T @ F
        assert abs(F_B[1]) < 1e-12 and F_B[2] > 0
        assert e[1] == pytest.approx(8 * DEG)
    # a level turn of radius r at V to the left: the centripetal force points left (+y)
    V, r, m, g = 5.0, 10.0, 0.6, 9.8
    law = AttitudeReference(AttitudeRefConfig(mode="force_direction"), g)
    ref = Reference(np.zeros(3), np.array([V, 0.0, 0.0]), np.array([0.0, V * V / r, 0.0]))
    e = law(ref, 0.0, m * np.array([0.0, V * V / r, g]))
    assert e[0] == pytest.approx(-math.atan(V * V / (g * r)), rel=1e-12)  # left wing down


def test_envelope_is_reproducible_from_a_fresh_and_a_cached_map(cruise_map, tmp_path) -> None:
    """The envelope's level-flight range with the body pitch free is the same from the cached
    map and from one built again from nothing; every feasible trim is level on the map, in
    the wind axes at its angle of attack."""
    from fwa_mj.plants.mujoco.analysis.envelope import TOLERANCE, flight_envelope

    sc, wmap = cruise_map  # built into its own fresh cache by the fixture
    speeds = [0.0, 4.0, 4.5, 5.0, 6.0, 7.5]
    cached = flight_envelope(sc, speeds)
    fresh = flight_envelope(_scenario(tmp_path / "fresh"), speeds)  # the map built again
    assert fresh.map_key == cached.map_key == wmap.key
    assert fresh.hover_feasible == cached.hover_feasible
    assert fresh.min_level_speed_mps == cached.min_level_speed_mps is not None
    assert fresh.max_level_speed_mps == cached.max_level_speed_mps
    for a, b in zip(fresh.points, cached.points, strict=True):
        assert a.feasible == b.feasible and a.trim.alpha_rad == b.trim.alpha_rad
        assert np.array_equal(a.trim.settings, b.trim.settings)
    for p in cached.points:
        if not p.feasible:
            continue
        t = p.trim
        W = wmap.wrench(p.airspeed_mps, t.settings, t.alpha_rad)
        ca, sa = math.cos(t.alpha_rad), math.sin(t.alpha_rad)
        along, lift = W[0] * ca - W[2] * sa, W[0] * sa + W[2] * ca
        assert abs(along) <= TOLERANCE * WEIGHT_N and abs(lift - WEIGHT_N) <= TOLERANCE * WEIGHT_N
        assert abs(W[4]) <= TOLERANCE * WEIGHT_N * 0.1


def test_the_least_power_trim_holds_in_the_wind_tunnel(cruise_map) -> None:
    """At the envelope's least-power airspeed, the aircraft held in the wind tunnel (a held
    run of the plant, not the map) at the trim's angle of attack and settings makes lift =
    weight and thrust = drag each within 2 % of the weight, and a pitching moment within 5 %
    of what the elevator can change it by (half the map's M_y from one elevator bound to the
    other there)."""
    from fwa_mj.plants.mujoco.analysis.envelope import flight_envelope
    from fwa_mj.plants.mujoco.analysis.tunnel import WindTunnel, airflow

    sc, wmap = cruise_map
    env = flight_envelope(sc, np.arange(4.0, 8.01, 0.5))
    best = env.min_power_point
    assert best is not None
    V, t = best.airspeed_mps, best.trim
    held = WindTunnel(sc).beat(t.settings, airflow(V, t.alpha_rad)).whole
    ca, sa = math.cos(t.alpha_rad), math.sin(t.alpha_rad)
    along, lift = held[0] * ca - held[2] * sa, held[0] * sa + held[2] * ca
    assert abs(along) <= 0.02 * WEIGHT_N, (V, held)
    assert abs(lift - WEIGHT_N) <= 0.02 * WEIGHT_N, (V, held)
    lo, hi = wmap.bounds()
    up, down = t.settings.copy(), t.settings.copy()
    up[3], down[3] = hi[3], lo[3]
    authority = 0.5 * abs(wmap.wrench(V, up, t.alpha_rad)[4]
                          - wmap.wrench(V, down, t.alpha_rad)[4])
    assert authority > 0.05  # the elevator does move the pitch
    assert abs(held[4]) <= 0.05 * authority, (V, held, authority)


def test_an_unstable_wind_tunnel_is_bad_input_not_a_traceback(tmp_path, capsys) -> None:
    """At a 2 ms RK4 step the held wings' wind tunnel goes unstable and the map is NaN: the
    run is refused with the key named (exit 2), and nothing is cached. (RK4 pinned:
    implicitfast makes the servo damping implicit and stays stable at 2 ms.)"""
    from fwa_mj.cli import main

    (tmp_path / "runs").mkdir()
    rc = main(["run", str(SCENARIOS / "flapping_cruise.yaml"), "--out", str(tmp_path / "runs"),
               "--set", "plant.mujoco.timestep_s=0.002", "--set", "plant.mujoco.integrator=RK4",
               "--set", "duration_s=0.1",
               "--set", "evaluation_start_s=0",
               "--set", f"plant.mujoco.allocation.cache_dir={tmp_path / 'maps'}"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "plant.mujoco.timestep_s" in err and "unstable" in err and "Traceback" not in err
    assert not list((tmp_path / "maps").glob("*.npz"))
