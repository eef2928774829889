"""The Gymnasium environment (issue #13.5): the rig's own closed loop with a policy in place of
the controller.

Oracles: Gymnasium's own env_checker; the rig's LADRC-MPC flown through the environment
reproduces `simulate`'s trajectory of the same scenario (the environment is the same loop);
free fall reaches the position bound at the period the kinematics say; the reward equals its
documented formula on the true state; seeds reseed the scenario's noise.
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
from fwa_mj.envs import ENV_SCENARIOS, FlightEnv  # noqa: E402  (registers the ids)
from fwa_mj.scenario import load_scenario  # noqa: E402
from fwa_mj.sim import ExitStatus, make_controller, simulate  # noqa: E402

SHORT = {"duration_s": 1.0, "evaluation_start_s": 0.5}


def _make(env_id: str, plant: str, **kw: Any) -> Any:
    if ENV_SCENARIOS[env_id] is None:
        kw.setdefault("scenario", "paper_spiral")
    return gym.make(env_id, plant=plant, **kw)


@pytest.mark.parametrize("plant", ["reduced", "mujoco"])
@pytest.mark.parametrize("env_id", sorted(ENV_SCENARIOS))
def test_check_env_passes_for_every_registered_id(env_id: str, plant: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = _make(env_id, plant)
    assert env.unwrapped.scenario.plant.kind == plant
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # the only warnings allowed: the honest unbounded observation space
    others = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert others == []
    env.close()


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
    assert reward < -env.termination_penalty
    with pytest.raises(RuntimeError):
        env.step(np.zeros(6))


def test_truncated_at_the_scenarios_duration_and_reward_as_documented() -> None:
    env = FlightEnv("mujoco_hover", overrides={"duration_s": 0.3, "evaluation_start_s": 0.1},
                    position_weight=2.0, velocity_weight=0.5, effort_weight=0.25)
    env.reset(seed=3)
    a = np.array([0.1, -0.05, 0.45, 0.01, 0.0, -0.02])
    steps = 0
    while True:
        _, reward, term, trunc, info = env.step(a)
        steps += 1
        s, ref = info["state"], info["reference"]
        expect = -(2.0 * np.sum((s["p_W"] - ref["p_W"]) ** 2)
                   + 0.5 * np.sum((s["v_W"] - ref["v_W"]) ** 2) + 0.25 * np.sum(a * a))
        assert reward == pytest.approx(expect, rel=1e-12)
        np.testing.assert_allclose(info["applied_F_B"], a[:3] * 15.0, rtol=1e-12)
        np.testing.assert_allclose(info["applied_M_B"], a[3:] * 0.5, rtol=1e-12)
        if term or trunc:
            break
    assert (steps, term, trunc) == (30, False, True)
    assert info["t"] == pytest.approx(0.3)


def test_actions_beyond_the_box_are_clipped_like_the_actuators_and_nan_terminates() -> None:
    env = FlightEnv("mujoco_hover")
    env.reset()
    _, _, term, _, info = env.step(np.array([3.0, -3.0, 0.5, 9.0, 0.0, 0.0]))
    np.testing.assert_allclose(info["applied_F_B"], [15.0, -15.0, 7.5])
    np.testing.assert_allclose(info["applied_M_B"], [0.5, 0.0, 0.0])
    _, _, term, _, info = env.step(np.array([np.nan, 0, 0, 0, 0, 0]))
    assert term and info["reason"] == "non-finite command"


def test_seeded_resets_reseed_the_noise() -> None:
    env = FlightEnv("paper_spiral_noise", overrides=SHORT)
    first, _ = env.reset()  # the first unseeded reset keeps the scenario's seed
    assert env.unwrapped._seed == env.scenario.seed
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[:12], c[:12])
    assert not np.allclose(a[:12], first[:12])
    np.testing.assert_array_equal(a[12:], c[12:])  # the reference does not depend on the seed


def test_missing_readings_are_zeros_with_the_flag_down() -> None:
    env = FlightEnv("mujoco_hover", overrides={
        "faults.dropout_start_s": 0.05, "faults.dropout_duration_s": 0.05,
        "faults.dropout_mode": "missing"})
    obs, _ = env.reset()
    flags = [obs[18]]
    for _ in range(12):
        obs, *_ = env.step(np.array([0, 0, 0.392, 0, 0, 0]))
        assert np.all(np.isfinite(obs))
        flags.append(obs[18])
    assert flags == [1.0] * 5 + [0.0] * 5 + [1.0] * 3


def test_bad_weights_are_refused() -> None:
    with pytest.raises(ValueError, match="effort_weight"):
        FlightEnv("mujoco_hover", effort_weight=-1.0)


def test_importing_fwa_mj_does_not_import_gymnasium() -> None:
    code = ("import sys, fwa_mj, fwa_mj.sim, fwa_mj.cli; "
            "assert 'gymnasium' not in sys.modules, 'gymnasium imported'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
