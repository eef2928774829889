"""The virtual wind tunnel of the flapping actuation (docs/design.md §12): the MuJoCo plant held
level at the origin in a steady airflow (:meth:`fwa_mj.plants.mujoco.plant.MujocoPlant.hold_run`
on a plant without an allocator) builds the cycle-averaged wrench map
(:class:`fwa_mj.plants.flapping.wrench_map.WrenchMap`) from the plant's own aerodynamic
kernel, and the allocator of a flapping-mode scenario is made from it (:func:`allocator_for`).

Built at load and cached on disk (``.npz``) under a key that hashes everything it depends on:
the model file's bytes, the aircraft, the aerodynamic settings, the wing schedule, the drive and
tail settings, the timestep and integrator and the grid. ``allocation.coefficients`` builds the
map with another wing coefficient set than the plant flies (allocation model mismatch).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.flapping.allocator import Allocator
from fwa_mj.plants.flapping.cache import cache_dir
from fwa_mj.plants.flapping.wrench_map import MAP_VERSION, WrenchMap

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["build_wrench_map", "load_or_build", "allocator_for", "map_key", "element_wrench"]

#: the body rate of the rotary balance the rate derivatives are measured with (+- about
#: each body axis), rad/s: about the rates of the shipped turn (yaw 0.5 rad/s)
RATE_STEP_RADPS = 0.5


def _tunnel_scenario(sc: Scenario) -> Scenario:
    """The scenario the map is built on: the MuJoCo plant in flapping mode, no disturbance,
    no wind, held at the origin level; the map's coefficient set when one is given."""
    from fwa_mj.config import DisturbanceConfig, InitialConfig

    mj = sc.plant.mujoco
    coef = mj.allocation.coefficients or mj.aero.coefficients
    mj = dataclasses.replace(mj, actuation="flapping",
                             aero=dataclasses.replace(mj.aero, coefficients=coef),
                             wind=dataclasses.replace(mj.wind, terms=()))
    plant = sc.plant.with_settings("mujoco", mujoco=mj)
    plant = dataclasses.replace(plant, kind="mujoco")
    return dataclasses.replace(sc, plant=plant, disturbance=DisturbanceConfig(),
                               initial=InitialConfig())


def _grids(sc: Scenario) -> tuple[Array, Array, Array, Array]:
    mj = sc.plant.mujoco
    a, d, t = mj.allocation, mj.flapping_drive, mj.tail
    V = np.linspace(0.0, a.max_airspeed_mps, a.airspeed_points)
    f_lo, f_hi = d.frequency_range_hz
    a_lo, a_hi = d.amplitude_range_deg
    f = np.linspace(float(f_lo), float(f_hi), a.frequency_points)
    A = np.radians(np.linspace(float(a_lo), float(a_hi), a.amplitude_points))
    r = math.radians(t.range_deg)
    return V, f, A, np.linspace(-r, r, a.deflection_points)


