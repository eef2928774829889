"""The actuation metrics (docs/design.md §12) against analytic oracles: a forced sinusoid whose
share of time at a bound is known, a square wave through the real tail servos whose share of
time at the rate limit is known, and a held beat whose drive power equals the joint damping's
dissipation (energy balance); and the metrics of a run that ends early."""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from fwa_mj import compute_metrics, load_scenario, simulate
from fwa_mj.plants.mujoco.config import MujocoPlantConfig, physics_step
from fwa_mj.plants.mujoco.metrics import ACTUATORS, actuation, bank

DEG = math.pi / 180.0


def _fake_run(sc: Any, t: np.ndarray, act: dict[str, Any], roll: np.ndarray | None = None
              ) -> Any:
    euler = np.zeros((t.size, 3))
    if roll is not None:
        euler[:, 0] = roll
    return SimpleNamespace(scenario=sc, t=t, euler=euler, extra={"actuators": act})


def test_saturation_share_of_a_clipped_sinusoid_is_the_arcsine_law() -> None:
    """f_cmd = clip(6 + 4 sin(2 pi t / T), 3, 9): at a bound while |sin| >= 3/4, a share of
    1 - (2/pi) asin(3/4) of the time; a residual of known RMS; no rate limit (null)."""
    sc = load_scenario("flapping_cruise")
    n = 20_000
    t = np.arange(n) * 1e-3  # 20 whole periods of T = 1 s
    f = np.clip(6.0 + 4.0 * np.sin(2 * np.pi * t), 3.0, 9.0)
    cmd = np.zeros((n, 5))
    cmd[:, 0] = f
    cmd[:, 1:3] = 30 * DEG
    resid = np.zeros((n, 6))
    resid[:, 2] = 2.0 * np.sin(2 * np.pi * t)  # RMS 2 / sqrt(2)
    act = {"names": ("frequency", "amplitude_left", "amplitude_right", "elevator", "rudder"),
           "units": ("Hz",) + ("rad",) * 4,
           "lower": np.array([3.0, 5 * DEG, 5 * DEG, -30 * DEG, -30 * DEG]),
           "upper": np.array([9.0, 60 * DEG, 60 * DEG, 30 * DEG, 30 * DEG]),
           "command": cmd, "achieved": cmd.copy(), "rate_limited": np.full((n, 5), np.nan),
           "residual": resid, "wing_power_W": np.ones((n, 2))}
    m = actuation(_fake_run(sc, t, act), np.ones(n, dtype=bool))
    assert m is not None
    expected = 1.0 - 2.0 / math.pi * math.asin(0.75)
    assert m["saturation_fraction"]["frequency"] == pytest.approx(expected, abs=2e-3)
    assert m["saturation_fraction"]["amplitude_left"] == 0.0
    assert m["saturation_fraction"]["elevator"] == 0.0
    assert m["saturation_max_actuator"] == "frequency"
    assert m["saturation_fraction"]["force_x"] is None  # no motors in this mode
    assert set(m["saturation_fraction"]) == set(ACTUATORS) == set(m["rate_limit_fraction"])
    assert m["rate_limit_fraction"]["frequency"] is None
    assert m["rate_limit_max_fraction"] is None
    assert m["residual_rms"]["Fz"] == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-6)
    assert m["residual_force_rms_N"] == pytest.approx(2.0 / math.sqrt(2.0), rel=1e-6)
    assert m["tail_deflection_rms_deg"] == {"elevator": 0.0, "rudder": 0.0}
    # rows not flown (NaN, a diverged run's last row) are left out, not counted
    cmd[-5000:] = np.nan
    m2 = actuation(_fake_run(sc, t, act), np.ones(n, dtype=bool))
    assert m2 is not None
    assert m2["saturation_fraction"]["frequency"] == pytest.approx(expected, abs=3e-3)


def test_coordinated_bank_of_a_circle_and_the_bank_statistics() -> None:
    sc = load_scenario("flapping_turn")  # r = 10 m, w = +0.5 rad/s: 5 m/s turning left
    ref = sc.reference
    V, r, g = ref.radius_m * ref.omega_radps, ref.radius_m, sc.aircraft.gravity_mps2
    t = np.arange(1000) * 0.01
    roll = np.full(t.size, -0.2)
    roll[::2] = -0.4
    b = bank(_fake_run(sc, t, {}, roll), np.ones(t.size, dtype=bool))
    assert b["coordinated_bank_deg"] == pytest.approx(-math.degrees(math.atan(V * V / (g * r))),
                                                      rel=1e-12)
    assert b["coordinated_bank_deg"] == pytest.approx(-14.3, abs=0.05)  # README's figure
    assert b["bank_mean_deg"] == pytest.approx(math.degrees(-0.3), rel=1e-12)
    assert b["bank_rms_deg"] == pytest.approx(math.degrees(math.sqrt((0.04 + 0.16) / 2)),
                                              rel=1e-12)
    # a step reference has no turn
    hover = load_scenario("paper_altitude_step")
    assert bank(_fake_run(hover, t, {}, roll), np.ones(t.size, bool))[
        "coordinated_bank_deg"] is None


