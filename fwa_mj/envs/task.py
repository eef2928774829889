"""The conventions every fwa-mj environment follows (docs/rl.md "Conventions").

One place for what a task *is*, so that the single environment (:mod:`fwa_mj.envs.flight`),
the batched one (:mod:`fwa_mj.envs.vector`) and any later one (another plant, actuator-level
actions) cannot drift apart:

- :class:`TrackingReward`: bounded and positive per step, plus a termination penalty scaled
  to the episode, so that ending an episode early never pays (:class:`QuadraticReward` is
  the earlier, negative reward, kept as an option);
- :class:`BoxAction`: actions in [-1, 1] mapped linearly onto the actuators' ranges;
- :func:`tracking_observation`: the observation layout and its finite bounds (float32);
- :class:`Randomisation`: reset-time randomisation written as a sweep file's parameters and
  read by the sweep's own loader (:func:`fwa_mj.sweep.load_sweep`): episode i of a task is
  sample i of that sweep, so ``fwa-mj sweep`` flies any controller on the same episodes.

Everything here works on batches ((n, ...) arrays); a single environment is a batch of one.
Nothing here imports Gymnasium except :meth:`BoxAction.space` and :func:`observation_space`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import LimitsConfig, Scenario
from fwa_mj.paths import scenarios_dir
from fwa_mj.scenario import find_scenario, read_yaml
from fwa_mj.schema import ConfigError, Issue

Array = NDArray[np.float64]

__all__ = ["Reward", "TrackingReward", "QuadraticReward", "BoxAction", "wrench_action",
           "OBSERVATION_LAYOUT", "OBS_SIZE", "VELOCITY_BOUND_MPS", "ACCEL_BOUND_MPS2",
           "observation_high", "observation_space", "tracking_observation",
           "euler_to_rotmat_batch", "Randomisation", "find_sweep"]


# ----------------------------------------------------------------------------- rewards


class Reward(Protocol):
    """What an environment asks of a reward: the per-step value over a batch and the
    penalty of the step that terminates an episode of n_periods periods."""

    def __call__(self, e_p: Array, e_v: Array, a: Array) -> Array:
        """(n,) rewards of position errors e_p (n, 3) m, velocity errors e_v (n, 3) m/s (true
        state minus reference at the period's end) and normalised actions a (n, m) in
        [-1, 1]."""

    def penalty(self, n_periods: int) -> float:
        """What the terminating step loses, on top of its step reward."""


def _finite(name: str, value: float, *, positive: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0 or (positive and v == 0):
        raise ValueError(f"{name}: expected a finite number {'> 0' if positive else '>= 0'}, "
                         f"got {value!r}")
    return v


@dataclass(frozen=True)
class TrackingReward:
    """Staying alive and tracking, bounded and positive per step (docs/rl.md "Reward"):

        r = alive_bonus + exp(-(|e_p| / position_scale_m + |e_v| / velocity_scale_mps))
            - effort_weight mean(a^2)

    so r lies in [alive_bonus - effort_weight, alive_bonus + 1] (the tracking term is in
    (0, 1], 1 on the reference; a non-finite state scores 0). The step that terminates an
    episode of N periods also loses ``termination_scale (alive_bonus + 1) N``: with the
    default scale 1 that is more than a whole episode can earn, so a terminated episode's
    return is negative and a truncated one's positive, whatever either policy did.
    """

    alive_bonus: float = 0.5
    position_scale_m: float = 0.2
    velocity_scale_mps: float = 1.0
    effort_weight: float = 0.05
    termination_scale: float = 1.0

    def __post_init__(self) -> None:
        _finite("alive_bonus", self.alive_bonus)
        _finite("position_scale_m", self.position_scale_m, positive=True)
        _finite("velocity_scale_mps", self.velocity_scale_mps, positive=True)
        _finite("effort_weight", self.effort_weight)
        _finite("termination_scale", self.termination_scale)
        if not self.effort_weight < self.alive_bonus:
            raise ValueError(f"effort_weight: expected a number below alive_bonus = "
                             f"{self.alive_bonus:g} (the step reward stays positive), got "
                             f"{self.effort_weight:g}")

    @property
    def bounds(self) -> tuple[float, float]:
        """(lowest, highest) reward of a step that does not terminate."""
        return self.alive_bonus - self.effort_weight, self.alive_bonus + 1.0

    def __call__(self, e_p: Array, e_v: Array, a: Array) -> Array:
        d = (np.sqrt(np.sum(e_p * e_p, axis=1)) / self.position_scale_m
             + np.sqrt(np.sum(e_v * e_v, axis=1)) / self.velocity_scale_mps)
        track = np.exp(-np.where(np.isnan(d), np.inf, d))
        effort = self.effort_weight * np.mean(a * a, axis=1)
        out: Array = self.alive_bonus + track - effort
        return out

    def penalty(self, n_periods: int) -> float:
        return self.termination_scale * self.bounds[1] * int(n_periods)


@dataclass(frozen=True)
class QuadraticReward:
    """The environments' first reward (before docs/rl.md's): ``-(position_weight |e_p|^2 +
    velocity_weight |e_v|^2 + effort_weight |a|^2)`` and a fixed ``termination_penalty``.
    Kept for results reported on it; it pays for ending early (a short episode sums fewer
    negative terms), which is why it is no longer the default."""

    position_weight: float = 1.0
    velocity_weight: float = 0.1
    effort_weight: float = 0.01
    termination_penalty: float = 100.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            _finite(f.name, getattr(self, f.name))

    def __call__(self, e_p: Array, e_v: Array, a: Array) -> Array:
        out: Array = -(self.position_weight * np.sum(e_p * e_p, axis=1)
                       + self.velocity_weight * np.sum(e_v * e_v, axis=1)
                       + self.effort_weight * np.sum(a * a, axis=1))
        return out

    def penalty(self, n_periods: int) -> float:
        return self.termination_penalty


# ----------------------------------------------------------------------------- actions


@dataclass(frozen=True)
class BoxAction:
    """Normalised actions a in [-1, 1]^m mapped linearly onto actuator ranges [low, high]
    (physical units, one per name): u = mid + a half, mid = (low + high) / 2, half =
    (high - low) / 2. Values beyond +-1 are clipped (the actuators would clip them); a NaN
    stays NaN, so the rig's non-finite-command check sees it."""

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.low, float), np.asarray(self.high, float)
        if not (len(self.names) == lo.size == hi.size and np.all(np.isfinite(lo))
                and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueError(f"BoxAction: expected one finite range low < high per name, got "
                             f"{self.names}, {self.low}, {self.high}")

    @property
    def size(self) -> int:
        return len(self.names)

    def physical(self, a: Array) -> Array:
        """(..., m) actuator values of normalised actions (clipped to [-1, 1])."""
        lo, hi = np.asarray(self.low, float), np.asarray(self.high, float)
        out: Array = (lo + hi) / 2 + np.clip(np.asarray(a, float), -1.0, 1.0) * ((hi - lo) / 2)
        return out

    def normalised(self, u: Array) -> Array:
        """(..., m) normalised actions of actuator values (not clipped)."""
        lo, hi = np.asarray(self.low, float), np.asarray(self.high, float)
        out: Array = (np.asarray(u, float) - (lo + hi) / 2) / ((hi - lo) / 2)
        return out

    def space(self) -> Any:
        """The Gymnasium space: Box(-1, 1, (m,), float32)."""
        import gymnasium as gym

        return gym.spaces.Box(-1.0, 1.0, shape=(self.size,), dtype=np.float32)


def wrench_action(limits: LimitsConfig) -> BoxAction:
    """The body wrench demand: F_B = a[0:3] force_N, M_B = a[3:6] moment_Nm."""
    F, M = (tuple(float(v) for v in x) for x in (limits.force_N, limits.moment_Nm))
    return BoxAction(("F_x", "F_y", "F_z", "M_x", "M_y", "M_z"),
                     tuple(-v for v in F + M), F + M)


# ----------------------------------------------------------------------------- observation

#: (name, size, unit, what): the observation of one control period, in this order
OBSERVATION_LAYOUT: tuple[tuple[str, int, str, str], ...] = (
    ("e_p_W", 3, "m", "measured position minus the reference position (world, z up)"),
    ("e_v_W", 3, "m/s", "measured velocity minus the reference velocity (world)"),
    ("R_WB", 9, "-", "rotation matrix of the measured Euler angles, body to world, row-major"),
    ("omega_B", 3, "rad/s", "measured body rates"),
    ("a_ref_W", 3, "m/s^2", "reference acceleration (world)"),
    ("valid", 1, "-", "1 when the reading is present, 0 when missing (the reading's "
                      "elements then 0)"),
)
OBS_SIZE = sum(size for _, size, _, _ in OBSERVATION_LAYOUT)
#: |e_v| bound of the observation (a clip: no shipped flight comes near it)
VELOCITY_BOUND_MPS = 20.0
#: |a_ref| bound of the observation (a clip)
ACCEL_BOUND_MPS2 = 20.0
_READING = slice(0, 18)  # the elements taken from the reading


def observation_high(sc: Scenario) -> NDArray[np.float32]:
    """(OBS_SIZE,) upper bounds (the lower ones are their negatives, 0 for ``valid``): the
    scenario's position-error and body-rate divergence bounds, VELOCITY_BOUND_MPS,
    ACCEL_BOUND_MPS2, 1 for the rotation matrix and the flag. Readings beyond are clipped."""
    div = sc.divergence
    parts = [np.full(3, div.max_position_error_m), np.full(3, VELOCITY_BOUND_MPS),
             np.ones(9), np.full(3, div.max_rate_radps), np.full(3, ACCEL_BOUND_MPS2),
             np.ones(1)]
    return np.concatenate(parts).astype(np.float32)


def observation_space(high: NDArray[np.float32]) -> Any:
    import gymnasium as gym

    low = -high.copy()
    low[-1] = 0.0
    return gym.spaces.Box(low, high, dtype=np.float32)


def euler_to_rotmat_batch(euler: Array) -> Array:
    """(n, 9) row-major R_WB = Rz(psi) Ry(theta) Rx(phi) of (n, 3) Z-Y-X Euler angles
    (:func:`fwa_mj.rotations.euler_to_rotmat` over a batch)."""
    cf, sf = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    ct, st = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    cp, sp = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    return np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
                     sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
                     -st, ct * sf, ct * cf], axis=1)


