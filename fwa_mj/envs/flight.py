"""The rig's closed loop as a Gymnasium environment: a policy in place of the controller.

The environment is :class:`fwa_mj.sim.ClosedLoop`, the same object :func:`fwa_mj.sim.simulate`
flies through: the plant from the registry, the measurement chain, the reference, the actuator
delay and the divergence checks of a scenario. Only the controller is replaced: the action is
the body wrench the controller would command. The conventions (observation, action, reward,
randomisation) are :mod:`fwa_mj.envs.task`'s and docs/rl.md's; in short:

Observation, (22,) float32, one control period (``control_period_s``, 10 ms) apart, clipped to
finite bounds (:func:`fwa_mj.envs.task.observation_high`):

======= ====================================================================== ======
index   what                                                                   unit
======= ====================================================================== ======
0-2     measured position minus reference position e_p (world, z up)           m
3-5     measured velocity minus reference velocity e_v (world)                 m/s
6-14    R_WB of the measured Euler angles, row-major                           -
15-17   measured body rates omega_B                                            rad/s
18-20   reference acceleration a_ref (world)                                   m/s^2
21      1 when the reading is present, 0 when missing (0-17 are then 0)        -
======= ====================================================================== ======

The readings are what the rig's controllers get (``Measurement``: the scenario's estimator's
output, docs/design.md §13; with the default ``estimator: truth``, truth plus the scenario's
seeded noise, outliers, dropout and latency, docs/design.md §9).

Action, (6,) float32 in [-1, 1]: the body wrench demand normalised by the episode's actuator
limits, F_B = a[0:3] * plant.limits.force_N (N), M_B = a[3:6] * plant.limits.moment_Nm (N m)
(:func:`fwa_mj.envs.task.wrench_action`). Values beyond +-1 are clipped (the actuators would
clip them anyway, docs/design.md §3); a non-finite action is never flown and terminates.
With the default limits hover needs a[2] = m g / 15 N = 0.392.

Reward (:class:`fwa_mj.envs.task.TrackingReward`, after flying the period, on the true state
and the reference at the period's end): ``alive_bonus + exp(-(|e_p| / position_scale_m +
|e_v| / velocity_scale_mps)) - effort_weight mean(a^2)``, in [0.45, 1.5] with the defaults;
the terminating step also loses (alive_bonus + 1) times the episode's periods, so ending
early never pays. ``reward=QuadraticReward()`` restores the first version's reward.

terminated: a divergence check of the rig fired (docs/design.md §10: position error, tilt or
body rate for ``divergence.persistence_s``, a non-finite action, a plant warning);
``info["reason"]`` says which, in the words of a diverged run. truncated: the scenario's
``duration_s`` was flown.

Episodes: without ``randomisation``, ``reset(seed=s)`` flies the scenario with seed s (its
noise, outliers and anything else the seed draws); the first ``reset()`` without a seed keeps
the scenario's own seed, so that episode is the run ``fwa-mj run`` flies on that plant; later
unseeded resets draw a fresh seed. With ``randomisation`` (a sweep, see
:class:`fwa_mj.envs.task.Randomisation`) episode i is the sweep's sample i: ``reset()`` draws
a training index after the sweep's held-out ``samples`` from the environment's generator
(seeded by ``reset(seed=s)``), ``reset(options={"sample": i})`` flies sample i.

info: ``t`` (s); ``measurement``, ``reference`` and ``state``: the fields of the period's
:class:`fwa_mj.control.base.Measurement`, :class:`fwa_mj.control.base.Reference` and true
:class:`fwa_mj.plants.base.PlantState` as dicts (``Measurement(**info["measurement"])``
rebuilds the reading a controller gets); ``seed`` (the episode scenario's); ``sample`` (the
sweep's index, -1 without randomisation) and ``parameters`` (its drawn values); after a step
``applied_F_B`` / ``applied_M_B`` (what the actuators delivered, N / N m) and, on
termination, ``reason``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import Scenario
from fwa_mj.control.base import Command
from fwa_mj.envs.task import (
    OBS_SIZE,
    BoxAction,
    Randomisation,
    Reward,
    TrackingReward,
    observation_high,
    observation_space,
    tracking_observation,
    wrench_action,
)
from fwa_mj.scenario import load_scenario
from fwa_mj.sim import ClosedLoop, Observation

Array = NDArray[np.float64]
Obs = NDArray[np.float32]

__all__ = ["FlightEnv", "OBS_SIZE", "observation_vector", "task_scenario"]

_SEED_SPAN = 2**32  # scenario seeds are < 2**32 (config.Scenario.seed)
RandomisationSpec = str | Path | Mapping[str, Any] | Sequence[Mapping[str, Any]]


def observation_vector(obs: Observation, high: NDArray[np.float32]) -> Obs:
    """The (22,) observation of one period (layout in the module docstring)."""
    m, ref = obs.measurement, obs.reference
    p, v, e, w, rp, rv, ra = (np.asarray(x, float)[None] for x in (
        m.p_W, m.v_W, m.euler, m.omega_B, ref.p_W, ref.v_W, ref.a_W))
    return tracking_observation(p, v, e, w, rp, rv, ra, high)[0]


def task_scenario(scenario: str | Path | None, randomisation: RandomisationSpec | None,
                  plant: str | None, overrides: Mapping[str, Any] | None
                  ) -> tuple[Scenario, Randomisation | None]:
    """The base scenario of a task and its randomisation (None without one): the single and
    the batched environment read their arguments through this one function."""
    ov = dict(overrides or {})
    if randomisation is not None:
        rnd = Randomisation.load(randomisation, scenario=scenario, plant=plant, overrides=ov)
        return rnd.base, rnd
    if scenario is None:
        raise ValueError("expected a scenario (a file or a shipped scenario's name) or a "
                         "randomisation (a sweep naming one)")
    if plant is not None:
        ov["plant.kind"] = plant
    return load_scenario(scenario, ov), None


class FlightEnv(gym.Env[Obs, NDArray[np.float32]]):
    """One scenario of the rig as an episode (see the module docstring for the spaces).

    scenario: a scenario file or a shipped scenario's name (with a randomisation sweep it
    replaces the sweep's base scenario; omit it to keep the sweep's). randomisation: a sweep
    file, its name under scenarios/sweeps/, its contents as a mapping or a bare list of its
    parameters (docs/rl.md "Randomisation"); None: the scenario as written. plant: the
    registered plant to fly (``"reduced"``, ``"mujoco"``; None keeps the scenario's).
    overrides: dotted keys set before validation, as ``load_scenario`` takes them (e.g.
    ``{"duration_s": 2.0}``). reward: a :class:`fwa_mj.envs.task.Reward` (default
    :class:`fwa_mj.envs.task.TrackingReward`).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    # ------------------------------------------------------------------ extension points
    # An environment with other actions (actuator-level ones, docs/rl.md "Adding an
    # environment") overrides these two; everything else is shared.

    def action_map(self, sc: Scenario) -> BoxAction:
        """The episode's actions: the body wrench normalised by its actuator limits."""
        return wrench_action(sc.plant.limits)

    def command(self, u: Array) -> Command:
        """The rig's Command of actuator values u (the action map's physical units)."""
        return Command(F_B=u[:3], M_B=u[3:])

    def __init__(self, scenario: str | Path | None = None, *,
                 randomisation: RandomisationSpec | None = None, plant: str | None = None,
                 overrides: Mapping[str, Any] | None = None, reward: Reward | None = None):
        sc, rnd = task_scenario(scenario, randomisation, plant, overrides)
        self.scenario = sc
        self.randomisation = rnd
        self.reward_fn: Reward = reward if reward is not None else TrackingReward()
        self._high = observation_high(sc)
        self._actions: BoxAction = self.action_map(sc)
        self.action_space = self._actions.space()
        self.observation_space = observation_space(self._high)
        self.episode_scenario: Scenario = sc
        self._loop: ClosedLoop | None = None
        self._obs: Observation | None = None
        self._seed = sc.seed
        self._sample = -1
        self._values: dict[str, Any] = {}
        self._first_reset = True
        self._done = False

    # ------------------------------------------------------------------ the action's units

    def wrench(self, action: Array) -> tuple[Array, Array]:
        """(F_B (3,) N, M_B (3,) N m) of a normalised action (clipped to [-1, 1]), with the
        episode's limits."""
        u = self._actions.physical(np.asarray(action, dtype=np.float64).reshape(6))
        return u[:3], u[3:]

    def action_of(self, F_B: Array, M_B: Array) -> Array:
        """The normalised action of a wrench demand (not clipped), with the episode's
        limits."""
        return self._actions.normalised(np.concatenate([np.asarray(F_B, float),
                                                        np.asarray(M_B, float)]))

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Obs, dict[str, Any]]:
        super().reset(seed=seed)
        sample = (options or {}).get("sample")
        if self.randomisation is not None:
            index = (int(sample) if sample is not None
                     else self.randomisation.draw(self.np_random))
            sc, self._values = self.randomisation.episode(index)
            self._sample, self._seed = index, sc.seed
        else:
            if sample is not None:
                raise ValueError("options['sample'] needs a randomisation sweep")
            if seed is not None:
                self._seed = int(seed) % _SEED_SPAN
            elif not self._first_reset:
                self._seed = int(self.np_random.integers(_SEED_SPAN))
            sc = dataclasses.replace(self.scenario, seed=self._seed)
        self._first_reset = False
        self.episode_scenario = sc
        self._actions = self.action_map(sc)
        self._loop = ClosedLoop(sc)
        self._obs = self._loop.observe(0)
        self._done = False
        return observation_vector(self._obs, self._high), self._info(self._obs)

    def step(self, action: NDArray[np.float32]) -> tuple[Obs, float, bool, bool,
                                                          dict[str, Any]]:
        loop, obs = self._loop, self._obs
        if loop is None or obs is None or self._done:
            raise RuntimeError("step() called before reset() or after the episode ended")
        a = np.asarray(action, dtype=np.float64).reshape(self._actions.size)
        u = self._actions.physical(a)
        if not np.all(np.isfinite(a)):  # an infinity would be clipped: the rig's check fires
            u = np.full(u.shape, np.nan)
        cmd = self.command(u)
        why = loop.verdict(obs, cmd)
        state, ref = obs.state, obs.reference
        vec: Obs | None = None
        if why is None:
            why = loop.fly(obs, cmd)
            if why is None:
                obs = loop.observe(obs.k + 1)
                why = obs.diverged  # report a divergence on the step that caused it
                state, ref = obs.state, obs.reference
            else:  # the plant's state is no longer finite: no reading of it
                state = loop.next_state
                nan = np.full((1, 3), np.nan)
                vec = tracking_observation(nan, nan, nan, nan, ref.p_W[None], ref.v_W[None],
                                           ref.a_W[None], self._high)[0]
            self._obs = obs
        a_eff = np.clip(np.nan_to_num(a), -1.0, 1.0)[None]
        reward = float(self.reward_fn((state.p_W - ref.p_W)[None], (state.v_W - ref.v_W)[None],
                                      a_eff)[0])
        terminated = why is not None
        if terminated:
            reward -= self.reward_fn.penalty(loop.n_periods)
        truncated = not terminated and obs.k >= loop.n_periods
        self._done = terminated or truncated
        info = self._info(obs)
        info["applied_F_B"], info["applied_M_B"] = loop.applied
        if why is not None:
            info["reason"] = why
        if vec is None:
            vec = observation_vector(obs, self._high)
        return vec, reward, terminated, truncated, info

    def _info(self, obs: Observation) -> dict[str, Any]:
        # plain dicts of arrays (Gymnasium compares infos); Measurement(**info["measurement"])
        # rebuilds the controller's reading
        return {"t": obs.t, "measurement": dataclasses.asdict(obs.measurement),
                "reference": dataclasses.asdict(obs.reference),
                "state": dataclasses.asdict(obs.state), "seed": self._seed,
                "sample": self._sample, "parameters": dict(self._values)}