def map_key(sc: Scenario) -> str:
    """sha256 of everything the map of `sc` depends on (module doc)."""
    from fwa_mj.config import resolved_aircraft
    from fwa_mj.plants.mujoco.config import physics_step, stage_coupled
    from fwa_mj.plants.mujoco.model.files import model_file

    t = _tunnel_scenario(sc)
    mj = t.plant.mujoco
    parts: dict[str, Any] = {
        "version": MAP_VERSION,
        "model_sha256": hashlib.sha256(model_file(mj.model).read_bytes()).hexdigest(),
        "aircraft": dataclasses.asdict(resolved_aircraft(t)),
        "aero": dataclasses.asdict(mj.aero), "flapping": dataclasses.asdict(mj.flapping),
        "drive": dataclasses.asdict(mj.flapping_drive), "tail": dataclasses.asdict(mj.tail),
        "grid": {k: v for k, v in dataclasses.asdict(mj.allocation).items()
                 if k not in ("cache_dir", "body_rates")},  # how the map is used, not built
        "timestep_s": physics_step(mj), "integrator": mj.integrator,
        "coupling": "stage" if stage_coupled(mj) else "step",
        "control_period_s": t.control_period_s,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()


def _wing_masks(names: tuple[str, ...]) -> dict[str, NDArray[np.bool_]]:
    arr = np.array(names)
    return {"wing_left": np.char.startswith(arr, "wing_left"),
            "wing_right": np.char.startswith(arr, "wing_right"),
            "elevator": arr == "tail_horizontal", "rudder": arr == "tail_vertical",
            "fuselage": arr == "fuselage"}


def element_wrench(rec: Array, mask: NDArray[np.bool_]) -> Array:
    """(n, 6) force and moment about the origin (the held com) of the masked elements of a
    :meth:`hold_run` element record rec (n, ne, 6: force, point)."""
    F = rec[:, mask, 0:3]
    r = rec[:, mask, 3:6]
    return np.concatenate([F.sum(axis=1), np.cross(r, F).sum(axis=1)], axis=1)


def _unstable_tunnel(sc: Scenario, tables: list[str]) -> Exception:
    """The bad-input error of a wind tunnel that went unstable (a physics step too coarse)."""
    from fwa_mj.plants.mujoco.config import physics_step
    from fwa_mj.schema import ConfigError, Issue

    mj = sc.plant.mujoco
    return ConfigError(sc.name, [Issue("plant.mujoco.timestep_s", (
        f"the wrench map's virtual wind tunnel went unstable at a {physics_step(mj) * 1e3:g} ms "
        f"{mj.integrator} step (non-finite {', '.join(tables)}); fly a smaller physics step "
        f"(docs/timestep_study.md)"))])


def build_wrench_map(sc: Scenario) -> WrenchMap:
    """Build the map of `sc` in the virtual wind tunnel (no cache; see :func:`load_or_build`).

    Wings: for every airspeed, frequency and amplitude, both wings flap at that setting with
    the body held level at the origin in a headwind V; the left wing's wrench is averaged
    (zero-order hold, as MuJoCo receives it) over the second beat (the first settles the
    servos). Tail and fuselage have no wingbeat: their wrench is read after a few steps at each
    deflection.
    """
    from fwa_mj.plants.base import PlantState
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
    from fwa_mj.plants.mujoco.analysis.trim import zoh_mean
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    t0 = time.perf_counter()
    t = _tunnel_scenario(sc)
    plant = MujocoPlant(t, wind_tunnel=True)
    act = plant.actuation
    assert isinstance(act, FlappingActuation)
    Vg, fg, Ag, dg = _grids(t)
    masks = _wing_masks(plant.elements.names)
    ne = plant.elements.count
    dt = plant.timestep_s
    rest = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
    u0 = act.nominal()
    wing = np.zeros((Vg.size, fg.size, Ag.size, 6))
    power = np.zeros((Vg.size, fg.size, Ag.size))
    for i, V in enumerate(Vg):
        wind = np.array([-V, 0.0, 0.0])
        for j, f in enumerate(fg):
            beat = 1.0 / f
            n = int(math.ceil(2.0 * beat / dt)) + 1
            k0 = int(math.floor(beat / dt))  # the settling steps
            rec = np.zeros((n - k0, ne, 6))
            for k, A in enumerate(Ag):
                plant.reset(rest)
                act.set_settings(np.array([f, A, A, 0.0, 0.0]), immediate=True)
                plant.hold_run(k0, wind_W=wind)
                act.clear_work()
                plant.hold_run(n - k0, wind_W=wind, elements=rec)
                wing[i, j, k] = zoh_mean(element_wrench(rec, masks["wing_left"]), dt,
                                         beat - k0 * dt, 2.0 * beat - k0 * dt)
                power[i, j, k] = float(act.work()[[0, 2]].sum()) / ((n - k0) * dt)
                if not (np.all(np.isfinite(wing[i, j, k])) and math.isfinite(power[i, j, k])):
                    raise _unstable_tunnel(sc, ["wing_left", "power"])  # stop at the first
    elev = np.zeros((Vg.size, dg.size, 6))
    rud = np.zeros((Vg.size, dg.size, 6))
    fus = np.zeros((Vg.size, 6))
    steps = 4
    rec = np.zeros((steps, ne, 6))
    for i, V in enumerate(Vg):
        for j, d in enumerate(dg):
            plant.reset(rest)
            act.set_settings(np.array([u0[0], u0[1], u0[2], d, d]), immediate=True)
            plant.hold_run(steps, wind_W=np.array([-V, 0.0, 0.0]), elements=rec)
            elev[i, j] = element_wrench(rec, masks["elevator"])[-1]
            rud[i, j] = element_wrench(rec, masks["rudder"])[-1]
            fus[i] = element_wrench(rec, masks["fuselage"])[-1]
    rates = _rate_derivatives(plant, act, Vg, u0)
    return WrenchMap(Vg, fg, Ag, dg, wing, elev, rud, fus, power, map_key(sc),
                     time.perf_counter() - t0, rates)


def _rate_derivatives(plant: Any, act: Any, Vg: Array, u0: Array) -> Array:
    """(nV, 6, 3) dW/d omega_B per airspeed: the whole aircraft's beat-mean aerodynamic wrench
    with the body held level in the headwind V and turning at +-RATE_STEP_RADPS about each
    body axis (a rotary balance, :meth:`MujocoPlant.hold_run` with ``omega_B``), by central
    differences, at the nominal drive settings u0 (the second beat, as the wing table)."""
    from fwa_mj.plants.base import PlantState
    from fwa_mj.plants.mujoco.analysis.trim import zoh_mean

    dt = plant.timestep_s
    ne = plant.elements.count
    every = np.ones(ne, dtype=bool)
    rest = PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))
    beat = 1.0 / float(u0[0])
    n = int(math.ceil(2.0 * beat / dt)) + 1
    k0 = int(math.floor(beat / dt))
    rec = np.zeros((n - k0, ne, 6))
    rates = np.zeros((Vg.size, 6, 3))
    for i, V in enumerate(Vg):
        wind = np.array([-V, 0.0, 0.0])
        for axis in range(3):
            means = []
            for sign in (1.0, -1.0):
                omega = np.zeros(3)
                omega[axis] = sign * RATE_STEP_RADPS
                plant.reset(rest)
                act.set_settings(u0, immediate=True)
                plant.hold_run(k0, wind_W=wind, omega_B=omega)
                plant.hold_run(n - k0, wind_W=wind, elements=rec, omega_B=omega)
                means.append(zoh_mean(element_wrench(rec, every), dt, beat - k0 * dt,
                                      2.0 * beat - k0 * dt))
            rates[i, :, axis] = (means[0] - means[1]) / (2.0 * RATE_STEP_RADPS)
    return rates


def load_or_build(sc: Scenario, *, use_cache: bool = True) -> WrenchMap:
    """The map of `sc` from the cache (keyed by :func:`map_key`), else built and cached."""
    key = map_key(sc)
    path = cache_dir(sc.plant.mujoco.allocation.cache_dir) / f"{key[:32]}.npz"
    if use_cache:
        cached = WrenchMap.load(path)
        if cached is not None and cached.key == key:
            return cached
    wmap = build_wrench_map(sc)
    bad = [name for name in ("wing_left", "elevator", "rudder", "fuselage", "power", "rates")
           if not np.all(np.isfinite(getattr(wmap, name)))]
    if bad:  # never cached, never handed to the allocator (whose solve would raise)
        raise _unstable_tunnel(sc, bad)
    try:
        wmap.save(path)
    except OSError:
        pass  # a read-only cache folder costs a rebuild next time, never the run
    return wmap


def allocator_for(sc: Scenario) -> Allocator:
    """The allocator of a flapping-mode scenario: its map (cached) and its settings' bounds."""
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation

    wmap = load_or_build(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    return Allocator(wmap, lo, hi)
