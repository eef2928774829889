"""The rig's closed loop as a Gymnasium environment: a policy in place of the controller.

The environment is :class:`fwa_mj.sim.ClosedLoop`, the same object :func:`fwa_mj.sim.simulate`
flies through: the plant from the registry, the measurement chain, the reference, the actuator
delay and the divergence checks of a scenario. Only the controller is replaced: the action is
the body wrench the controller would command.

Observation, (19,) float64, one control period (``control_period_s``, 10 ms) apart:

====== ============================================== ======
index  what                                           unit
====== ============================================== ======
0-2    measured position p_W (world, z up)            m
3-5    measured velocity v_W (world)                  m/s
6-8    measured Euler angles (roll, pitch, yaw; Z-Y-X) rad
9-11   measured body rates omega_B                    rad/s
12-14  reference position p_ref at t                  m
15-17  reference velocity v_ref at t                  m/s
18     1 when the reading is present, 0 when missing  -
====== ============================================== ======

The readings are what the rig's controllers get (``Measurement``: the scenario's estimator's
output, docs/design.md §13; with the default ``estimator: truth``, truth plus the scenario's
seeded noise, outliers, dropout and latency, docs/design.md §9). A missing reading
(``faults.dropout_mode: missing``) is reported as zeros with element 18 at 0; the yaw is
unwrapped, so it is not confined to [-pi, pi].

Action, (6,) float64 in [-1, 1]: the body wrench demand normalised by the plant's actuator
limits, F_B = a[0:3] * plant.limits.force_N (N), M_B = a[3:6] * plant.limits.moment_Nm (N m).
Values beyond +-1 are clipped (the actuators would clip them anyway, docs/design.md §3);
with the default limits hover needs a[2] = m g / 15 N = 0.392.

Reward, after flying the period with action a (state and reference at the period's end):
``-(position_weight |p_W - p_ref|^2 + velocity_weight |v_W - v_ref|^2 + effort_weight |a|^2)``
with the true (not measured) state, minus ``termination_penalty`` on the step that diverges.

terminated: a divergence check of the rig fired (docs/design.md §10: position error, tilt or
body rate for ``divergence.persistence_s``, a non-finite action, a plant warning);
``info["reason"]`` says which, in the words of a diverged run. truncated: the scenario's
``duration_s`` was flown.
``reset(seed=s)`` flies the scenario with seed s (its noise, outliers and anything else the
seed draws); the first ``reset()`` without a seed keeps the scenario's own seed, so that
episode is the run ``fwa-mj run`` flies on that plant; later unseeded resets draw a fresh seed.

info: ``t`` (s); ``measurement``, ``reference`` and ``state``: the fields of the period's
:class:`fwa_mj.control.base.Measurement`, :class:`fwa_mj.control.base.Reference` and true
:class:`fwa_mj.plants.base.PlantState` as dicts (``Measurement(**info["measurement"])``
rebuilds the reading a controller gets); ``seed``; after a step ``applied_F_B`` /
``applied_M_B`` (what the actuators delivered, N / N m) and, on termination, ``reason``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Command
from fwa_mj.scenario import load_scenario
from fwa_mj.sim import ClosedLoop, Observation

Array = NDArray[np.float64]

__all__ = ["FlightEnv", "OBS_SIZE", "observation_vector"]

OBS_SIZE = 19
_SEED_SPAN = 2**32  # scenario seeds are < 2**32 (config.Scenario.seed)


def observation_vector(obs: Observation) -> Array:
    """The (19,) observation of one period (layout in the module docstring)."""
    m, ref = obs.measurement, obs.reference
    reading = np.concatenate([m.p_W, m.v_W, m.euler, m.omega_B])
    valid = bool(np.all(np.isfinite(reading)))
    if not valid:
        reading = np.zeros(12)
    return np.concatenate([reading, ref.p_W, ref.v_W, [1.0 if valid else 0.0]])


class FlightEnv(gym.Env[Array, Array]):
    """One scenario of the rig as an episode (see the module docstring for the spaces).

    scenario: a scenario file or a shipped scenario's name; plant: the registered plant to
    fly it on (``"reduced"``, ``"mujoco"``; None keeps the scenario's); overrides: dotted keys
    set before validation, as ``load_scenario`` takes them (e.g. ``{"duration_s": 2.0}``).
    The reward weights are per step: position_weight 1/m^2, velocity_weight s^2/m^2,
    effort_weight on the normalised action, termination_penalty once.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, scenario: str | Path, *, plant: str | None = "reduced",
                 overrides: Mapping[str, Any] | None = None, position_weight: float = 1.0,
                 velocity_weight: float = 0.1, effort_weight: float = 0.01,
                 termination_penalty: float = 100.0):
        ov = dict(overrides or {})
        if plant is not None:
            ov["plant.kind"] = plant
        sc = load_scenario(scenario, ov)
        for name, w in (("position_weight", position_weight),
                        ("velocity_weight", velocity_weight),
                        ("effort_weight", effort_weight),
                        ("termination_penalty", termination_penalty)):
            if not (np.isfinite(w) and w >= 0):
                raise ValueError(f"{name}: expected a finite number >= 0, got {w!r}")
        self.scenario = sc
        self.weights = (float(position_weight), float(velocity_weight), float(effort_weight))
        self.termination_penalty = float(termination_penalty)
        lim = sc.plant.limits
        self._scale = np.concatenate([np.asarray(lim.force_N, float),
                                      np.asarray(lim.moment_Nm, float)])
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float64)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_SIZE,),
                                                dtype=np.float64)
        self._loop: ClosedLoop | None = None
        self._obs: Observation | None = None
        self._seed = sc.seed
        self._first_reset = True
        self._done = False

    # ------------------------------------------------------------------ the action's units

    def wrench(self, action: Array) -> tuple[Array, Array]:
        """(F_B (3,) N, M_B (3,) N m) of a normalised action (clipped to [-1, 1])."""
        u = np.clip(np.asarray(action, dtype=np.float64).reshape(6), -1.0, 1.0) * self._scale
        return u[:3], u[3:]

    def action_of(self, F_B: Array, M_B: Array) -> Array:
        """The normalised action of a wrench demand (not clipped)."""
        return np.concatenate([np.asarray(F_B, float), np.asarray(M_B, float)]) / self._scale

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Array, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._seed = int(seed) % _SEED_SPAN
        elif not self._first_reset:
            self._seed = int(self.np_random.integers(_SEED_SPAN))
        self._first_reset = False
        sc = dataclasses.replace(self.scenario, seed=self._seed)
        self._loop = ClosedLoop(sc)
        self._obs = self._loop.observe(0)
        self._done = False
        return observation_vector(self._obs), self._info(self._obs)

    def step(self, action: Array) -> tuple[Array, float, bool, bool, dict[str, Any]]:
        loop, obs = self._loop, self._obs
        if loop is None or obs is None or self._done:
            raise RuntimeError("step() called before reset() or after the episode ended")
        F_B, M_B = self.wrench(action)
        if not np.all(np.isfinite(action)):  # NaN survives the clip: the rig's check fires
            F_B = M_B = np.full(3, np.nan)
        cmd = Command(F_B=F_B, M_B=M_B)
        why = loop.verdict(obs, cmd)
        if why is None:
            why = loop.fly(obs, cmd)
            if why is None:
                obs = loop.observe(obs.k + 1)
                why = obs.diverged  # report a divergence on the step that caused it
            self._obs = obs
        a = np.clip(np.nan_to_num(np.asarray(action, float)), -1.0, 1.0)
        wp, wv, wu = self.weights
        s, ref = obs.state, obs.reference
        reward = -(wp * float(np.sum((s.p_W - ref.p_W) ** 2))
                   + wv * float(np.sum((s.v_W - ref.v_W) ** 2)) + wu * float(np.sum(a * a)))
        terminated = why is not None
        if terminated:
            reward -= self.termination_penalty
        truncated = obs.k >= loop.n_periods
        self._done = terminated or truncated
        info = self._info(obs)
        info["applied_F_B"], info["applied_M_B"] = loop.applied
        if why is not None:
            info["reason"] = why
        return observation_vector(obs), float(reward), terminated, truncated, info

    def _info(self, obs: Observation) -> dict[str, Any]:
        # plain dicts of arrays (Gymnasium compares infos); Measurement(**info["measurement"])
        # rebuilds the controller's reading
        return {"t": obs.t, "measurement": dataclasses.asdict(obs.measurement),
                "reference": dataclasses.asdict(obs.reference),
                "state": dataclasses.asdict(obs.state), "seed": self._seed}
