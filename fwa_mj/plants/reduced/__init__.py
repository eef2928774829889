"""The article's reduced 6-DOF rigid-body plant as a component (``plant.kind: reduced``)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from fwa_mj.plants.reduced.config import ReducedPlantConfig, ReducedSettings
from fwa_mj.registry import PlantBuild, PlantComponent, register_plant
from fwa_mj.schema import Issue

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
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
                        o1_body=bool(dist is not None and dist.o1_body), drawn_stroke=drawn,
                        imu_rate_hz=sc.sensors.imu.rate_hz if sc.sensors.imu.enabled else None,
                        wind=_wind(sc))


def _wind(sc: Scenario) -> object | None:
    """The ``wind:`` section's field (docs/design.md §13), or None without wind."""
    if not sc.wind.active:
        return None
    from fwa_mj.wind import WindModel

    return WindModel(sc.wind, sc.control_period_s, sc.seed)


def checks(sc: Scenario, scenario_dir: Path | None) -> list[Issue]:
    """An IMU needs a whole number of RK4 sub-steps per sample (docs/design.md §13)."""
    imu = sc.sensors.imu
    if not imu.enabled:
        return []
    every = sc.plant.reduced.substeps / (sc.control_period_s * imu.rate_hz)
    if abs(every - round(every)) <= 1e-9 * every and round(every) >= 1:
        return []
    return [Issue("plant.reduced.substeps", (
        f"expected a whole number of RK4 sub-steps per IMU sample (sensors.imu.rate_hz = "
        f"{imu.rate_hz:g} Hz, control_period_s = {sc.control_period_s:g} s), got "
        f"{sc.plant.reduced.substeps} sub-steps ({every:.6g} per sample)"))]


register_plant(PlantComponent(
    name="reduced", doc="the article's 6-DOF rigid body (Eqs. 1-3, 9-11), RK4",
    settings=ReducedSettings, build=build, checks=checks,
    outputs_doc="the reduced plant is a rigid body driven by a body wrench and has no "
    "actuators of its own yet; actuator commands ('flapping') fly on plant.kind: mujoco with "
    "plant.mujoco.actuation: flapping"))
