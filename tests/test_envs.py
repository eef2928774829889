"""The Gymnasium environment (issues #13.5, #19.4): the rig's own closed loop with a policy in
place of the controller, and the task conventions of fwa_mj.envs.task.

Oracles: Gymnasium's own env_checker; the rig's LADRC-MPC flown through the environment
reproduces `simulate`'s trajectory of the same scenario (the environment is the same loop);
free fall reaches the position bound at the period the kinematics say; the reward equals its
documented formula on the true state and stays within its stated bounds; a policy that ends
the episode at once scores below one that stays alive (and the first version's reward, kept as
QuadraticReward, did the opposite); seeds reseed the scenario's noise.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from typing import Any

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from fwa_mj.control.base import Measurement, Reference  # noqa: E402
from fwa_mj.envs import ENV_IDS, TASKS, FlightEnv  # noqa: E402  (registers the ids)
from fwa_mj.envs.task import (  # noqa: E402
    OBS_SIZE,
    QuadraticReward,
    TrackingReward,
    euler_to_rotmat_batch,
)
from fwa_mj.rotations import euler_to_rotmat  # noqa: E402
from fwa_mj.scenario import load_scenario  # noqa: E402
from fwa_mj.sim import ExitStatus, make_controller, simulate  # noqa: E402

SHORT = {"duration_s": 1.0, "evaluation_start_s": 0.5}


def _make(env_id: str, plant: str, **kw: Any) -> Any:
    if not TASKS[env_id]:
        kw.setdefault("scenario", "paper_spiral")
    return gym.make(env_id, plant=plant, **kw)


@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env_passes_for_every_registered_id(env_id: str, plant: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = _make(env_id, plant)
    assert env.unwrapped.scenario.plant.kind == plant
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []  # bounded float32 spaces: no warning
    env.close()


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_spaces_are_float32_with_finite_bounds_and_readings_inside(env_id: str) -> None:
    env = _make(env_id, "reduced")
    for space in (env.observation_space, env.action_space):
        assert space.dtype == np.float32
        assert np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
    assert env.observation_space.shape == (OBS_SIZE,)
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        obs, *_ = env.step(env.action_space.sample())


def test_the_default_plant_is_the_scenarios_own() -> None:
    assert gym.make("fwa_mj/Hover-v1").unwrapped.scenario.plant.kind == "mujoco"
    assert gym.make("fwa_mj/HoverReduced-v1").unwrapped.scenario.plant.kind == "reduced"
    assert FlightEnv("mujoco_hover").scenario.plant.kind == "mujoco"


def test_the_old_ids_are_gone_with_a_pointer_to_the_new_version() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # Gymnasium's "out of date" note
        with pytest.raises(gym.error.Error, match="v1"):
            gym.make("fwa_mj/Hover-v0")


def _fly_controller(env: FlightEnv, ctrl: Any) -> tuple[np.ndarray, dict[str, Any]]:
    """An episode with the rig's controller as the policy; (n, 3) true positions."""
    _, info = env.reset()
    ps = [info["state"]["p_W"]]
    ctrl.reset(Measurement(**info["measurement"]))
    while True:
        cmd = ctrl.update(info["t"], Measurement(**info["measurement"]),
                          Reference(**info["reference"]))
        _, _, term, trunc, info = env.step(env.action_of(cmd.F_B, cmd.M_B))
        ps.append(info["state"]["p_W"])
        if term or trunc:
            return np.array(ps), info


@pytest.mark.parametrize(("scenario", "plant", "duration"), [
    ("paper_spiral_disturbed", "reduced", 4.0),
    ("paper_spiral_noise", "reduced", 2.0),     # noisy readings: the same seed, the same noise
    ("mujoco_hover", "mujoco", 0.5),
    # the estimator is part of the loop: the env's observation is the KF's / Mahony's output
    ("paper_spiral_imu_mocap", "reduced", 2.0),
    ("mujoco_hover_imu", "mujoco", 0.5),
])
def test_the_rigs_controller_through_the_env_reproduces_simulate(
        scenario: str, plant: str, duration: float) -> None:
    ov = {"plant.kind": plant, "duration_s": duration, "evaluation_start_s": duration / 2}
    sc = load_scenario(scenario, ov)
    res = simulate(sc)
    assert res.status is ExitStatus.COMPLETED
    env = FlightEnv(scenario, plant=plant, overrides=ov)
    p_env, info = _fly_controller(env, make_controller(sc))
    assert "reason" not in info
    assert p_env.shape == (res.n + 1, 3)  # every period, then the state the last one left
    err = np.max(np.abs(p_env[:-1] - res.p_W))
    assert err < 1e-9, err
    assert np.ptp(res.p_W[:, 2]) > 1e-3 or np.ptp(res.p_W[:, 0]) > 1e-3  # it did fly