@dataclass
class _Out:
    settings: np.ndarray
    achievable: np.ndarray
    residual: np.ndarray
    airspeed_mps: float
    iterations: int = 0
    solve_s: float = 0.0


class _SquareWave:
    """An allocator that ignores the demand: elevator +-10 deg and rudder +-30 deg (its
    bound), switching every `half_s`; the drive at its nominal settings."""

    def __init__(self, nominal: np.ndarray, half_s: float, ts: float):
        self.u0, self.half, self.ts, self.k = nominal, half_s, ts, 0
        self.map = SimpleNamespace(air_data=lambda v: (0.0, 0.0, 0.0),
                                   wrench=lambda V, u, alpha=0.0, beta=0.0: np.zeros(6))

    def allocate(self, demand: np.ndarray, v_air_B: np.ndarray, u_prev: np.ndarray) -> _Out:
        sign = 1.0 if int(round(self.k * self.ts / self.half, 9)) % 2 == 0 else -1.0
        self.k += 1
        u = self.u0.copy()
        u[3], u[4] = sign * 10 * DEG, sign * 30 * DEG
        return _Out(u, np.zeros(6), np.asarray(demand, float).copy(), 0.0)


def test_rate_limit_share_of_a_square_wave_through_the_tail_servos() -> None:
    """A 20 deg elevator switch at 300 deg/s spends 1/15 s at the rate limit (66 whole steps of
    0.3 deg at the default 1 ms), a 60 deg rudder switch 0.2 s (200 steps); switching every
    0.25 s: shares 0.264 (0.267 in continuous time) and 0.8 of the time, the rudder's command
    at its bound all the time."""
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    sc = load_scenario("flapping_cruise", {  # a wrench controller: the allocator is asked
        "controller.kind": "ladrc_mpc",
        "duration_s": 1.25, "evaluation_start_s": 0.25, "plant.mujoco.wind.terms": [],
        "divergence.max_position_error_m": 1e6, "divergence.max_tilt_deg": 180.0,
        "divergence.max_rate_radps": 1e6})
    plant = MujocoPlant(sc, wind_tunnel=True)
    act = plant.actuation
    act.allocator = _SquareWave(act.nominal(), 0.25, sc.control_period_s)  # type: ignore
    res = simulate(sc, plant=plant)
    assert res.n == 125
    m = compute_metrics(res)["actuation"]
    rate_s = sc.plant.mujoco.tail.rate_degps
    dmax = rate_s * physics_step(sc.plant.mujoco)
    steps_per_half = 0.25 / physics_step(sc.plant.mujoco)
    assert m["rate_limit_fraction"]["elevator"] == pytest.approx(
        math.floor(20.0 / dmax) / steps_per_half, abs=1e-9)
    # and the whole steps are the continuous share to within one step of the half period
    assert m["rate_limit_fraction"]["elevator"] == pytest.approx(4 * 10 / (rate_s * 0.5),
                                                                 abs=1.0 / steps_per_half)
    assert m["rate_limit_fraction"]["rudder"] == pytest.approx(
        math.floor(60.0 / dmax) / steps_per_half, abs=1e-9)
    assert m["saturation_fraction"]["rudder"] == 1.0
    assert m["saturation_fraction"]["elevator"] == 0.0
    assert m["rate_limit_max_actuator"] == "rudder"
    # the recorded hinge angles follow: the elevator reaches +-10 deg within each half period
    ach = res.extra["actuators"]["achieved"]
    k_end = [int(round((0.25 * j + 0.24) / 0.01)) for j in range(1, 5)]
    assert np.allclose(np.abs(ach[k_end, 3]), 10 * DEG, atol=1 * DEG)


