"""A Gymnasium vector environment as a stable-baselines3 ``VecEnv`` (the ``rl`` extra).

stable-baselines3 trains on its own ``VecEnv`` interface; :class:`SB3VecEnv` puts any
``gymnasium.vector.VectorEnv`` in SAME_STEP auto-reset mode behind it (the ending step
returns the next episode's first observation, the last one goes to
``infos[i]["terminal_observation"]`` and a time-limit end is marked
``infos[i]["TimeLimit.truncated"]``, which is what SB3's algorithms read to bootstrap a
truncated episode's value). :class:`fwa_mj.envs.FlightVectorEnv` is the intended inner env;
any other env with the same auto-reset modes works. Importing this module needs
stable-baselines3 (``pip install -e ".[rl]"``); nothing else in fwa_mj imports it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import VecEnv

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):  # type: ignore[misc]
    """`env` (a VectorEnv whose ``metadata["autoreset_mode"]`` is SAME_STEP) as an SB3
    VecEnv. Attributes are read from the vector env itself (it is one object, not one per
    sub-environment)."""

    def __init__(self, env: VectorEnv):
        if env.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
            raise ValueError("SB3VecEnv needs a vector env in AutoresetMode.SAME_STEP (SB3 "
                             "expects the next episode's observation on the ending step)")
        self.env = env
        self.render_mode = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None
        self._seed: int | None = None

    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds[0] is not None else self._seed
        obs, _ = self.env.reset(seed=seed)
        self._reset_seeds()
        self._seed = None
        return np.asarray(obs)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """The next reset seeds the vector env's generator with `seed` (one generator draws
        every sub-environment's episodes)."""
        self._seed = seed
        return [seed] * self.num_envs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None, "step_wait() without step_async()"
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        done = np.logical_or(terminated, truncated)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            final = info.get("final_obs")
            reasons = info.get("final_info", {}).get("reason")
            for i in np.flatnonzero(done):
                infos[i]["terminal_observation"] = final[i] if final is not None else obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                if reasons is not None and reasons[i] is not None:
                    infos[i]["reason"] = reasons[i]
        return np.asarray(obs), np.asarray(reward, dtype=np.float32), done, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None,
                   **method_kwargs: Any) -> list[Any]:
        out = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [out] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