def tracking_observation(p_W: Array, v_W: Array, euler: Array, omega_B: Array,
                         ref_p: Array, ref_v: Array, ref_a: Array,
                         high: NDArray[np.float32]) -> NDArray[np.float32]:
    """(n, OBS_SIZE) float32 observations (OBSERVATION_LAYOUT) of (n, 3) readings (measured
    p_W m, v_W m/s, Euler angles rad, omega_B rad/s) and references (p m, v m/s, a m/s^2),
    clipped to [-high, high]. A row whose reading has a non-finite element is missing: its
    reading elements are 0 and its flag 0."""
    n = p_W.shape[0]
    out = np.empty((n, OBS_SIZE))
    out[:, 0:3] = p_W - ref_p
    out[:, 3:6] = v_W - ref_v
    out[:, 6:15] = euler_to_rotmat_batch(euler)
    out[:, 15:18] = omega_B
    out[:, 18:21] = ref_a
    valid = np.all(np.isfinite(out[:, _READING]), axis=1)
    out[~valid, _READING] = 0.0
    out[:, 21] = valid
    hi = high.astype(np.float64)
    lo = -hi
    lo[-1] = 0.0
    return np.clip(out, lo, hi).astype(np.float32)


# ----------------------------------------------------------------------------- randomisation


