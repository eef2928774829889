"""Many episodes of a task on the batched reduced plant, as a ``gymnasium.vector.VectorEnv``
(docs/rl.md "Vectorised").

:class:`FlightVectorEnv` is what :class:`fwa_mj.envs.flight.FlightEnv` is on the reduced
plant, for ``num_envs`` episodes at once: the same observation, action, reward, termination
and randomisation (:mod:`fwa_mj.envs.task`), each episode its own sample of the task's sweep,
stepped together by :class:`fwa_mj.plants.reduced.batched.BatchedReducedPlant` in numpy. The
measurement chain is the rig's own (:class:`fwa_mj.sensors.MeasurementChain`: its seeded noise
and outliers, drawn for the episode at reset), and the divergence checks are the rig's
(:mod:`fwa_mj.divergence`), over the batch. tests/test_vector_env.py flies both environments
on the same episodes and compares them.

What the batched loop does not model is refused at reset, naming the scenario key
(:func:`unsupported`): another plant, an actuator lag, the §13 sensors and estimators,
turbulence, sensor dropout, sensor or actuator delay.

Auto-reset: ``autoreset_mode`` (``metadata["autoreset_mode"]``) is Gymnasium's: NEXT_STEP (the
default, as Gymnasium's own vector environments: the step after an episode ends returns the new
episode's first observation with reward 0, and its action is ignored), SAME_STEP (the ending
step returns the new episode's first observation; the last one is ``info["final_obs"]``, with
``info["final_info"]``), or DISABLED (``reset(options={"reset_mask": m})`` restarts the
episodes in m). ``reset(options={"sample": s})`` flies sample s[i] of the sweep in env i.

info: ``t`` (n,) s, ``sample`` (n,) (-1 without randomisation), ``seed`` (n,) the episodes'
scenario seeds, and when an episode terminates ``reason`` (an object array, masked by
``_reason`` as Gymnasium's vector infos are).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from fwa_mj import divergence
from fwa_mj.config import Scenario
from fwa_mj.envs.flight import RandomisationSpec, task_scenario
from fwa_mj.envs.task import (
    BoxAction,
    Reward,
    TrackingReward,
    observation_high,
    observation_space,
    tracking_observation,
    wrench_action,
)
from fwa_mj.plants.base import PlantState
from fwa_mj.plants.reduced import batched
from fwa_mj.plants.reduced.batched import BatchedReducedPlant, quat_to_euler_batch
from fwa_mj.references import make_reference
from fwa_mj.sensors import MeasurementChain
from fwa_mj.sim import initial_state

Array = NDArray[np.float64]

__all__ = ["FlightVectorEnv", "unsupported"]

_SEED_SPAN = 2**32
# columns of the per-episode table: reference p, v, a; noise of p, v, Euler angles, omega_B
_REF, _NOISE = slice(0, 9), slice(9, 21)
_COLUMNS = 21


def unsupported(sc: Scenario) -> list[tuple[str, str]]:
    """(scenario key, why) for what the batched loop cannot fly as the rig's loop would."""
    out = batched.unsupported(sc)
    if sc.estimator.kind != "truth":
        out.append(("estimator.kind", f"the batched loop reads the measurement chain "
                                      f"(truth), got {sc.estimator.kind!r}"))
    for name in ("mocap", "gnss", "barometer"):
        if getattr(sc.sensors, name).enabled:
            out.append((f"sensors.{name}.enabled", "no §13 position sources in the batched "
                                                   "loop"))
    f = sc.faults
    if f.dropout_start_s is not None:
        out.append(("faults.dropout_start_s", "no sensor dropout in the batched loop"))
    if f.sensor_delay_periods:
        out.append(("faults.sensor_delay_periods", "no sensor delay in the batched loop"))
    if f.actuator_delay_periods:
        out.append(("faults.actuator_delay_periods", "no actuator delay in the batched loop"))
    return out


@functools.lru_cache(maxsize=64)
def _reference_table(cfg: Any, n: int, ts: float) -> Array:
    """(n, 9) reference p, v, a at t = k ts, k < n (shared, read-only)."""
    ref = make_reference(cfg)
    out = np.empty((n, 9))
    for k in range(n):
        r = ref.sample(k * ts)
        out[k, 0:3], out[k, 3:6], out[k, 6:9] = r.p_W, r.v_W, r.a_W
    out.flags.writeable = False
    return out