def test_free_fall_terminates_when_the_kinematics_say() -> None:
    """Zero wrench: z = -g t^2 / 2 (RK4 is exact for constant acceleration); the rig's
    position-error check ends the episode on the first period beyond the bound."""
    bound = 1.0
    env = FlightEnv("paper_altitude_step", overrides={
        "divergence.max_position_error_m": bound, "reference.target_m": [0, 0, 0]})
    env.reset()
    g, ts = env.scenario.aircraft.gravity_mps2, env.scenario.control_period_s
    k_expected = math.floor(math.sqrt(2 * bound / g) / ts) + 1  # first k ts with g t^2/2 > 1
    k, term = 0, False
    while not term and k < 1000:
        _, reward, term, trunc, info = env.step(np.zeros(6))
        k += 1
    assert k == k_expected
    assert "position error" in info["reason"] and not trunc
    assert info["state"]["p_W"][2] == pytest.approx(-0.5 * g * (k * ts) ** 2, abs=1e-9)
    rw = env.reward_fn
    assert rw.penalty(1000) == pytest.approx(1.5 * 1000)  # (alive_bonus + 1) N
    assert -rw.penalty(1000) < reward < -rw.penalty(1000) + rw.bounds[1]
    with pytest.raises(RuntimeError):
        env.step(np.zeros(6))


def _tracking_expected(rw: TrackingReward, s: dict[str, Any], ref: dict[str, Any],
                       a: np.ndarray) -> float:
    d = (np.linalg.norm(s["p_W"] - ref["p_W"]) / rw.position_scale_m
         + np.linalg.norm(s["v_W"] - ref["v_W"]) / rw.velocity_scale_mps)
    return rw.alive_bonus + math.exp(-d) - rw.effort_weight * float(np.mean(a * a))


def test_truncated_at_the_scenarios_duration_and_reward_as_documented() -> None:
    rw = TrackingReward(alive_bonus=0.3, position_scale_m=0.1, velocity_scale_mps=0.5,
                        effort_weight=0.2)
    env = FlightEnv("mujoco_hover", plant="reduced", reward=rw,
                    overrides={"duration_s": 0.3, "evaluation_start_s": 0.1})
    env.reset(seed=3)
    a = np.array([0.1, -0.05, 0.45, 0.01, 0.0, -0.02])
    steps = 0
    while True:
        _, reward, term, trunc, info = env.step(a)
        steps += 1
        assert reward == pytest.approx(_tracking_expected(rw, info["state"], info["reference"],
                                                          a), rel=1e-12)
        np.testing.assert_allclose(info["applied_F_B"], a[:3] * 15.0, rtol=1e-12)
        np.testing.assert_allclose(info["applied_M_B"], a[3:] * 0.5, rtol=1e-12)
        if term or trunc:
            break
    assert (steps, term, trunc) == (30, False, True)
    assert info["t"] == pytest.approx(0.3)


def test_the_first_versions_reward_is_still_there_as_documented() -> None:
    rw = QuadraticReward(position_weight=2.0, velocity_weight=0.5, effort_weight=0.25)
    env = FlightEnv("mujoco_hover", plant="reduced", reward=rw,
                    overrides={"duration_s": 0.1, "evaluation_start_s": 0.05})
    env.reset(seed=3)
    a = np.array([0.1, -0.05, 0.45, 0.01, 0.0, -0.02])
    _, reward, *_, info = env.step(a)
    s, ref = info["state"], info["reference"]
    expect = -(2.0 * np.sum((s["p_W"] - ref["p_W"]) ** 2)
               + 0.5 * np.sum((s["v_W"] - ref["v_W"]) ** 2) + 0.25 * np.sum(a * a))
    assert reward == pytest.approx(expect, rel=1e-12)


