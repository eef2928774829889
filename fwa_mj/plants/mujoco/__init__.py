"""The MuJoCo ornithopter plant as a component (``plant.kind: mujoco``): an MJCF aircraft whose
wings flap on hinges, with the article's aerodynamics written to ``xfrc_applied`` every
physics step (docs/design.md §9).

This module registers the component and holds its load-time checks and what it declares to
the rig: the controller outputs each actuation mode takes (a body wrench in both; the flapping
actuators' five settings in ``flapping``), those actuators and the aerodynamic database a
flight computer commanding them has. The plant itself (:mod:`fwa_mj.plants.mujoco.plant`) is
imported only when a plant is built, so reading a scenario never pays MuJoCo's or numba's
start-up.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fwa_mj.control.base import WRENCH, ActuatorSet
from fwa_mj.paths import data_root
from fwa_mj.plants.flapping import settings as flapping_settings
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
from fwa_mj.plants.mujoco.metrics import FLIGHT_METRICS
from fwa_mj.plants.mujoco.model.check import check_files, check_names, model_files
from fwa_mj.plants.mujoco.model.files import model_file
from fwa_mj.registry import MetricDoc, PlantBuild, PlantComponent, register_plant
from fwa_mj.schema import Issue

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.flapping.wrench_map import WrenchMap
    from fwa_mj.plants.mujoco.plant import MujocoPlant

__all__ = ["AeroConfig", "FlappingConfig", "MujocoPlantConfig", "MujocoSettings", "WindConfig",
           "DEFAULT_MODEL", "model_file", "build", "checks", "resolve"]

_KEY = "plant.mujoco.model"
#: physics steps per control period, at most (the reduced plant's substeps have the same cap)
MAX_STEPS_PER_PERIOD = 10_000


def build(b: PlantBuild) -> MujocoPlant:
    """The MuJoCo plant of a scenario, fitted to the resolved (mismatched) aircraft; in the
    flapping mode with its control allocator, made from the wind tunnel's (cached) map."""
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    sc = b.scenario
    wind = None
    if sc.wind.active:  # the top-level wind: section (docs/design.md §13)
        from fwa_mj.wind import WindModel

        wind = WindModel(sc.wind, sc.control_period_s, sc.seed).field
    allocator = None
    if sc.plant.mujoco.actuation == "flapping":
        from fwa_mj.plants.mujoco.analysis.tunnel import allocator_for

        allocator = allocator_for(sc)
    return MujocoPlant(sc, disturbance=b.disturbance, wind=wind, aircraft=b.aircraft,
                       allocator=allocator)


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


#: the keys _metrics writes (docs/reference/metrics.md; docs/design.md §9 and §12)
METRICS_DOC = (
    MetricDoc("wingbeat", "", "null on the reduced plant and when the window is too short; "
              "else the tracking error's amplitude at the flapping frequency (window)"),
    MetricDoc("wingbeat.frequency_hz", "Hz", "aircraft.flap_frequency_hz, where the "
              "amplitudes are taken"),
    MetricDoc("wingbeat.position_amplitude_m", "m", "amplitude at f of p_W - p_ref per axis"),
    MetricDoc("wingbeat.attitude_amplitude_rad", "rad", "amplitude at f of the attitude "
              "error {roll, pitch, yaw}"),
    MetricDoc("wingbeat.disturbance_amplitude_mps2", "m/s^2", "amplitude at f of the true "
              "total disturbance per channel (with a LESO)"),
    MetricDoc("wingbeat.eso_gain_at_wingbeat", "", "|LESO z3| / |true disturbance| at f per "
              "channel: how much of the beat the observer follows (with a LESO)"),
    MetricDoc("actuation", "", "null on the reduced plant; the MuJoCo plant's actuators in "
              "either mode (docs/design.md §12), per period over the window"),
    MetricDoc("actuation.mode", "", "plant.mujoco.actuation: wrench or flapping"),
    MetricDoc("actuation.saturation_fraction", "", "per actuator, the share of periods its "
              "command sat at a bound (null: the mode has no such actuator)"),
    MetricDoc("actuation.saturation_max_fraction", "", "the largest of those"),
    MetricDoc("actuation.saturation_max_actuator", "", "the actuator it belongs to"),
    MetricDoc("actuation.rate_limit_fraction", "", "per actuator, the share of time it moved "
              "at its rate limit (the tail servos; null for those without one)"),
    MetricDoc("actuation.rate_limit_max_fraction", "", "the largest of those"),
    MetricDoc("actuation.rate_limit_max_actuator", "", "the actuator it belongs to"),
    MetricDoc("actuation.torque_limit_fraction", "", "per flap hinge {flap_left, flap_right}, "
              "the share of physics steps its servo torque was at the drive's limit"),
    MetricDoc("actuation.torque_limit_max_fraction", "", "the largest of those"),
    MetricDoc("actuation.torque_limit_max_actuator", "", "the hinge it belongs to"),
    MetricDoc("actuation.residual_rms", "N, N m", "RMS per axis {Fx .. Mz} of the demanded "
              "body wrench minus what the actuators can give"),
    MetricDoc("actuation.residual_force_rms_N", "N", "norm of the force residual's RMS"),
    MetricDoc("actuation.residual_moment_rms_Nm", "N m", "norm of the moment residual's RMS"),
    MetricDoc("actuation.mean_power_W", "W", "mean mechanical power of each wing's servos "
              "{wing_left, wing_right} (joint torque x joint rate)"),
    MetricDoc("actuation.tail_deflection_rms_deg", "deg", "RMS deflection of {elevator, "
              "rudder} (flapping mode; null otherwise)"),
    MetricDoc("actuation.bank_mean_deg", "deg", "mean roll"),
    MetricDoc("actuation.bank_rms_deg", "deg", "RMS roll"),
    MetricDoc("actuation.coordinated_bank_deg", "deg", "atan(V^2 / (g r)) when the reference "
              "is a circle (null otherwise): the bank of a coordinated turn"),
    MetricDoc("actuation.airspeed_mean_mps", "m/s", "mean of the allocator's airspeed "
              "(flapping mode)"),
    MetricDoc("actuation.frequency_mean_hz", "Hz", "mean flap frequency achieved (flapping "
              "mode)"),
    *FLIGHT_METRICS,
    MetricDoc("reference_feasibility", "", "flapping mode: whether the aircraft can fly the "
              "reference (docs/aero_database.md, 'Reference feasibility'): feasible, and the "
              "reference's speed range, tightest turn (rate, bank, airspeed) and steepest climb "
              "and descent against the envelope, with notes saying what is not; null otherwise"),
)


