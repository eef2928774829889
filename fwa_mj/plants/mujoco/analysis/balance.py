"""Pitch balance of the flapping airframe (docs/design.md §12, "Pitch balance"):
``python tools/pitch_balance.py`` prints it, ``tests/test_pitch_balance.py`` holds the shipped
model to it.

An aircraft designer places the wing so that the aircraft trims at its cruise point with the
elevator centred, keeping the neutral point behind the centre of mass. Here that is a rule the
rig computes, never a number picked by flying scenarios:

**The beat-mean pitching moment about the centre of mass is zero at the cruise trim with zero
elevator**, where the cruise trim is the symmetric flap setting (frequency f, amplitude A on
both sides) that gives level flight at the cruise airspeed with the body level and both tail
surfaces centred: beat-mean F_z = m g and F_x = 0 (solved on the wrench map,
:mod:`fwa_mj.plants.flapping.wrench_map`).

Why a fore-and-aft shift of the wing does it exactly: with the body held (as the map and the
trim are measured) the wings' air velocities do not depend on where the hinge sits on the body
x axis, so moving both wings (hinge, strips and all) forward by dx keeps every force and
changes the moment about the centre of mass by ``Delta M_y = -dx F_z,wings`` (r x F with
Delta r = dx e_x). The shift that balances the trim is therefore

    dx = M_y,trim / F_z,wings,trim        (forward positive; M_y > 0 is nose-down, FLU)

one held-body beat at the trim, no search. The fuselage's inertial is refitted at load
(:func:`fwa_mj.plants.mujoco.plant._fit_fuselage`), so the composite centre of mass stays at
the ``com`` site: the shift stands for the battery moved aft as much as for the wing forward.

The controller's moment limits (``plant.limits.moment_Nm`` of the flapping scenarios) are the
allocator's authority about that trim, :func:`moment_authority`: per axis the largest moment of
either sign, added to the level (or banked: F_z = m g / cos(bank)) demand, that the allocator
meets with every other residual but F_y within the envelope's feasibility tolerance (1 % of
the weight, moments at 0.1 m); the smaller of the two signs, rounded down to 1e-3 N m. A limit
above it tells the controller's saturation model of moments that are not there; one below it
keeps authority from the controller that the tail and the amplitude asymmetry have.

Static pitch stability: the held aircraft at an angle of attack alpha (the headwind tilted,
``V (-cos alpha, 0, sin alpha)``, positive nose-up) at the trim settings. Stable when a
nose-up alpha brings a nose-down moment, ``dM_y/dalpha > 0`` (i.e. dC_m/dalpha < 0 in the
nose-up-positive convention); the neutral point lies ``dM_y/dalpha / dF_z/dalpha`` behind the
centre of mass (the static margin, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.flapping.wrench_map import WrenchMap

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["PitchBalance", "cruise_trim", "held_beat_mean", "moment_authority", "pitch_balance",
           "pitch_moment_table", "ALPHA_STEP_RAD", "BALANCE_TOLERANCE_NM"]

#: angle-of-attack step of the static-stability central difference
ALPHA_STEP_RAD = math.radians(2.0)
#: the balanced trim's pitching moment may be this far from zero: the envelope's feasibility
#: tolerance for moments, 1 % of the weight at 0.1 m
#: (fwa_mj.plants.mujoco.analysis.envelope.TOLERANCE)
BALANCE_TOLERANCE_NM = 0.01 * 0.6 * 9.8 * 0.1


@dataclass(frozen=True)
class PitchBalance:
    """The balance of one airframe at its cruise trim (module doc). settings (5,): f Hz, A_L,
    A_R, elevator, rudder rad; wrench (6,): the held aircraft's beat-mean wrench there (body,
    about the com, N and N m); wing_Fz_N: the wings' share of F_z; shift_m: the forward wing
    shift that zeroes M_y (already balanced: about 0); dMy_dalpha (N m/rad) and dFz_dalpha
    (N/rad) at the trim; static_margin_m: the neutral point's distance behind the com."""

    airspeed_mps: float
    settings: Array
    wrench: Array
    wing_Fz_N: float
    shift_m: float
    dMy_dalpha: float
    dFz_dalpha: float

    @property
    def pitch_moment_Nm(self) -> float:
        return float(self.wrench[4])

    @property
    def static_margin_m(self) -> float:
        return self.dMy_dalpha / self.dFz_dalpha

    @property
    def stable(self) -> bool:
        return self.dMy_dalpha > 0.0

    def as_dict(self) -> dict[str, Any]:
        return {"airspeed_mps": self.airspeed_mps,
                "frequency_hz": float(self.settings[0]),
                "amplitude_deg": math.degrees(float(self.settings[1])),
                "wrench": [float(v) for v in self.wrench], "wing_Fz_N": self.wing_Fz_N,
                "pitch_moment_Nm": self.pitch_moment_Nm, "shift_m": self.shift_m,
                "dMy_dalpha_Nm_per_rad": self.dMy_dalpha, "dFz_dalpha_N_per_rad": self.dFz_dalpha,
                "static_margin_m": self.static_margin_m, "stable": self.stable}