def _held_power(damping: float, timestep_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per period over 11 whole beats (2 s at 5.5 Hz, after 0.5 s): the wrench-mode wing
    power (the servo work booked per physics step over the period, over its length) and the
    joints' dissipation c (q_f'^2 + q_p'^2) per wing sampled at the period's end; no air, no
    gravity, the fuselage 1e6 times heavier (held by its own inertia: pinning it by
    resetting its state every step would throw the wings' energy away), damping c on the four
    wing joints."""
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    sc = load_scenario("mujoco_hover", {
        "plant.mujoco.aero.wings": False, "plant.mujoco.aero.fuselage": False,
        "plant.mujoco.aero.tail": False, "plant.mujoco.timestep_s": timestep_s})
    plant = MujocoPlant(sc)
    m = plant.model
    fus = m.body("fuselage").id
    m.body_mass[fus] *= 1e6
    m.body_inertia[fus] *= 1e6
    m.opt.gravity[:] = 0.0
    dadr = {n: plant._joint_dadr[n] for n in plant._joint_qadr}
    m.dof_damping[list(dadr.values())] = damping
    m.dof_frictionloss[list(dadr.values())] = 0.0
    drive, dissipated = [], []
    zero = np.zeros(3)
    for k in range(250):
        plant.step(k * sc.control_period_s, zero, zero)
        if k < 50:
            continue
        drive.append(plant.actuation.power_W())
        v = plant.data.qvel
        dissipated.append([damping * (v[dadr["flap_left"]] ** 2 + v[dadr["pitch_left"]] ** 2),
                           damping * (v[dadr["flap_right"]] ** 2
                                      + v[dadr["pitch_right"]] ** 2)])
    return np.array(drive), np.array(dissipated)


@pytest.mark.slow
@pytest.mark.parametrize("timestep_s", [1.25e-4, None])
def test_held_beat_drive_power_equals_the_joint_damping_dissipation(
        timestep_s: float | None) -> None:
    """Energy balance over whole beats, no air: the wing's energy returns to its value every
    beat, so the drive's mean power is the joints' mean dissipation c q'^2 (sampled at 200
    phases of 11 beats), and undamped wings take no mean power. The wrench mode books the servo
    work per step as the flapping mode does (actuation.servos._book_work), so this holds at the
    shipped step (None) as at 0.125 ms: the damping's share within 1 % of its
    dissipation, the undamped mean within 0.5 % of the mean |power|. (At 0.5 ms the two are
    1.6 % apart, measured; there the oracle itself is not exact: the dissipation sampled at
    the steps' ends leaves out the rate's bending within a step, about dt^2 (kp / I) / 6 =
    0.5 % of q'^2. The instantaneous sample the wrench mode reported before, torque times
    rate at the step's middle, was +1.7 % high at 0.25 ms on mujoco_hover.)"""
    step = timestep_s if timestep_s is not None else physics_step(MujocoPlantConfig())
    drive, dissipated = _held_power(0.002, step)
    drive0, _ = _held_power(0.0, step)
    assert dissipated.mean() > 0.5  # a real load: watts, not noise
    assert np.allclose(drive.mean(axis=0) - drive0.mean(axis=0), dissipated.mean(axis=0),
                       rtol=0.01)
    assert np.abs(drive0.mean(axis=0)).max() < 0.005 * np.abs(drive0).mean()
    # the periods are not the dissipation one by one: the reactive power is large
    assert np.abs(drive - dissipated).max() > 5 * dissipated.mean()


@pytest.mark.slow
def test_metrics_of_a_diverging_flapping_run_count_only_what_flew() -> None:
    """A flapping run stopped by a tight position bound (diverged); its actuation metrics
    are over the periods flown (the last row, never flown, is left out) and finite."""
    sc = load_scenario("flapping_cruise", {  # the allocator's run: it has a residual
        "controller.kind": "ladrc_mpc",
        "duration_s": 3.0, "evaluation_start_s": 0.1,
        "divergence.max_position_error_m": 0.1})
    res = simulate(sc)
    assert res.status.value == "diverged"
    act = res.extra["actuators"]
    assert np.all(np.isnan(act["command"][-1]))  # the period the divergence was found in
    m = compute_metrics(res)["actuation"]
    flown = (res.t >= 0.1) & np.all(np.isfinite(act["command"]), axis=1)
    assert flown.sum() == res.n - 1 - round(0.1 / sc.control_period_s) > 10
    f, lo, hi = act["command"][flown, 0], act["lower"][0], act["upper"][0]
    tol = 1e-3 * (hi - lo) / 2
    assert m["saturation_fraction"]["frequency"] == pytest.approx(
        float(np.mean((f <= lo + tol) | (f >= hi - tol))), abs=1e-12)
    for key in ("residual_force_rms_N", "bank_mean_deg", "bank_rms_deg"):
        assert m[key] is not None and math.isfinite(m[key])
    assert m["mean_power_W"]["wing_left"] > 0


class _FixedSettings:
    """An allocator that ignores the demand and commands fixed settings."""

    def __init__(self, u: np.ndarray):
        self.u = np.asarray(u, float)
        self.map = SimpleNamespace(air_data=lambda v: (0.0, 0.0, 0.0),
                                   wrench=lambda V, u, alpha=0.0, beta=0.0: np.zeros(6))

    def allocate(self, demand: np.ndarray, v_air_B: np.ndarray, u_prev: np.ndarray) -> _Out:
        return _Out(self.u.copy(), np.zeros(6), np.asarray(demand, float).copy(), 0.0)


def _drive_at(u: np.ndarray, torque_limit_Nm: float, monkeypatch: pytest.MonkeyPatch
              ) -> tuple[Any, np.ndarray, Any]:
    """A 1 s free flight of the flapping plant (implicitfast) with the settings fixed at u,
    stepped one physics step at a time; (run, (n_steps, 2) whether MuJoCo's force of the
    left and right flap servo over each step was at +-limit, scenario). With implicitfast
    mj_step computes the actuator forces once, at the step's start, and leaves them in
    data.actuator_force: an oracle independent of the drive kernel's own count."""
    import mujoco

    from fwa_mj.plants.mujoco.plant import MujocoPlant

    sc = load_scenario("flapping_cruise", {  # a wrench controller: the allocator is asked
        "controller.kind": "ladrc_mpc",
        "duration_s": 1.0, "evaluation_start_s": 0.2, "plant.mujoco.wind.terms": [],
        "plant.mujoco.integrator": "implicitfast",
        "plant.mujoco.flapping_drive.torque_limit_Nm": torque_limit_Nm,
        "divergence.max_position_error_m": 1e6, "divergence.max_tilt_deg": 180.0,
        "divergence.max_rate_radps": 1e6})
    plant = MujocoPlant(sc, wind_tunnel=True)
    act = plant.actuation
    act.allocator = _FixedSettings(u)  # type: ignore[assignment]
    ids = [plant.model.actuator(f"flap_{s}_servo").id for s in ("left", "right")]
    lim = plant.model.actuator_forcerange[ids, 1]
    assert np.allclose(lim, torque_limit_Nm)
    hits: list[np.ndarray] = []
    step = mujoco.mj_step

    def watched(m: Any, d: Any, nstep: int = 1) -> None:
        for _ in range(nstep):  # a period's steps one at a time, so we can watch each
            step(m, d)
            hits.append(np.abs(d.actuator_force[ids]) >= lim * (1 - 1e-12))

    monkeypatch.setattr(mujoco, "mj_step", watched)
    res = simulate(sc, plant=plant)
    return res, np.array(hits, dtype=float), sc


def test_drive_torque_limit_share_is_the_share_of_steps_mujoco_clamps(monkeypatch) -> None:
    """The drive at its upper bounds, 9 Hz and 60 deg: the wings' inertial torque alone peaks
    near 6.7 N m (docs/design.md §12), above the shipped 6 N m limit, and the air adds to it:
    the flap servos are at their limit most of the time (98 %, measured), with the few steps
    in between inside each beat. The per-period share each hinge spent there is MuJoCo's own
    clamped force counted step by step, exactly, and the metric is its mean over the window;
    with a 100 N m limit the drive never reaches it."""
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation

    _, up = FlappingActuation(load_scenario("flapping_cruise"), None).bounds()
    u = np.array([up[0], up[1], up[2], 0.0, 0.0])
    res, hits, sc = _drive_at(u, 6.0, monkeypatch)
    n_sub = round(sc.control_period_s / physics_step(sc.plant.mujoco))
    assert hits.shape == (res.n * n_sub, 2)
    per_period = hits.reshape(res.n, n_sub, 2).mean(axis=1)
    got = res.extra["actuators"]["torque_limited"]
    assert np.array_equal(got, per_period)
    m = compute_metrics(res)["actuation"]
    win = res.t >= sc.evaluation_start_s
    for i, side in enumerate(("flap_left", "flap_right")):
        assert m["torque_limit_fraction"][side] == pytest.approx(per_period[win, i].mean(),
                                                                 abs=1e-12)
        assert 0.5 < m["torque_limit_fraction"][side] < 1.0  # hit, but not on every step
    assert m["torque_limit_max_actuator"] in ("flap_left", "flap_right")
    res_free, hits_free, _ = _drive_at(u, 100.0, monkeypatch)
    assert not hits_free.any()
    assert compute_metrics(res_free)["actuation"]["torque_limit_fraction"] == {
        "flap_left": 0.0, "flap_right": 0.0}


def test_wrench_mode_has_no_drive_torque_limit() -> None:
    """The schedule's servos in wrench mode have no forcerange: the share is null."""
    res = simulate(load_scenario("mujoco_hover", {"duration_s": 1.0,
                                                  "evaluation_start_s": 0.2}))
    m = compute_metrics(res)["actuation"]
    assert np.all(np.isnan(res.extra["actuators"]["torque_limited"]))
    assert m["torque_limit_fraction"] == {"flap_left": None, "flap_right": None}
    assert m["torque_limit_max_fraction"] is None and m["torque_limit_max_actuator"] is None
