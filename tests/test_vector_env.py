"""The batched environment (fwa_mj.envs.FlightVectorEnv) and the tasks' randomisation.

Oracles: the single environment (FlightEnv, the rig's own closed loop) flying the same sweep
samples with the same feedback law gives the same observations, rewards and endings; the
sweep's own sampler (fwa_mj.sweep) gives the same episode scenarios; Gymnasium's documented
auto-reset semantics (NEXT_STEP, SAME_STEP, DISABLED).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.vector import AutoresetMode  # noqa: E402
from toolmod import load_tool  # noqa: E402

from fwa_mj.config import resolved_aircraft  # noqa: E402
from fwa_mj.envs import FlightEnv, FlightVectorEnv, Randomisation  # noqa: E402
from fwa_mj.schema import ConfigError  # noqa: E402
from fwa_mj.sweep import load_sweep, sample_scenario  # noqa: E402
from fwa_mj.sweep.study import MAX_SAMPLES  # noqa: E402

TASK = "hover_randomised"
hold = load_tool("bench_vector_env").hold_policy


def _short(duration: float) -> dict[str, Any]:
    return {"duration_s": duration, "evaluation_start_s": duration / 2}


# ------------------------------------------------------------------ against the single env


def test_the_batch_flies_the_single_envs_episodes() -> None:
    """Samples 0-2 of the hover task (random start, mass, inertia, wind, noise), each env
    closing its own loop with the same PD law: 200 periods agree to float32 rounding of the
    observation (the noise and the references are the rig's, drawn alike)."""
    n = 3
    vec = FlightVectorEnv(n, randomisation=TASK, plant="reduced", overrides=_short(2.0))
    obs_v, info_v = vec.reset(seed=0, options={"sample": np.arange(n)})
    singles = [FlightEnv(randomisation=TASK, plant="reduced", overrides=_short(2.0))
               for _ in range(n)]
    obs_s = np.array([s.reset(options={"sample": i})[0] for i, s in enumerate(singles)])
    np.testing.assert_array_equal(obs_v, obs_s)
    assert info_v["sample"].tolist() == [0, 1, 2]
    for k in range(200):
        out_v = vec.step(hold(obs_v))
        outs = [s.step(hold(obs_s[i:i + 1])[0]) for i, s in enumerate(singles)]
        obs_v, obs_s = out_v[0], np.array([o[0] for o in outs])
        np.testing.assert_allclose(obs_v, obs_s, atol=2e-5)
        np.testing.assert_allclose(out_v[1], [o[1] for o in outs], atol=1e-5)
        assert out_v[2].tolist() == [o[2] for o in outs], k
        assert out_v[3].tolist() == [o[3] for o in outs], k
    assert out_v[3].all() and not out_v[2].any()  # all three flew their 2 s
    for i, s in enumerate(singles):
        st = s._loop.next_state
        assert np.max(np.abs(st.p_W - vec.state(i).p_W)) < 1e-9


def test_terminations_and_their_reasons_match_the_single_env() -> None:
    """Free fall out of a 0.5 m bound, a NaN action, and a start beyond the bound."""
    ov = {"divergence.max_position_error_m": 0.5, **_short(2.0)}
    vec = FlightVectorEnv(3, scenario="mujoco_hover", plant="reduced", overrides=ov)
    vec.reset(seed=1)
    single = FlightEnv("mujoco_hover", plant="reduced", overrides=ov)
    single.reset(seed=int(vec._seed[0]))
    a = np.zeros((3, 6), dtype=np.float32)
    a[1, 0] = np.nan
    a[2, 2] = 0.392
    _, r, term, trunc, info = vec.step(a)
    _, r1, t1, _, i1 = single.step(a[0])
    assert term.tolist() == [False, True, False] and info["reason"][1] == "non-finite command"
    nan_env = FlightEnv("mujoco_hover", plant="reduced", overrides=ov)
    nan_env.reset(seed=int(vec._seed[1]))
    _, r_nan, t_nan, _, i_nan = nan_env.step(a[1])
    assert t_nan and i_nan["reason"] == "non-finite command"
    assert r[1] == pytest.approx(r_nan, abs=1e-9)
    while not term[0]:
        _, r, term, trunc, info = vec.step(a)
        _, r1, t1, _, i1 = single.step(a[0])
        assert t1 == term[0]
    assert info["reason"][0] == i1["reason"] and "position error" in i1["reason"]
    assert r[0] == pytest.approx(r1, abs=1e-9) and r[0] < 0
    assert not term[2]  # the hovering one flies on
    # a start beyond the bound ends at the first step, unflown, as the rig's verdict does
    far = FlightVectorEnv(1, scenario="mujoco_hover", plant="reduced",
                          overrides={**ov, "initial.position_m": [0, 0, 2.0]})
    far.reset(seed=0)
    _, _, t, _, inf = far.step(np.zeros((1, 6)))
    assert t[0] and "position error" in inf["reason"][0]
    assert far.state(0).p_W[2] == 2.0


# ------------------------------------------------------------------ auto-reset semantics


def _episode_ends(mode: AutoresetMode) -> tuple[FlightVectorEnv, tuple]:
    vec = FlightVectorEnv(2, randomisation=TASK, plant="reduced", overrides=_short(0.05),
                          autoreset_mode=mode)
    first, info0 = vec.reset(seed=5)
    a = hold(first)
    for _ in range(4):
        out = vec.step(a)
        assert not (out[2].any() or out[3].any())
    return vec, (first, info0, vec.step(a))  # the fifth period ends both episodes


def test_next_step_autoreset() -> None:
    vec, (_, info0, (obs, _, term, trunc, info)) = _episode_ends(AutoresetMode.NEXT_STEP)
    assert vec.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert trunc.all() and not term.any() and info["t"].tolist() == [0.05, 0.05]
    # the next step starts new episodes, ignoring its action (a NaN would terminate)
    obs2, r2, term2, trunc2, info2 = vec.step(np.full((2, 6), np.nan))
    assert r2.tolist() == [0.0, 0.0] and not (term2.any() or trunc2.any())
    assert info2["t"].tolist() == [0.0, 0.0]
    assert not np.array_equal(info2["sample"], info0["sample"])  # fresh training samples
    assert (info2["sample"] >= 20).all()  # never the held-out ones
    assert vec.observation_space.contains(obs2)
    _, _, term3, _, _ = vec.step(hold(obs2))  # and they fly on
    assert not term3.any()


def test_same_step_autoreset() -> None:
    vec, (_, info0, (obs, _, term, trunc, info)) = _episode_ends(AutoresetMode.SAME_STEP)
    assert trunc.all() and info["_final_obs"].all()
    assert info["t"].tolist() == [0.0, 0.0]  # already the next episodes
    assert not np.array_equal(info["sample"], info0["sample"])
    final = np.stack(info["final_obs"])
    assert not np.array_equal(final, obs)
    assert info["final_info"]["t"].tolist() == [0.05, 0.05]
    # the final observation is what NEXT_STEP returns on the ending step
    _, (_, _, (obs_next, *_)) = _episode_ends(AutoresetMode.NEXT_STEP)
    np.testing.assert_array_equal(final, obs_next)


def test_disabled_autoreset_and_partial_resets() -> None:
    vec, (_, info0, (obs, _, _, trunc, _)) = _episode_ends(AutoresetMode.DISABLED)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(hold(obs))
    obs2, info2 = vec.reset(options={"reset_mask": np.array([True, False]),
                                     "sample": np.array([7, -1])})
    assert info2["t"].tolist() == [0.0, 0.05] and info2["sample"][0] == 7
    np.testing.assert_array_equal(obs2[1], obs[1])


def test_make_vec_gives_the_batched_env_and_spaces_are_float32() -> None:
    import fwa_mj.envs  # noqa: F401

    vec = gym.make_vec("fwa_mj/HoverReduced-v1", num_envs=8)
    assert isinstance(vec.unwrapped, FlightVectorEnv) and vec.num_envs == 8
    for space in (vec.single_observation_space, vec.single_action_space):
        assert space.dtype == np.float32 and np.all(np.isfinite(space.low))
        assert np.all(np.isfinite(space.high))
    obs, _ = vec.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (8, 22)
    assert vec.observation_space.contains(obs)
    a, b = vec.reset(seed=3)[0], vec.reset(seed=3)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, vec.reset(seed=4)[0])


