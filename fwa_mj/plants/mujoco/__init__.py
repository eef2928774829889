"""The MuJoCo ornithopter plant as a component (``plant.kind: mujoco``): an MJCF aircraft whose
wings flap on hinges, with the article's aerodynamics written to ``xfrc_applied`` every
physics step (docs/design.md §9).

This module registers the component and holds its load-time checks; the plant itself
(:mod:`fwa_mj.plants.mujoco.plant`) is imported only when a plant is built, so reading a
scenario never pays MuJoCo's or numba's start-up.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fwa_mj.paths import data_root
from fwa_mj.plants.mujoco.commands import TRIM
from fwa_mj.plants.mujoco.config import (
    DEFAULT_MODEL,
    AeroConfig,
    FlappingConfig,
    MujocoPlantConfig,
    MujocoSettings,
    WindConfig,
    physics_step,
)
from fwa_mj.plants.mujoco.model.check import check_files, check_names, model_files
from fwa_mj.plants.mujoco.model.files import model_file
from fwa_mj.registry import PlantBuild, PlantComponent, register_plant
from fwa_mj.schema import Issue

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.mujoco.plant import MujocoPlant

__all__ = ["AeroConfig", "FlappingConfig", "MujocoPlantConfig", "MujocoSettings", "WindConfig",
           "DEFAULT_MODEL", "model_file", "build", "checks", "resolve"]

_KEY = "plant.mujoco.model"
#: physics steps per control period, at most (the reduced plant's substeps have the same cap)
MAX_STEPS_PER_PERIOD = 10_000


def build(b: PlantBuild) -> MujocoPlant:
    """The MuJoCo plant of a scenario, fitted to the resolved (mismatched) aircraft."""
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    sc = b.scenario
    wind = None
    if sc.wind.active:  # the top-level wind: section (docs/design.md §13)
        from fwa_mj.wind import WindModel

        wind = WindModel(sc.wind, sc.control_period_s, sc.seed).field
    return MujocoPlant(sc, disturbance=b.disturbance, wind=wind, aircraft=b.aircraft)


def resolve(sc: Scenario, scenario_dir: Path | None) -> Scenario:
    """Make a model path that is relative to the scenario's folder (or the working directory)
    absolute, so the resolved scenario flies the same file from anywhere; a shipped model
    keeps its short name."""
    written = Path(sc.plant.mujoco.model)
    path = model_file(written, scenario_dir)
    if written.is_absolute() or path == data_root() / written or not path.exists():
        return sc
    mj = dataclasses.replace(sc.plant.mujoco, model=str(path.resolve()))
    return dataclasses.replace(sc, plant=sc.plant.with_settings("mujoco", mujoco=mj))


def checks(sc: Scenario, scenario_dir: Path | None) -> list[Issue]:
    """The physics step divides the control period; the model exists and MuJoCo loads it."""
    issues: list[Issue] = []
    cfg = sc.plant.mujoco
    ts, dt = sc.control_period_s, physics_step(cfg)
    ratio = ts / dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        issues.append(Issue("plant.mujoco.timestep_s", (
            f"expected a timestep that divides control_period_s = {ts:g} s a whole number of "
            f"times, got {dt:g} s (ratio {ratio:.6g})")))
    elif ratio > MAX_STEPS_PER_PERIOD:  # a resource limit (docs/design.md, "Hostile input")
        issues.append(Issue("plant.mujoco.timestep_s", (
            f"expected at most {MAX_STEPS_PER_PERIOD} physics steps per control period, got "
            f"{ratio:.6g} (control_period_s = {ts:g} s / timestep_s = {dt:g} s)")))
    if cfg.coupling == "stage" and cfg.integrator != "RK4":
        issues.append(Issue("plant.mujoco.coupling", (
            f"expected auto or step with integrator {cfg.integrator}: stage coupling is built "
            f"for RK4 (the other integrators evaluate one stage a step), got stage")))
    imu = sc.sensors.imu
    if imu.enabled:
        every = 1.0 / (imu.rate_hz * dt)
        if abs(every - round(every)) > 1e-9 * every or round(every) < 1:
            issues.append(Issue("sensors.imu.rate_hz", (
                f"expected a rate giving a whole number of physics steps "
                f"(plant.mujoco.timestep_s = {dt:g} s) per IMU sample, got "
                f"{imu.rate_hz:g} Hz")))
    issues.extend(_check_inertia(sc))
    path = model_file(cfg.model, scenario_dir)
    if not path.exists():
        issues.append(Issue(_KEY, f"expected an MJCF file, got {str(path)!r} which does not "
                                  f"exist"))
    else:
        files = check_files(path)  # before MuJoCo opens anything: a FIFO would hang it
        issues.extend(files or _check_model(path, cfg.aero, imu=sc.sensors.imu.enabled))
    return issues


def _check_inertia(sc: Scenario) -> list[Issue]:
    """The aircraft the plant is fitted to must be one a rigid body can be: every principal
    moment at most the sum of the other two (Table 1 sits on the limit, Iz = Ix + Iy)."""
    from fwa_mj.config import resolved_aircraft

    ix, iy, iz = resolved_aircraft(sc).inertia_kgm2
    tol = 1e-9 * (ix + iy + iz)
    for name, a, b, c in (("Ix", ix, iy, iz), ("Iy", iy, iz, ix), ("Iz", iz, ix, iy)):
        if a > b + c + tol:
            return [Issue("plant.inertia_scale", (
                f"expected an inertia a rigid body can have, got {name} = {a:.4g} kg m^2 > "
                f"the sum of the other two ({b + c:.4g}) after aircraft.inertia_kgm2 x "
                f"plant.inertia_scale; the MuJoCo plant cannot be fitted to it (Table 1 is "
                f"planar: scale Ix and Iy with Iz, or keep Iz <= Ix + Iy)"))]
    return []


def _check_model(path: Path, aero: AeroConfig, *, imu: bool = False) -> list[Issue]:
    """Compile the MJCF once at load, so a broken model is bad input, not a crash mid-run; a
    model that lacks the rig's names is refused with them listed (model/check.py; the IMU's
    site and sensors only when `imu` is on)."""
    import mujoco

    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        first = " ".join(str(exc).split())[:300]
        return [Issue(_KEY, f"expected a valid MJCF model, got {str(path)!r}, which MuJoCo "
                            f"cannot load: {first}")]
    if not model.opt.timestep > 0:
        return [Issue(_KEY, f"expected a model whose <option timestep> is > 0, got "
                            f"{model.opt.timestep:g} in {str(path)!r} (the rig steps it at "
                            f"plant.mujoco.timestep_s, but a model file this wrong is refused)")]
    return check_names(model, path, aero, imu)


def _input_files(sc: Scenario) -> list[Path]:
    """The MJCF, its includes and its assets: what a run reads (hashed into the manifest)."""
    path = model_file(sc.plant.mujoco.model)
    return model_files(path) if path.is_file() else [path]


def _metrics(res: Any, window: Any) -> dict[str, Any]:
    from fwa_mj.plants.mujoco.analysis.feasibility import reference_feasibility
    from fwa_mj.plants.mujoco.metrics import actuation, wingbeat

    return {"wingbeat": wingbeat(res, window), "actuation": actuation(res, window),
            "reference_feasibility": reference_feasibility(res.scenario)}


def _warm_up() -> None:
    import fwa_mj.plants.mujoco.plant  # noqa: F401  (MuJoCo, numba kernels from the cache)


register_plant(PlantComponent(
    name="mujoco", doc="the MJCF ornithopter: flapping wings, blade-element aerodynamics",
    settings=MujocoSettings, build=build, checks=checks, resolve=resolve,
    input_files=_input_files, metrics=_metrics, warm_up=_warm_up, commands=(TRIM,),
    variants={"wrench": {"plant.mujoco.actuation": "wrench"},
              "flapping": {"plant.mujoco.actuation": "flapping"}}))