def _level_wrench(wmap: WrenchMap, V: float, f: float, A: float) -> Array:
    """(6,) the map's whole-aircraft wrench at symmetric (f, A), tail centred."""
    return wmap.wrench(V, np.array([f, A, A, 0.0, 0.0]))


def cruise_trim(wmap: WrenchMap, V: float, weight_N: float, lower: Array,
                upper: Array) -> Array:
    """(5,) the cruise trim settings (module doc): symmetric (f, A) within the bounds with
    F_z = weight and F_x = 0 on the map at airspeed V, both surfaces centred. Solved by
    bounded least squares from the best point of a grid; raises ValueError when no setting
    within the bounds meets both within 1 % of the weight (no level trim at V)."""
    from scipy.optimize import least_squares

    def res(x: Array) -> Array:
        w = _level_wrench(wmap, V, float(x[0]), float(x[1]))
        return np.array([w[0], w[2] - weight_N]) / weight_N

    grid = [(float(f), float(a)) for f in np.linspace(lower[0], upper[0], 25)
            for a in np.linspace(lower[1], upper[1], 25)]
    x0 = min(grid, key=lambda x: float(np.sum(res(np.array(x)) ** 2)))
    sol = least_squares(res, np.array(x0), bounds=(lower[:2], upper[:2]), xtol=1e-12,
                        ftol=1e-12, gtol=1e-12)
    if np.max(np.abs(sol.fun)) > 0.01:
        raise ValueError(f"no level trim at {V:g} m/s with the tail centred (residual "
                         f"F_x, F_z = {sol.fun * weight_N} N)")
    f, A = (float(v) for v in sol.x)
    return np.array([f, A, A, 0.0, 0.0])


class _Tunnel:
    """The wind-tunnel plant of the map
    (:func:`fwa_mj.plants.mujoco.analysis.tunnel.build_wrench_map`), for held-body beats at any
    settings and airflow."""

    def __init__(self, sc: Scenario):
        from fwa_mj.plants.mujoco.analysis.tunnel import _tunnel_scenario, _wing_masks
        from fwa_mj.plants.mujoco.plant import MujocoPlant

        self.plant = MujocoPlant(_tunnel_scenario(sc), wind_tunnel=True)
        self.wings = np.logical_or(*(_wing_masks(self.plant.elements.names)[w]
                                     for w in ("wing_left", "wing_right")))

    def beat(self, u: Array, wind_W: Array) -> tuple[Array, Array]:
        """(6,) whole aircraft and (6,) wings: beat-mean wrench (body = world, about the com)
        over the second beat at settings u in the uniform wind wind_W (m/s)."""
        from fwa_mj.plants.base import PlantState
        from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
        from fwa_mj.plants.mujoco.analysis.trim import zoh_mean
        from fwa_mj.plants.mujoco.analysis.tunnel import element_wrench

        p = self.plant
        act = p.actuation
        assert isinstance(act, FlappingActuation)
        dt = p.timestep_s
        beat = 1.0 / float(u[0])
        n = int(math.ceil(2.0 * beat / dt)) + 1
        k0 = int(math.floor(beat / dt))
        rec = np.zeros((n - k0, p.elements.count, 6))
        p.reset(PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]),
                           np.zeros(3)))
        act.set_settings(np.asarray(u, dtype=float), immediate=True)
        p.hold_run(k0, wind_W=wind_W)
        p.hold_run(n - k0, wind_W=wind_W, elements=rec)
        t0, t1 = beat - k0 * dt, 2.0 * beat - k0 * dt
        every = np.ones(p.elements.count, dtype=bool)
        return (zoh_mean(element_wrench(rec, every), dt, t0, t1),
                zoh_mean(element_wrench(rec, self.wings), dt, t0, t1))