def test_the_batched_env_refuses_what_it_cannot_fly() -> None:
    with pytest.raises(ValueError, match="plant.kind.*plant='reduced'"):
        FlightVectorEnv(2, randomisation=TASK)  # the task's own plant is the MuJoCo one
    with pytest.raises(ValueError, match="faults.actuator_delay_periods"):
        FlightVectorEnv(2, scenario="paper_altitude_step",
                        overrides={"faults.actuator_delay_periods": 2})
    with pytest.raises(ValueError, match="estimator.kind"):
        FlightVectorEnv(2, scenario="paper_spiral_imu_mocap")


# ------------------------------------------------------------------ randomisation


def test_episodes_are_the_sweeps_samples() -> None:
    """Episode i is sample i of the sweep file, as `fwa-mj sweep` would fly it."""
    rnd = Randomisation.load(TASK, plant="reduced")
    study = load_sweep(rnd.study.path, plant="reduced")
    assert rnd.held_out == study.config.samples == 20
    for i in (0, 7, 19):
        assert rnd.episode(i)[0] == sample_scenario(study, i)


def test_randomisation_varies_what_it_says() -> None:
    """Each parameter reaches the flight: the start state, the plant's mass and inertia, the
    wind and the noise sigmas of the episode differ between episodes, within the file's
    ranges, and the same seed gives the same episode."""
    env = FlightEnv(randomisation=TASK, plant="reduced")
    seen: dict[str, list[float]] = {}
    for seed in range(30):
        _, info = env.reset(seed=seed)
        v, sc = info["parameters"], env.episode_scenario
        np.testing.assert_allclose(info["state"]["p_W"], [v["x0_m"], v["y0_m"], v["z0_m"]])
        np.testing.assert_allclose(info["state"]["v_W"],
                                   [v["vx0_mps"], v["vy0_mps"], v["vz0_mps"]])
        assert resolved_aircraft(sc).mass_kg == pytest.approx(0.6 * v["plant.mass_scale"])
        assert resolved_aircraft(sc).inertia_kgm2[2] == pytest.approx(
            0.03 * v["plant.inertia_scale"])
        assert sc.wind.terms[0].value == pytest.approx(
            (v["wind_x_mps"], v["wind_y_mps"], v["wind_z_mps"]))
        assert sc.noise.position_sigma_m == pytest.approx((v["noise.position_sigma_m"],) * 3)
        assert info["sample"] >= 20
        for k, x in v.items():
            seen.setdefault(k, []).append(x)
    ranges = {p.name: (p.spec.low, p.spec.high) for p in env.randomisation.study.params}
    assert set(seen) == set(ranges) and len(seen) == 21
    for k, xs in seen.items():
        lo, hi = ranges[k]
        assert lo <= min(xs) and max(xs) <= hi
        assert max(xs) - min(xs) > 0.5 * (hi - lo), k  # 30 draws spread over the range
    o1, i1 = env.reset(seed=11)
    o2, i2 = env.reset(seed=11)
    np.testing.assert_array_equal(o1, o2)
    assert i1["parameters"] == i2["parameters"] and i1["seed"] == i2["seed"]
    o3, i3 = env.reset(seed=12)
    assert i3["parameters"] != i1["parameters"] and not np.array_equal(o1, o3)


