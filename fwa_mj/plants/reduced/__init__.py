"""The article's reduced 6-DOF rigid-body plant as a component (``plant.kind: reduced``)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from fwa_mj.plants.reduced.config import ReducedPlantConfig, ReducedSettings
from fwa_mj.registry import PlantBuild, PlantComponent, register_plant

if TYPE_CHECKING:
    from fwa_mj.plants.reduced.plant import ReducedPlant

__all__ = ["ReducedPlantConfig", "ReducedSettings", "build"]


def build(b: PlantBuild) -> ReducedPlant:
    """The reduced plant of a scenario, flying the resolved (mismatched) aircraft."""
    from fwa_mj.plants.reduced.plant import ReducedPlant

    sc = b.scenario
    fl = sc.plant.mujoco.flapping if "mujoco" in sc.plant.components else None
    drawn = None if fl is None else dict(
        amplitude_rad=math.radians(fl.amplitude_deg), bias_rad=math.radians(fl.bias_deg),
        frequency_hz=sc.aircraft.flap_frequency_hz, hold=fl.hold)
    dist = b.disturbance
    return ReducedPlant(b.aircraft, sc.plant.limits, sc.control_period_s,
                        sc.plant.reduced.substeps, dist,
                        o1_body=bool(dist is not None and dist.o1_body), drawn_stroke=drawn)


register_plant(PlantComponent(
    name="reduced", doc="the article's 6-DOF rigid body (Eqs. 1-3, 9-11), RK4",
    settings=ReducedSettings, build=build))