def held_beat_mean(sc: Scenario, u: Array, V: float, alpha_rad: float = 0.0
                   ) -> tuple[Array, Array]:
    """(whole aircraft, wings): each (6,) beat-mean wrench of `sc`'s aircraft held level in a
    headwind V at angle of attack alpha_rad (module doc), settings u (5,)."""
    return _Tunnel(sc).beat(u, _airflow(V, alpha_rad))


def _airflow(V: float, alpha_rad: float) -> Array:
    return V * np.array([-math.cos(alpha_rad), 0.0, math.sin(alpha_rad)])


def pitch_balance(sc: Scenario, airspeed_mps: float | None = None) -> PitchBalance:
    """The pitch balance of `sc`'s flapping airframe at the cruise airspeed (default: the
    reference's mean horizontal speed; module doc)."""
    import dataclasses

    from fwa_mj.config import resolved_aircraft
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
    from fwa_mj.plants.mujoco.analysis.trim import reference_speed
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    mj = dataclasses.replace(sc.plant.mujoco, actuation="flapping")
    sc = dataclasses.replace(sc, plant=sc.plant.with_settings("mujoco", mujoco=mj))
    V = reference_speed(sc) if airspeed_mps is None else float(airspeed_mps)
    ac = resolved_aircraft(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    u = cruise_trim(load_or_build(sc), V, ac.mass_kg * ac.gravity_mps2, lo, hi)
    tunnel = _Tunnel(sc)
    whole, wings = tunnel.beat(u, _airflow(V, 0.0))
    up, _ = tunnel.beat(u, _airflow(V, ALPHA_STEP_RAD))
    down, _ = tunnel.beat(u, _airflow(V, -ALPHA_STEP_RAD))
    d = (up - down) / (2.0 * ALPHA_STEP_RAD)
    return PitchBalance(V, u, whole, float(wings[2]), float(whole[4] / wings[2]),
                        float(d[4]), float(d[2]))


def moment_authority(wmap: WrenchMap, V: float, weight_N: float, lower: Array, upper: Array,
                     *, bank_rad: float = 0.0, iterations: int = 20) -> Array:
    """(3,) roll, pitch, yaw authority (N m) of the allocator at the cruise trim of airspeed V
    (module doc), for a level turn at bank bank_rad (lift demand weight / cos(bank));
    bisection on each axis and sign, `iterations` halvings of [0, 0.5] N m, rounded down to
    1e-3 N m."""
    from fwa_mj.plants.flapping.allocator import MOMENT_ARM_M, Allocator
    from fwa_mj.plants.mujoco.analysis.envelope import TOLERANCE

    alloc = Allocator(wmap, lower, upper)
    u0 = cruise_trim(wmap, V, weight_N, lower, upper)
    base = np.array([0.0, 0.0, weight_N / math.cos(bank_rad), 0.0, 0.0, 0.0])
    air = np.array([-V, 0.0, 0.0])
    tol_F, tol_M = TOLERANCE * weight_N, TOLERANCE * weight_N * MOMENT_ARM_M

    def met(axis: int, moment: float) -> bool:
        d = base.copy()
        d[axis] = moment
        r = alloc.allocate(d, air, u0).residual
        return bool(np.all(np.abs(r[[0, 2]]) <= tol_F) and np.all(np.abs(r[3:6]) <= tol_M))

    out = np.zeros(3)
    for i, axis in enumerate((3, 4, 5)):
        worst = math.inf
        for sign in (1.0, -1.0):
            a, b = 0.0, 0.5
            for _ in range(iterations):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if met(axis, sign * mid) else (a, mid)
            worst = min(worst, a)
        out[i] = math.floor(worst * 1e3) / 1e3
    return out


def pitch_moment_table(wmap: WrenchMap, speeds_mps: Any, frequencies_hz: Any,
                       amplitude_rad: float) -> Array:
    """(n_V, n_f, 3) the map's beat-mean (F_x N, F_z N, M_y N m) of the whole aircraft at
    symmetric amplitude amplitude_rad, zero elevator and rudder: the pitch balance over the
    map (docs/design.md §12)."""
    out = np.zeros((len(speeds_mps), len(frequencies_hz), 3))
    for i, V in enumerate(speeds_mps):
        for j, f in enumerate(frequencies_hz):
            w = _level_wrench(wmap, float(V), float(f), amplitude_rad)
            out[i, j] = w[[0, 2, 4]]
    return out

