"""Gymnasium environments of the rig (``pip install -e ".[gym]"``): train a policy on the
same closed loop ``fwa-mj run`` flies, then fly it with ``fwa-mj run`` as a controller.

Importing this package registers the ids (``import fwa_mj.envs``, or
``gymnasium.make("fwa_mj.envs:fwa_mj/Hover-v1")``, which imports it first)::

    fwa_mj/Hover-v1          scenarios/sweeps/hover_randomised.yaml: hold (0, 0, 1) m for
                             10 s from a random start, mass, wind and sensor noise, on the
                             scenario's plant (the flapping MuJoCo ornithopter)
    fwa_mj/HoverReduced-v1   the same episodes on the reduced plant (fast training)
    fwa_mj/AltitudeStep-v1   scenarios/paper_altitude_step.yaml: climb 5 m, 10 s
    fwa_mj/Spiral-v1         scenarios/paper_spiral_disturbed.yaml: the article's helix with
                             its Eq. 29 disturbance, 30 s
    fwa_mj/Scenario-v1       any scenario: scenario="name or file.yaml" (and/or
                             randomisation="sweep name or file.yaml")

Every id takes ``plant=`` (any registered plant; default the scenario's), ``overrides=``,
``randomisation=`` and ``reward=``; the conventions (observation, action, reward,
termination, randomisation) are :mod:`fwa_mj.envs.task`'s, documented in docs/rl.md.
``gymnasium.make_vec(id, num_envs=64)`` gives :class:`FlightVectorEnv` (the batched reduced
plant in numpy) for the ids that fly the reduced plant (VECTOR_IDS); Hover-v1 vectorises with
Gymnasium's own Sync/Async vector envs. The -v0 ids (a negative reward, unbounded float64
observations, no randomisation, the reduced plant whatever the scenario said) are gone: v1
changes what a policy learns, so the version changed. Importing :mod:`fwa_mj` never imports
Gymnasium.
"""

from __future__ import annotations

from typing import Any

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - exercised without the extra only
    raise ImportError("fwa_mj.envs needs Gymnasium: pip install -e \".[gym]\" "
                      "(or pip install 'gymnasium>=1.0')") from exc

from fwa_mj.envs.flight import FlightEnv, observation_vector
from fwa_mj.envs.task import (
    OBS_SIZE,
    OBSERVATION_LAYOUT,
    BoxAction,
    QuadraticReward,
    Randomisation,
    TrackingReward,
)
from fwa_mj.envs.vector import FlightVectorEnv

__all__ = ["FlightEnv", "FlightVectorEnv", "OBS_SIZE", "OBSERVATION_LAYOUT", "BoxAction",
           "QuadraticReward", "Randomisation", "TrackingReward", "observation_vector",
           "TASKS", "ENV_IDS", "VECTOR_IDS"]

#: the registered ids and their default arguments (Scenario-v1 needs scenario= or
#: randomisation=); every one flies its scenario's own plant unless it names one
TASKS: dict[str, dict[str, Any]] = {
    "fwa_mj/Hover-v1": {"randomisation": "hover_randomised"},
    "fwa_mj/HoverReduced-v1": {"randomisation": "hover_randomised", "plant": "reduced"},
    "fwa_mj/AltitudeStep-v1": {"scenario": "paper_altitude_step"},
    "fwa_mj/Spiral-v1": {"scenario": "paper_spiral_disturbed"},
    "fwa_mj/Scenario-v1": {},
}
ENV_IDS = tuple(TASKS)
#: the ids whose default plant is the reduced one: gymnasium.make_vec gives FlightVectorEnv
VECTOR_IDS = ("fwa_mj/HoverReduced-v1", "fwa_mj/AltitudeStep-v1", "fwa_mj/Spiral-v1",
              "fwa_mj/Scenario-v1")

for _id, _kwargs in TASKS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="fwa_mj.envs.flight:FlightEnv",
                           vector_entry_point=("fwa_mj.envs.vector:FlightVectorEnv"
                                               if _id in VECTOR_IDS else None),
                           kwargs=dict(_kwargs), disable_env_checker=False)
