"""Flight envelope of the flapping aircraft (``fwa-mj trim SCENARIO --envelope``,
docs/design.md §12): over airspeed from 0 to the map's maximum, the settings for steady level
flight at the least mechanical power, whether there are any, the margin left on every
actuator, and the hover verdict.

Everything comes from the scenario's wrench map (:mod:`fwa_mj.plants.flapping.wrench_map`; the
body held level, airflow along body x): level flight at airspeed V is
``W(V, u) = (0, 0, m g, 0, 0, 0)`` on the axes the aircraft can act on (F_x, F_z, and the
pitch, roll and yaw moments; F_y is the map's own, zero for symmetric settings). Candidates: a
grid over frequency, amplitude (both sides equal) and elevator, each refined by the allocator
(:class:`fwa_mj.plants.flapping.allocator.Allocator`) towards the level demand; a candidate is
*feasible* when every force residual is within :data:`TOLERANCE` of the weight and every moment
residual within TOLERANCE of the weight times
:data:`fwa_mj.plants.flapping.allocator.MOMENT_ARM_M`. Among the feasible ones the least power
(the map's servo power) wins. Margin: per setting, the distance to its nearer bound as a
fraction of its range (0: at a bound).

What it cannot say: the map knows no angle of attack, so trim with the body pitched (the way
an aircraft normally trims speed) is outside it; the wingbeat's ripple is not in a
beat-average.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.flapping.allocator import MOMENT_ARM_M, Allocator
from fwa_mj.plants.flapping.settings import SETTINGS
from fwa_mj.plants.flapping.wrench_map import MIRROR, WrenchMap
from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["EnvelopePoint", "Envelope", "flight_envelope", "TOLERANCE"]

#: residual allowed for a feasible level trim, as a fraction of the weight
TOLERANCE = 0.01
_GRID_F, _GRID_A, _GRID_E = 13, 23, 13  # candidate grid (frequency, amplitude, elevator)
_REFINE = 6  # best grid candidates refined by the allocator


@dataclass(frozen=True)
class EnvelopePoint:
    """Level flight at one airspeed: feasible; settings (5,) f Hz, A_L, A_R, elevator, rudder
    rad (the least-power feasible ones, else the least-residual ones); residual (6,) N, N m;
    power_W the map's servo power there; margin (5,) per setting, fraction of its range."""

    airspeed_mps: float
    feasible: bool
    settings: Array
    residual: Array
    power_W: float
    margin: Array

    def as_dict(self) -> dict[str, Any]:
        return {"airspeed_mps": self.airspeed_mps, "feasible": self.feasible,
                "settings": {"frequency_hz": float(self.settings[0]),
                             **{n + "_deg": math.degrees(float(v))
                                for n, v in zip(SETTINGS[1:], self.settings[1:], strict=True)}},
                "residual": dict(zip(("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm"),
                                     (float(v) for v in self.residual), strict=True)),
                "power_W": self.power_W,
                "margin": dict(zip(SETTINGS, (float(v) for v in self.margin), strict=True))}


@dataclass(frozen=True)
class Envelope:
    """The envelope of one scenario's aircraft; map_key: the wrench map it was computed from."""

    scenario: str
    weight_N: float
    points: tuple[EnvelopePoint, ...]
    map_key: str

    @property
    def hover_feasible(self) -> bool:
        return bool(self.points and self.points[0].airspeed_mps == 0.0
                    and self.points[0].feasible)

    @property
    def min_level_speed_mps(self) -> float | None:
        """The lowest airspeed with a feasible level trim (None: none)."""
        ok = [p.airspeed_mps for p in self.points if p.feasible]
        return min(ok) if ok else None

    def format(self) -> str:
        lines = [f"Flight envelope: scenario {self.scenario!r}, weight {self.weight_N:.3f} N, "
                 f"body level, map {self.map_key[:12]}",
                 f"  feasible: every residual within {100 * TOLERANCE:g} % of the weight "
                 f"(moments at {MOMENT_ARM_M:g} m); least mechanical power among them",
                 "",
                 f"  {'V m/s':>6} {'level':>6} {'f Hz':>6} {'A_L deg':>8} {'A_R deg':>8} "
                 f"{'elev deg':>9} {'rud deg':>8} {'power W':>8}  {'res Fx':>7} {'res Fz':>7}"
                 f" {'res My':>7}  min margin"]
        for p in self.points:
            u = p.settings
            lines.append(
                f"  {p.airspeed_mps:>6.2f} {'yes' if p.feasible else 'no':>6} {u[0]:>6.2f} "
                f"{math.degrees(u[1]):>8.1f} {math.degrees(u[2]):>8.1f} "
                f"{math.degrees(u[3]):>9.1f} {math.degrees(u[4]):>8.1f} {p.power_W:>8.1f}  "
                f"{p.residual[0]:>+7.2f} {p.residual[2]:>+7.2f} {p.residual[4]:>+7.3f}  "
                f"{SETTINGS[int(np.argmin(p.margin))]} {float(np.min(p.margin)):.2f}")
        v = self.min_level_speed_mps
        lines += ["", f"  hover: {'feasible' if self.hover_feasible else 'not feasible'}; "
                      f"lowest level speed: {'none' if v is None else f'{v:.2f} m/s'}",
                  "  (the map has no angle-of-attack axis: a pitched body's trim is not in "
                  "it; docs/design.md §12)"]
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "weight_N": self.weight_N, "map_key": self.map_key,
                "tolerance_of_weight": TOLERANCE, "hover_feasible": self.hover_feasible,
                "min_level_speed_mps": self.min_level_speed_mps,
                "points": [p.as_dict() for p in self.points]}

    def write(self, folder: Path) -> list[Path]:
        """<scenario>.envelope.json and, when matplotlib is installed, .envelope.png."""
        folder.mkdir(parents=True, exist_ok=True)
        js = folder / f"{self.scenario}.envelope.json"
        js.write_text(json.dumps(self.as_dict(), indent=2) + "\n")
        out = [js]
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            return out
        V = np.array([p.airspeed_mps for p in self.points])
        ok = np.array([p.feasible for p in self.points])
        fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
        ax[0].plot(V, [p.settings[0] for p in self.points], "o-", label="f (Hz)")
        ax[0].plot(V, [math.degrees(p.settings[1]) / 10 for p in self.points], "s-",
                   label="A (deg / 10)")
        ax[0].plot(V, [math.degrees(p.settings[3]) / 10 for p in self.points], "^-",
                   label="elevator (deg / 10)")
        ax[0].legend()
        ax[0].set_title(f"{self.scenario}: level flight, body level (filled: feasible)")
        ax[1].plot(V, [p.power_W for p in self.points], "o-")
        ax[1].set_ylabel("servo power (W)")
        ax[2].plot(V, [p.residual[0] for p in self.points], "o-", label="residual F_x (N)")
        ax[2].plot(V, [p.residual[2] for p in self.points], "s-", label="residual F_z (N)")
        ax[2].axhspan(-TOLERANCE * self.weight_N, TOLERANCE * self.weight_N, color="0.85")
        ax[2].legend()
        ax[2].set_xlabel("airspeed (m/s)")
        for a in ax:
            for v, good in zip(V, ok, strict=True):
                if good:
                    a.axvline(v, color="g", alpha=0.15)
        png = folder / f"{self.scenario}.envelope.png"
        fig.tight_layout()
        fig.savefig(png, dpi=100)
        plt.close(fig)
        return out + [png]