def _metrics(res: Any, window: Any) -> dict[str, Any]:
    """wingbeat and actuation (with how the aircraft flew: fwa_mj/plants/mujoco/metrics.py
    flight); in flapping mode the control section's saturation share counts the actuators' own
    bounds."""
    from fwa_mj.plants.mujoco.analysis.feasibility import reference_feasibility
    from fwa_mj.plants.mujoco.metrics import actuation, control_saturation, flight, wingbeat

    act = actuation(res, window)
    if act is not None:
        act.update(flight(res, window))
    out: dict[str, Any] = {"wingbeat": wingbeat(res, window), "actuation": act,
                           "reference_feasibility": reference_feasibility(res.scenario)}
    control = control_saturation(res)
    if control is not None:
        out["control"] = control
    return out


#: what each actuation mode (plant.mujoco.actuation) takes from a controller
MODE_OUTPUTS: dict[str, tuple[str, ...]] = {"wrench": (WRENCH,),
                                            "flapping": (WRENCH, flapping_settings.OUTPUT)}


def _outputs(sc: Scenario) -> tuple[str, ...]:
    return MODE_OUTPUTS[sc.plant.mujoco.actuation]


def flapping_actuators(sc: Scenario) -> ActuatorSet:
    """The flapping mode's five settings as a flight computer knows them: the ranges,
    slews and rate limit of ``plant.mujoco.flapping_drive`` and ``plant.mujoco.tail``, and
    the values at t = 0 (the aircraft's frequency, the schedule's amplitude, the tail
    centred)."""
    import math

    mj = sc.plant.mujoco
    d, tail = mj.flapping_drive, mj.tail
    lo, hi = flapping_settings.bounds(d.frequency_range_hz, d.amplitude_range_deg,
                                      tail.range_deg)
    initial = flapping_settings.nominal(sc.aircraft.flap_frequency_hz,
                                        math.radians(mj.flapping.amplitude_deg), lo, hi)
    return flapping_settings.actuator_set(
        frequency_range_hz=d.frequency_range_hz, amplitude_range_deg=d.amplitude_range_deg,
        tail_range_deg=tail.range_deg, frequency_tau_s=d.frequency_tau_s,
        amplitude_tau_s=d.amplitude_tau_s, tail_rate_degps=tail.rate_degps,
        torque_limit_Nm=d.torque_limit_Nm, initial=initial)


def _actuators(sc: Scenario, output: str) -> ActuatorSet:
    if output != flapping_settings.OUTPUT or output not in _outputs(sc):
        raise ValueError(f"the MuJoCo plant with plant.mujoco.actuation: "
                         f"{sc.plant.mujoco.actuation} has no actuators {output!r}")
    return flapping_actuators(sc)


def _aero_database(sc: Scenario, output: str) -> WrenchMap | None:
    """The flapping mode's cycle-averaged wrench map, as the allocator has it (built, or read
    from the cache, with ``allocation.coefficients`` when the scenario gives them: the flight
    computer's model, not the plant's); None in wrench mode."""
    if sc.plant.mujoco.actuation != "flapping":
        return None
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    return load_or_build(sc)


def _warm_up() -> None:
    import fwa_mj.plants.mujoco.plant  # noqa: F401  (MuJoCo, numba kernels from the cache)


register_plant(PlantComponent(
    name="mujoco", doc="the MJCF ornithopter: flapping wings, blade-element aerodynamics",
    settings=MujocoSettings, build=build, checks=checks, resolve=resolve,
    input_files=_input_files, metrics=_metrics, metrics_doc=METRICS_DOC, warm_up=_warm_up,
    commands=(TRIM,),
    variants={"wrench": {"plant.mujoco.actuation": "wrench"},
              "flapping": {"plant.mujoco.actuation": "flapping"}},
    outputs=_outputs, outputs_key="plant.mujoco.actuation",
    outputs_doc="the MuJoCo plant takes a body wrench in both actuation modes, and the flap "
    "drive's and the tail's five settings directly (controller output 'flapping') with "
    "plant.mujoco.actuation: flapping",
    actuators=_actuators, aero_database=_aero_database))
