"""Gymnasium environments of the rig (``pip install -e ".[gym]"``): train a policy on the
same closed loop ``fwa-mj run`` flies, then fly it with ``fwa-mj run`` as a controller.

Importing this package registers the ids (``import fwa_mj.envs``, or
``gymnasium.make("fwa_mj.envs:fwa_mj/Hover-v0")``, which imports it first)::

    fwa_mj/Hover-v0          scenarios/mujoco_hover.yaml: hold (0, 0, 1) m, 10 s
    fwa_mj/AltitudeStep-v0   scenarios/paper_altitude_step.yaml: climb 5 m, 10 s
    fwa_mj/Spiral-v0         scenarios/paper_spiral_disturbed.yaml: the article's helix with
                             its Eq. 29 disturbance, 30 s
    fwa_mj/Scenario-v0       any scenario: scenario="name or file.yaml" (required)

Every id takes ``plant="reduced" | "mujoco"`` (default ``"reduced"``; any registered plant),
``overrides={"dotted.key": value}`` and the reward weights; spaces, reward and termination are
documented in :mod:`fwa_mj.envs.flight`. Importing :mod:`fwa_mj` never imports Gymnasium.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - exercised without the extra only
    raise ImportError("fwa_mj.envs needs Gymnasium: pip install -e \".[gym]\" "
                      "(or pip install 'gymnasium>=1.0')") from exc

from fwa_mj.envs.flight import OBS_SIZE, FlightEnv, observation_vector

__all__ = ["FlightEnv", "OBS_SIZE", "observation_vector", "ENV_IDS", "ENV_SCENARIOS"]

#: the registered ids and the shipped scenario each flies (None: given as scenario=)
ENV_SCENARIOS: dict[str, str | None] = {
    "fwa_mj/Hover-v0": "mujoco_hover",
    "fwa_mj/AltitudeStep-v0": "paper_altitude_step",
    "fwa_mj/Spiral-v0": "paper_spiral_disturbed",
    "fwa_mj/Scenario-v0": None,
}
ENV_IDS = tuple(ENV_SCENARIOS)

for _id, _scenario in ENV_SCENARIOS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="fwa_mj.envs.flight:FlightEnv",
                           kwargs={} if _scenario is None else {"scenario": _scenario},
                           disable_env_checker=False)