class FlightVectorEnv(VectorEnv):  # type: ignore[misc]
    """num_envs episodes of a task on the batched reduced plant (module docstring).

    The task's arguments are :class:`fwa_mj.envs.flight.FlightEnv`'s (scenario,
    randomisation, plant, overrides, reward); the plant must be the reduced one.

    Extension points (docs/rl.md "Adding an environment"): :meth:`make_plant`,
    :meth:`action_map`, :meth:`fly` and :meth:`unsupported`; a batched plant answers
    ``configure(i, scenario, state)``, ``state(i)``, the (n, 3) / (n, 4) views ``p_W``,
    ``v_W``, ``q_WB``, ``omega_B`` and ``finite`` (n,) after a step.
    """

    def make_plant(self, sc: Scenario, n: int) -> BatchedReducedPlant:
        """The batched plant of n copies of `sc`'s plant."""
        return BatchedReducedPlant(n, sc.control_period_s, sc.plant.reduced.substeps)

    def action_map(self, sc: Scenario) -> BoxAction:
        """An episode's actions (as FlightEnv's): the normalised body wrench."""
        return wrench_action(sc.plant.limits)

    def fly(self, u: Array, active: NDArray[np.bool_]) -> None:
        """One control period of the copies in `active` with actuator values u (n, m)."""
        self.plant.step(self._k, u[:, :3], u[:, 3:], active=active)

    def unsupported(self, sc: Scenario) -> list[tuple[str, str]]:
        """What this batched loop cannot fly in `sc`, by key."""
        return unsupported(sc)

    def __init__(self, num_envs: int = 64, *, scenario: str | Path | None = None,
                 randomisation: RandomisationSpec | None = None, plant: str | None = None,
                 overrides: Mapping[str, Any] | None = None, reward: Reward | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP):
        if num_envs < 1:
            raise ValueError(f"num_envs: expected a whole number >= 1, got {num_envs}")
        sc, rnd = task_scenario(scenario, randomisation, plant, overrides)
        bad = self.unsupported(sc)
        if bad:
            raise ValueError(f"{sc.name}: the batched environment cannot fly this scenario: "
                             + "; ".join(f"{k}: {why}" for k, why in bad)
                             + (" (pass plant='reduced', or use the task's Reduced id)"
                                if sc.plant.kind != "reduced" else ""))
        n = int(num_envs)
        self.num_envs = n
        self.scenario, self.randomisation = sc, rnd
        self.reward_fn: Reward = reward if reward is not None else TrackingReward()
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self._high = observation_high(sc)
        self.single_observation_space = observation_space(self._high)
        self.single_action_space = self.action_map(sc).space()
        m = self.action_map(sc).size
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.control_period_s = sc.control_period_s
        self.plant = self.make_plant(sc, n)
        self._k = np.zeros(n, dtype=np.int64)
        self._n_periods = np.ones(n, dtype=np.int64)
        self._table = np.zeros((n, 1, _COLUMNS))
        self._mid = np.zeros((n, m))
        self._half = np.ones((n, m))
        self._pos_bound = np.zeros(n)
        self._max_tilt = np.zeros(n)
        self._max_rate = np.zeros(n)
        self._persist = np.ones(n, dtype=np.int64)
        self._over = np.zeros(n, dtype=np.int64)
        self._penalty = np.zeros(n)
        self._sample = np.full(n, -1, dtype=np.int64)
        self._seed = np.zeros(n, dtype=np.int64)
        self._scenarios: list[Scenario] = [sc] * n
        self._why0: list[str | None] = [None] * n  # the start state's verdict
        self._autoreset = np.zeros(n, dtype=bool)
        self._started = False

    # ------------------------------------------------------------------ episodes

    def _begin(self, i: int, sample: int | None) -> None:
        """Start env i's next episode: sample `sample` of the sweep, or a drawn one."""
        rnd, rng = self.randomisation, self.np_random
        if rnd is not None:
            index = int(sample) if sample is not None and sample >= 0 else rnd.draw(rng)
            sc, _ = rnd.episode(index)
        else:
            index = -1
            sc = dataclasses.replace(self.scenario, seed=int(rng.integers(_SEED_SPAN)))
        bad = self.unsupported(sc)
        if bad:
            raise ValueError(f"{sc.name}: the batched environment cannot fly this sample: "
                             + "; ".join(f"{k}: {why}" for k, why in bad))
        s0 = initial_state(sc)
        self.plant.configure(i, sc, s0)
        ts = sc.control_period_s
        n_per = int(round(sc.duration_s / ts))
        if n_per + 1 > self._table.shape[1]:
            grown = np.zeros((self.num_envs, n_per + 1, _COLUMNS))
            grown[:, :self._table.shape[1]] = self._table
            self._table = grown
        tab = self._table[i]
        tab[:n_per + 1, _REF] = _reference_table(sc.reference, n_per + 1, ts)
        tab[:n_per + 1, _NOISE] = np.concatenate(MeasurementChain(sc, n_per + 1).noise, axis=1)
        act = self.action_map(sc)
        lo, hi = np.asarray(act.low), np.asarray(act.high)
        self._mid[i], self._half[i] = (lo + hi) / 2, (hi - lo) / 2
        div = sc.divergence
        self._pos_bound[i] = div.max_position_error_m
        self._max_tilt[i] = math.radians(div.max_tilt_deg)
        self._max_rate[i] = div.max_rate_radps
        self._persist[i] = max(1, int(math.ceil(div.persistence_s / ts)))
        self._over[i] = 0
        self._k[i] = 0
        self._n_periods[i] = n_per
        self._penalty[i] = self.reward_fn.penalty(n_per)
        self._sample[i], self._seed[i] = index, sc.seed
        self._scenarios[i] = sc
        # the rig's loop checks the start state too (ClosedLoop.observe(0))
        idx = np.array([i])
        pos, att = self._checks(idx)
        self._why0[i] = (self._reason(i, "position") if pos[0] else
                         self._reason(i, "attitude") if att[0] else None)

    # ------------------------------------------------------------------ per-period pieces

    def _rows(self, idx: NDArray[np.int64]) -> Array:
        return self._table[idx, self._k[idx]]

    def _observe(self, idx: NDArray[np.int64]) -> NDArray[np.float32]:
        """Observations of envs idx at their current period (readings: truth + noise)."""
        rows, pl = self._rows(idx), self.plant
        nz = rows[:, _NOISE]
        euler = quat_to_euler_batch(pl.q_WB[idx])
        return tracking_observation(pl.p_W[idx] + nz[:, 0:3], pl.v_W[idx] + nz[:, 3:6],
                                    euler + nz[:, 6:9], pl.omega_B[idx] + nz[:, 9:12],
                                    rows[:, 0:3], rows[:, 3:6], rows[:, 6:9], self._high)

    def _checks(self, idx: NDArray[np.int64]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """(position error beyond its bound, tilt or rate beyond theirs for the persistence)
        of envs idx at their current period, as :mod:`fwa_mj.divergence` decides them; the
        attitude watch's count advances (it is not consulted once the position fails, as the
        rig's chain does not)."""
        pl, rows = self.plant, self._rows(idx)
        d = pl.p_W[idx] - rows[:, 0:3]
        pos = np.sqrt(np.sum(d * d, axis=1)) > self._pos_bound[idx]
        e = quat_to_euler_batch(pl.q_WB[idx])
        tilt = np.maximum(np.abs(e[:, 0]), np.abs(e[:, 1]))
        w = pl.omega_B[idx]
        bad = (tilt > self._max_tilt[idx]) | (np.sqrt(np.sum(w * w, axis=1))
                                              > self._max_rate[idx])
        watched = idx[~pos]
        self._over[watched] = np.where(bad[~pos], self._over[watched] + 1, 0)
        att = ~pos & (self._over[idx] >= self._persist[idx])
        return pos, att

    def _reason(self, i: int, what: str) -> str | None:
        """The rig's own words for env i's verdict (its divergence functions)."""
        sc, st = self._scenarios[i], self.plant.state(i)
        if what == "position":
            return divergence.position_error(st, self._rows(np.array([i]))[0, 0:3],
                                             sc.divergence.max_position_error_m)
        watch = divergence.AttitudeWatch(sc.divergence, sc.control_period_s)
        watch.over = watch.persist_steps - 1
        return watch(st, quat_to_euler_batch(st.q_WB[None])[0])

    def _info(self) -> dict[str, Any]:
        return {"t": self._k * self.control_period_s, "sample": self._sample.copy(),
                "seed": self._seed.copy()}

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        mask = np.asarray(options.get("reset_mask", np.ones(self.num_envs, dtype=bool)),
                          dtype=bool).reshape(self.num_envs)
        samples = options.get("sample")
        if samples is not None:
            samples = np.asarray(samples, dtype=np.int64).reshape(self.num_envs)
        for i in np.flatnonzero(mask):
            self._begin(int(i), None if samples is None else int(samples[i]))
        self._autoreset[mask] = False
        self._started = True
        return self._observe(np.arange(self.num_envs)), self._info()

    def step(self, actions: Any) -> tuple[NDArray[np.float32], Array, NDArray[np.bool_],
                                          NDArray[np.bool_], dict[str, Any]]:
        if not self._started:
            raise RuntimeError("step() called before reset()")
        n, mode = self.num_envs, self.autoreset_mode
        a = np.asarray(actions, dtype=np.float64).reshape(n, self._mid.shape[1])
        restarting = self._autoreset.copy() if mode == AutoresetMode.NEXT_STEP else \
            np.zeros(n, dtype=bool)
        if mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(f"envs {np.flatnonzero(self._autoreset).tolist()} ended: reset "
                               f"them with reset(options={{'reset_mask': ...}}) first")
        live = ~restarting
        bad_a = ~np.all(np.isfinite(a), axis=1)
        started_diverged = np.array([w is not None for w in self._why0])
        frozen = live & (bad_a | started_diverged)  # the rig's verdict stops them unflown
        fly = live & ~frozen
        u = self._mid + np.clip(a, -1.0, 1.0) * self._half
        self.fly(u, fly)
        self._k += fly
        finite = self.plant.finite
        checked = np.flatnonzero(fly & finite)
        pos = np.zeros(n, dtype=bool)
        att = np.zeros(n, dtype=bool)
        if checked.size:
            pos[checked], att[checked] = self._checks(checked)
        lost = fly & ~finite
        terminated = frozen | lost | pos | att
        truncated = live & ~terminated & (self._k >= self._n_periods)
        all_idx = np.arange(n)
        rows, pl = self._rows(all_idx), self.plant
        reward = self.reward_fn(pl.p_W - rows[:, 0:3], pl.v_W - rows[:, 3:6],
                                np.clip(np.nan_to_num(a), -1.0, 1.0))
        reward = np.where(terminated, reward - self._penalty, reward)
        reward[restarting] = 0.0
        obs = self._observe(all_idx)
        info = self._info()
        if terminated.any():
            reasons = np.full(n, None, dtype=object)
            for i in np.flatnonzero(terminated):
                reasons[i] = ("non-finite command" if bad_a[i] else self._why0[i]
                              if started_diverged[i] else "non-finite state" if lost[i]
                              else self._reason(int(i), "position" if pos[i] else "attitude"))
            info["reason"], info["_reason"] = reasons, terminated.copy()
        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            final_obs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = obs[i].copy()
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"] = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                                  for k, v in info.items() if k not in ("final_obs",
                                                                         "_final_obs")}
            info["_final_info"] = done.copy()
        same_step = mode == AutoresetMode.SAME_STEP
        fresh = np.flatnonzero(restarting | (done & same_step))
        for i in fresh:
            self._begin(int(i), None)
        if fresh.size:
            obs[fresh] = self._observe(fresh)
            info.update(self._info())
        self._autoreset = np.zeros(n, dtype=bool) if same_step else done
        return obs, reward, terminated, truncated, info

    def state(self, i: int) -> PlantState:
        """Env i's true state now (copies)."""
        return self.plant.state(i)

    def episode_scenario(self, i: int) -> Scenario:
        """The scenario env i is flying (its sweep sample)."""
        return self._scenarios[i]