def test_tracking_reward_is_bounded_and_positive_per_step() -> None:
    rw = TrackingReward()
    lo, hi = rw.bounds
    assert 0 < lo < hi
    rng = np.random.default_rng(0)
    e_p = rng.normal(0, 1, (5000, 3)) * rng.choice([0.0, 1e-3, 1.0, 1e3], (5000, 1))
    e_v = rng.normal(0, 1, (5000, 3)) * rng.choice([0.0, 1.0, 100.0], (5000, 1))
    a = rng.uniform(-1, 1, (5000, 6)) * rng.choice([0.0, 1.0], (5000, 1))
    e_p[:2], e_v[:2], a[0], a[1] = 0.0, 0.0, 0.0, 0.0  # on the reference, idle
    e_p[2:4], a[2:4] = 1e3, 1.0  # far away at full effort
    r = rw(e_p, e_v, a)
    assert np.all((r >= lo) & (r <= hi))
    assert r.max() == hi and r.min() == pytest.approx(lo)  # both ends are reached
    nan = np.full((1, 3), np.nan)
    assert rw(nan, nan, np.zeros((1, 6)))[0] == rw.alive_bonus  # a lost state tracks nothing
    # and through an environment, with random actions, every non-terminal step
    env = gym.make("fwa_mj/HoverReduced-v1")
    env.reset(seed=1)
    env.action_space.seed(1)
    for _ in range(200):
        _, reward, term, trunc, _ = env.step(env.action_space.sample())
        if term:
            assert reward < 0
            env.reset()
        else:
            assert lo <= reward <= hi


@pytest.mark.parametrize(("kw", "match"), [
    ({"effort_weight": -1.0}, "effort_weight"),
    ({"effort_weight": 0.6}, "below alive_bonus"),
    ({"position_scale_m": 0.0}, "position_scale_m"),
    ({"termination_scale": float("nan")}, "termination_scale"),
])
def test_bad_reward_settings_are_refused(kw: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TrackingReward(**kw)


def _episode_return(env: FlightEnv, action: np.ndarray) -> tuple[float, int, bool]:
    env.reset(seed=0)
    total, n = 0.0, 0
    while True:
        _, r, term, trunc, _ = env.step(action)
        total += r
        n += 1
        if term or trunc:
            return total, n, term


def test_ending_early_never_pays() -> None:
    """Hovering still 0.7 m from the reference (the constant hover action: tracking badly,
    alive) against falling out of the bound at once (no thrust). The tracking reward ranks
    them as it should; the first version's reward ranked them the other way round, which is
    what a learner exploited (issue #19)."""
    ov = {"duration_s": 5.0, "evaluation_start_s": 1.0, "divergence.max_position_error_m": 1.0,
          "reference.target_m": [0.0, 0.7, 1.0], "reference.start_m": [0.0, 0.7, 1.0]}
    hover = np.zeros(6)
    hover[2] = 0.6 * 9.8 / 15.0
    crash = np.zeros(6)
    for reward, crash_wins in ((TrackingReward(), False), (QuadraticReward(), True)):
        env = FlightEnv("mujoco_hover", plant="reduced", overrides=ov, reward=reward)
        r_hold, n_hold, term_hold = _episode_return(env, hover)
        r_crash, n_crash, term_crash = _episode_return(env, crash)
        assert (n_hold, term_hold) == (500, False) and term_crash and n_crash < 60
        assert (r_crash > r_hold) is crash_wins, (type(reward).__name__, r_crash, r_hold)
        if isinstance(reward, TrackingReward):
            assert r_crash < 0 < r_hold
    # and whenever it ends: a terminated episode's return is below zero, a full one's above
    rw = TrackingReward()
    n = 500
    for k in (1, 100, 499):
        assert k * rw.bounds[1] - rw.penalty(n) < 0 < n * rw.bounds[0]


def test_actions_beyond_the_box_are_clipped_like_the_actuators_and_nan_terminates() -> None:
    env = FlightEnv("mujoco_hover", plant="reduced")
    env.reset()
    _, _, term, _, info = env.step(np.array([3.0, -3.0, 0.5, 9.0, 0.0, 0.0]))
    np.testing.assert_allclose(info["applied_F_B"], [15.0, -15.0, 7.5])
    np.testing.assert_allclose(info["applied_M_B"], [0.5, 0.0, 0.0])
    _, _, term, _, info = env.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    assert term and info["reason"] == "non-finite command"
    env.reset()
    _, _, term, _, info = env.step(np.array([np.inf, 0, 0.4, 0, 0, 0]))  # not clipped to 1
    assert term and info["reason"] == "non-finite command"


def test_seeded_resets_reseed_the_noise() -> None:
    env = FlightEnv("paper_spiral_noise", overrides=SHORT)
    first, _ = env.reset()  # the first unseeded reset keeps the scenario's seed
    assert env.unwrapped._seed == env.scenario.seed
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:18], c[:18])
    assert not np.allclose(a[:18], first[:18])
    np.testing.assert_array_equal(a[18:], c[18:])  # the reference does not depend on the seed