def find_sweep(name_or_path: str | Path) -> Path:
    """A sweep argument as a path: an existing file, or a shipped sweep's name
    (``hover_randomised`` is ``scenarios/sweeps/hover_randomised.yaml``)."""
    p = Path(name_or_path)
    if p.exists() or p.suffix in (".yaml", ".yml"):
        return p
    shipped = scenarios_dir() / "sweeps" / f"{name_or_path}.yaml"
    return shipped if shipped.exists() else p


class Randomisation:
    """Reset-time randomisation as a sweep (:mod:`fwa_mj.sweep`): episode i is sample i.

    Written in the sweep files' syntax and read by their loader, so a key, a range or a
    distribution means what it means in ``fwa-mj sweep``, and is checked the same way
    against the base scenario. Sample i's parameter values and run seed (its noise) are a pure
    function of the sweep's ``seed`` and i. The sweep's own ``samples`` are held out: they are
    the evaluation episodes (``fwa-mj sweep FILE`` flies a controller on exactly them), and
    :meth:`draw` picks training episodes from the indices after them, up to
    :data:`fwa_mj.sweep.MAX_SAMPLES`. Grid parameters and quasi-random sampling are refused:
    they tie a sample to the sweep's size.
    """

    def __init__(self, study: Any, held_out: int):
        self.study = study
        self.held_out = int(held_out)
        self.base: Scenario = study.base

    @classmethod
    def load(cls, spec: str | Path | Mapping[str, Any] | Sequence[Mapping[str, Any]], *,
             scenario: str | Path | None = None, plant: str | None = None,
             overrides: Mapping[str, Any] | None = None) -> Randomisation:
        """spec: a sweep file (or a shipped sweep's name), a sweep file's contents as a
        mapping, or a list of its ``parameters`` alone. scenario: the base scenario (replaces
        the file's ``scenario:``; required with a bare parameter list). plant, overrides: as
        ``load_sweep`` takes them (the plant of every episode, dotted keys of the base)."""
        from fwa_mj.sweep.study import MAX_SAMPLES, load_sweep

        if isinstance(spec, (str, Path)):
            path = find_sweep(spec)
            data: dict[str, Any] = dict(read_yaml(path))
        else:  # written in code: no file stem to name the episodes after
            path = Path("<randomisation>")
            data = (dict(spec) if isinstance(spec, Mapping)
                    else {"parameters": [dict(p) for p in spec]})
            data.setdefault("name", "randomisation")
        if scenario is not None:
            data["scenario"] = str(find_scenario(scenario).resolve())
        elif "scenario" not in data:
            raise ConfigError(str(path), [Issue("scenario", "expected a base scenario: a "
                                                "bare parameter list needs scenario=")])
        study = load_sweep(path, plant=plant, overrides=overrides, data=data)
        issues = []
        if study.grid_sizes:
            issues.append(Issue("parameters", "expected uniform and normal parameters only: "
                                              "a grid ties a sample to the sweep's size"))
        if study.config.sampling != "random":
            issues.append(Issue("sampling", f"expected random (a {study.config.sampling} "
                                            f"design ties a sample to the sweep's size)"))
        if study.config.samples >= MAX_SAMPLES:
            issues.append(Issue("samples", f"expected fewer than {MAX_SAMPLES} held-out "
                                           f"samples, so that some are left for training"))
        if issues:
            raise ConfigError(str(path), issues)
        held = study.config.samples
        study = dataclasses.replace(study, total=MAX_SAMPLES, config=dataclasses.replace(
            study.config, samples=MAX_SAMPLES))
        return cls(study, held)

    def draw(self, rng: np.random.Generator) -> int:
        """A training episode's index: uniform over the indices after the held-out ones."""
        from fwa_mj.sweep.study import MAX_SAMPLES

        return int(rng.integers(self.held_out, MAX_SAMPLES))

    def episode(self, index: int) -> tuple[Scenario, dict[str, Any]]:
        """Sample `index`'s scenario and its parameter values by column name (ConfigError
        when the values make an invalid scenario, as a sweep's invalid sample)."""
        from fwa_mj.sweep.study import sample_scenario, sample_values

        _, values = sample_values(self.study, index)
        return sample_scenario(self.study, index), values
