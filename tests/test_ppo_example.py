"""tools/train_ppo.py and fwa_mj.envs.sb3 (the ``rl`` extra: stable-baselines3 and torch),
skipped without them.

Not a training (docs/rl.md has the measured one): SB3's VecEnv contract on the ending step
(the next episode's observation returned, the last one in ``terminal_observation``, a time
limit marked ``TimeLimit.truncated``), and the example end to end on a few hundred steps,
its evaluation checked against episodes flown here without it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")
pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from gymnasium.vector import AutoresetMode  # noqa: E402
from toolmod import load_tool  # noqa: E402

from fwa_mj.envs import FlightEnv, FlightVectorEnv  # noqa: E402
from fwa_mj.envs.sb3 import SB3VecEnv  # noqa: E402

SHORT = {"duration_s": 0.05, "evaluation_start_s": 0.02}


def test_sb3_sees_the_ending_step_as_it_expects() -> None:
    vec = FlightVectorEnv(3, randomisation="hover_randomised", plant="reduced",
                          overrides=SHORT, autoreset_mode=AutoresetMode.SAME_STEP)
    venv = SB3VecEnv(vec)
    venv.seed(4)
    obs = venv.reset()
    assert obs.shape == (3, 22) and obs.dtype == np.float32
    a = np.zeros((3, 6), dtype=np.float32)
    a[:, 2] = 0.392
    a[1, 3] = np.nan  # env 1 terminates at once
    obs, rew, done, infos = venv.step(a)
    assert done.tolist() == [False, True, False] and rew.dtype == np.float32
    assert infos[1]["TimeLimit.truncated"] is False
    assert infos[1]["reason"] == "non-finite command"
    assert not np.array_equal(infos[1]["terminal_observation"], obs[1])
    a[1, 3] = 0.0
    for _ in range(4):
        obs, rew, done, infos = venv.step(a)
    assert done.tolist() == [True, False, True]  # 5 periods: the 0.05 s time limit
    for i in (0, 2):
        assert infos[i]["TimeLimit.truncated"] is True
        final = infos[i]["terminal_observation"]
        assert final.shape == (22,) and not np.array_equal(final, obs[i])
    assert venv.get_attr("num_envs") == [3, 3, 3]
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(FlightVectorEnv(2, randomisation="hover_randomised", plant="reduced"))


def test_the_ppo_example_trains_and_evaluates_on_the_held_out_episode(tmp_path: Path) -> None:
    out = tmp_path / "smoke.json"
    assert load_tool("train_ppo").main(["--smoke", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["training"]["timesteps"] >= 256
    rows = res["summary"]["reduced"]
    assert set(rows) == {"PPO (trained)", "constant hover action", "PID (the rig's)"}
    # the constant row is what the constant hover action scores on sample 0 here
    env = FlightEnv(randomisation="hover_randomised", plant="reduced",
                    overrides={"duration_s": 0.5, "evaluation_start_s": 0.25,
                               "controller.kind": "pid"})
    env.reset(options={"sample": 0})
    hover = np.array([0, 0, 0.6 * 9.8 / 15.0, 0, 0, 0], dtype=np.float32)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(hover)
        total += r
        done = term or trunc
    assert rows["constant hover action"]["mean_return"] == pytest.approx(total, rel=1e-9)
    assert rows["PID (the rig's)"]["completed"] == 1
    ep = res["episodes"]["reduced"]["PPO (trained)"][0]
    assert ep["sample"] == 0 and ep["periods"] >= 1