def test_observation_is_the_documented_layout_of_the_reading() -> None:
    env = FlightEnv("paper_spiral_noise", overrides=SHORT)
    obs, info = env.reset(seed=2)
    for _ in range(7):
        obs, *_, info = env.step(np.array([0, 0, 0.4, 0, 0, 0]))
    m, ref = info["measurement"], info["reference"]
    np.testing.assert_allclose(obs[0:3], m["p_W"] - ref["p_W"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[3:6], m["v_W"] - ref["v_W"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[6:15], euler_to_rotmat(*m["euler"]).ravel(), atol=1e-7)
    np.testing.assert_allclose(obs[15:18], m["omega_B"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(obs[18:21], ref["a_W"], rtol=1e-6, atol=1e-7)
    assert obs[21] == 1.0
    e = np.random.default_rng(0).uniform(-3, 3, (50, 3))
    np.testing.assert_allclose(euler_to_rotmat_batch(e),
                               np.array([euler_to_rotmat(*x).ravel() for x in e]), atol=1e-15)


def test_missing_readings_are_zeros_with_the_flag_down() -> None:
    env = FlightEnv("mujoco_hover", plant="reduced", overrides={
        "faults.dropout_start_s": 0.05, "faults.dropout_duration_s": 0.05,
        "faults.dropout_mode": "missing"})
    obs, _ = env.reset()
    flags = [obs[21]]
    for _ in range(12):
        obs, *_ = env.step(np.array([0, 0, 0.392, 0, 0, 0]))
        assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
        if obs[21] == 0:
            assert np.all(obs[:18] == 0)
        flags.append(obs[21])
    assert flags == [1.0] * 5 + [0.0] * 5 + [1.0] * 3


def test_importing_fwa_mj_does_not_import_gymnasium() -> None:
    code = ("import sys, fwa_mj, fwa_mj.sim, fwa_mj.cli; "
            "assert 'gymnasium' not in sys.modules, 'gymnasium imported'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr


def test_docs_observation_table_is_the_code_layout() -> None:
    """docs/rl.md's observation table lists OBSERVATION_LAYOUT's blocks, in order, with
    their index ranges and units."""
    from pathlib import Path

    from fwa_mj.envs.task import OBSERVATION_LAYOUT

    doc = (Path(__file__).resolve().parent.parent / "docs" / "rl.md").read_text()
    rows = [line.split("|")[1:4] for line in doc.splitlines()
            if line.startswith("| ") and "`: " in line and line.split("|")[1].strip()[0].isdigit()]
    start = 0
    assert len(rows) == len(OBSERVATION_LAYOUT)
    for (idx, what, unit), (name, size, u, _) in zip(rows, OBSERVATION_LAYOUT, strict=True):
        span = f"{start}-{start + size - 1}" if size > 1 else f"{start}"
        assert (idx.strip(), what.strip().split("`")[1], unit.strip()) == (span, name, u)
        start += size
