"""Can the flapping aircraft fly the reference? (docs/aero_database.md, "Reference
feasibility"): the reference's speed, turn rate (and the bank it implies) and climb rate,
compared with the envelope of the plant it flies on, before any flight.

The reference is sampled over the run (every control period, at most _SAMPLES points). From
each sample's velocity v and acceleration a (world frame, by central differences of v over one
period):

- speed: the horizontal speed |v_xy| (the reference flies no wind: its ground speed is the
  airspeed the envelope is read at, the scenario's wind aside);
- turn rate: the heading rate (v_x a_y - v_y a_x) / |v_xy|^2, and the bank of a coordinated
  turn at that speed, atan(V omega / g);
- climb rate: v_z.

Each is checked on the scenario's wrench map at the worst sample: every speed within the
level-flight range with the body pitch free (:func:`fwa_mj.plants.mujoco.analysis.envelope
.level_range`); the fastest turn a steady coordinated turn at its speed
(:func:`fwa_mj.plants.flapping.solve.turn_trim`); the steepest climb and descent steady trims
at their speed (:meth:`WrenchMap.trim` with the flight path angle asin(v_z / V)). The verdict
is a report, never a refusal: the flight runs whatever it says.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from fwa_mj.plants.flapping.solve import turn_trim

if TYPE_CHECKING:
    from fwa_mj.config import Scenario
    from fwa_mj.plants.flapping.wrench_map import WrenchMap

__all__ = ["reference_feasibility", "reference_demands"]

#: the most reference samples read
_SAMPLES = 4000
#: speeds the level-flight range is bracketed on, m/s step
_SPEED_STEP = 0.5
#: below this horizontal speed a sample's heading rate is not a turn (hover, a vertical step)
_MIN_TURN_SPEED = 0.1


def reference_demands(sc: Scenario) -> dict[str, np.ndarray] | None:
    """(n,) arrays of the reference over the run: speed_mps (horizontal), turn_rate_radps
    (heading rate, > 0 to the left), climb_mps (module doc); None without a reference."""
    from fwa_mj.references import make_reference

    if sc.reference is None:
        return None
    ref = make_reference(sc.reference)
    dt = sc.control_period_s
    n = int(min(_SAMPLES, max(2, round(sc.duration_s / dt))))
    ts = np.linspace(0.0, sc.duration_s, n)
    v = np.array([ref.sample(float(t)).v_W for t in ts])
    a = (np.array([ref.sample(float(t) + dt).v_W for t in ts])
         - np.array([ref.sample(max(0.0, float(t) - dt)).v_W for t in ts]))
    a /= np.where(ts > 0.0, 2.0 * dt, dt)[:, None]
    speed = np.hypot(v[:, 0], v[:, 1])
    rate = np.where(speed > _MIN_TURN_SPEED,
                    (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.maximum(speed, 1e-9) ** 2, 0.0)
    return {"speed_mps": speed, "turn_rate_radps": rate, "climb_mps": v[:, 2]}


def reference_feasibility(sc: Scenario, wmap: WrenchMap | None = None
                          ) -> dict[str, Any] | None:
    """The verdict (module doc) for a MuJoCo scenario flown in flapping mode, as
    metrics.json's ``reference_feasibility``: feasible (all three), and per quantity the
    reference's worst value, the envelope's limit there and whether it is within; notes say
    what is not. None for other plants and modes, or without a reference."""
    from fwa_mj.plants.mujoco.analysis.envelope import level_range
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    if sc.plant.kind != "mujoco" or sc.plant.mujoco.actuation != "flapping":
        return None
    d = reference_demands(sc)
    if d is None:
        return None
    m = load_or_build(sc) if wmap is None else wmap
    speeds = list(np.arange(0.0, float(m.airspeeds[-1]) + 1e-9, _SPEED_STEP))
    rng = level_range(m, speeds, [m.trim(float(V)).feasible for V in speeds])
    V, rate, climb = d["speed_mps"], d["turn_rate_radps"], d["climb_mps"]
    notes: list[str] = []
    v_lo, v_hi = float(V.min()), float(V.max())
    speed_ok = rng is not None and rng[0] <= v_lo and v_hi <= rng[1]
    if not speed_ok:
        notes.append("no steady level flight at all" if rng is None else
                     f"reference speed {v_lo:.2f}-{v_hi:.2f} m/s outside the level-flight "
                     f"range {rng[0]:.2f}-{rng[1]:.2f} m/s")
    i = int(np.argmax(np.abs(rate)))
    g = m.gravity_mps2
    bank = math.degrees(math.atan(float(V[i]) * abs(float(rate[i])) / g))
    turn_ok = True
    if abs(float(rate[i])) > 1e-4:
        turn_ok = bool(turn_trim(m, float(V[i]), abs(float(rate[i]))).feasible)
        if not turn_ok:
            notes.append(f"no steady coordinated turn at {abs(float(rate[i])):.3f} rad/s "
                         f"(bank {bank:.1f} deg) at {float(V[i]):.2f} m/s")
    climbs: dict[str, Any] = {}
    climb_ok = True
    for name, j in (("climb", int(np.argmax(climb))), ("descent", int(np.argmin(climb)))):
        vz, vh = float(climb[j]), float(V[j])
        if (name == "climb" and vz <= 1e-6) or (name == "descent" and vz >= -1e-6):
            climbs[name] = None
            continue
        along = math.hypot(vh, vz)
        ok = bool(m.trim(along, gamma_rad=math.atan2(vz, vh)).feasible)
        climbs[name] = {"climb_mps": vz, "airspeed_mps": along, "feasible": ok}
        if not ok:
            climb_ok = False
            notes.append(f"no steady {name} at {vz:+.2f} m/s at {along:.2f} m/s airspeed")
    return {"feasible": bool(speed_ok and turn_ok and climb_ok),
            "speed_mps": {"min": v_lo, "max": v_hi, "feasible": bool(speed_ok)},
            "level_range_mps": None if rng is None else [rng[0], rng[1]],
            "turn": {"rate_radps": float(rate[i]), "bank_deg": bank,
                     "airspeed_mps": float(V[i]), "feasible": turn_ok},
            "climb": {**climbs, "feasible": climb_ok},
            "map_key": m.key, "notes": notes}