def test_a_bare_parameter_list_and_the_sweeps_error_messages() -> None:
    env = FlightEnv("paper_altitude_step", randomisation=[
        {"kind": "normal", "key": "plant.mass_scale", "mean": 1.0, "std": 0.1,
         "clip_low": 0.5}])
    masses = {env.reset(seed=s)[1]["parameters"]["plant.mass_scale"] for s in range(5)}
    assert len(masses) == 5
    with pytest.raises(ConfigError, match="did you mean 'plant.mass_scale'"):
        FlightEnv("paper_altitude_step", randomisation=[
            {"kind": "uniform", "key": "plant.mass_scal", "low": 0.9, "high": 1.1}])
    with pytest.raises(ConfigError, match="grid"):
        FlightEnv("paper_altitude_step", randomisation={"parameters": [
            {"kind": "grid", "key": "plant.mass_scale", "values": [0.9, 1.1]}]})
    with pytest.raises(ConfigError, match="needs scenario="):
        FlightEnv(randomisation=[{"kind": "uniform", "key": "seed", "low": 0, "high": 1}])


def test_training_draws_skip_the_held_out_samples() -> None:
    rnd = Randomisation.load(TASK, plant="reduced")
    draws = [rnd.draw(np.random.default_rng(s)) for s in range(2000)]
    assert min(draws) >= rnd.held_out and max(draws) < MAX_SAMPLES
    assert len(set(draws)) > 1990