def _feasible(res: Array, weight: float) -> bool:
    tol_F, tol_M = TOLERANCE * weight, TOLERANCE * weight * MOMENT_ARM_M
    return bool(np.all(np.abs(res[[0, 2]]) <= tol_F) and np.all(np.abs(res[3:6]) <= tol_M))


def _point(wmap: WrenchMap, alloc: Allocator, V: float, weight: float) -> EnvelopePoint:
    lo, hi = alloc.lower, alloc.upper
    demand = np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0])
    f = np.linspace(lo[0], hi[0], _GRID_F)
    A = np.linspace(lo[1], hi[1], _GRID_A)
    de = np.linspace(lo[3], hi[3], _GRID_E)
    rest = wmap.parts(V, np.array([lo[0], lo[1], lo[2], 0.0, 0.0]))
    body = rest["rudder"] + rest["fuselage"]  # rudder centred
    elev = [wmap.parts(V, np.array([lo[0], lo[1], lo[2], e, 0.0]))["elevator"] for e in de]
    cands = []
    for fi in f:
        for ai in A:
            w = wmap.wing(V, fi, ai)
            wing = w + MIRROR * w + body
            for ei, we in zip(de, elev, strict=True):
                r = alloc.scale * (demand - wing - we)
                cands.append((float(r @ r), np.array([fi, ai, ai, ei, 0.0])))
    cands.sort(key=lambda c: c[0])
    best: list[tuple[bool, float, float, Array, Array]] = []
    for _, u0 in cands[:_REFINE]:
        out = alloc.allocate(demand, np.array([-V, 0.0, 0.0]), u0)
        r = alloc.scale * out.residual
        best.append((_feasible(out.residual, weight), wmap.power_W(V, out.settings),
                     float(r @ r), out.settings, out.residual))
    feasible = [b for b in best if b[0]]
    pick = min(feasible, key=lambda b: b[1]) if feasible else min(best, key=lambda b: b[2])
    u = pick[3]
    margin = np.minimum(u - lo, hi - u) / (hi - lo)
    return EnvelopePoint(float(V), pick[0], u, pick[4], pick[1], margin)


def flight_envelope(sc: Scenario, speeds_mps: Any = None) -> Envelope:
    """The envelope of `sc`'s flapping aircraft (module doc). speeds_mps: the airspeeds
    (default 0 to the map's maximum in steps of 0.5 m/s)."""
    import dataclasses

    from fwa_mj.config import resolved_aircraft

    mj = dataclasses.replace(sc.plant.mujoco, actuation="flapping")
    sc = dataclasses.replace(sc, plant=sc.plant.with_settings("mujoco", mujoco=mj))
    wmap = load_or_build(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    alloc = Allocator(wmap, lo, hi)
    ac = resolved_aircraft(sc)
    weight = ac.mass_kg * ac.gravity_mps2
    if speeds_mps is None:
        speeds_mps = np.arange(0.0, float(wmap.airspeeds[-1]) + 1e-9, 0.5)
    pts = tuple(_point(wmap, alloc, float(V), weight) for V in speeds_mps)
    return Envelope(sc.name, weight, pts, wmap.key)
