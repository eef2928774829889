"""Flight envelope of the flapping aircraft (``fwa-mj trim SCENARIO --envelope``,
docs/aero_database.md, "The envelope"): over airspeed, the steady level flight at the least
mechanical power with the body pitch free, whether there is one, the margin left on every
actuator, the climb rate left and the tightest turn.

Everything comes from the scenario's wrench map (:mod:`fwa_mj.plants.flapping.wrench_map`)
through its trim solvers (:mod:`fwa_mj.plants.flapping.solve`):
- *level flight* at airspeed V: :meth:`WrenchMap.trim` (thrust = drag, lift = weight, no
  pitching moment; angle of attack, frequency, elevator and amplitude free, least power);
  feasible when every residual is within :data:`TOLERANCE` of the weight (moments at
  :data:`MOMENT_ARM_M`); margin: each actuator's distance to its nearer bound as a share of
  its range (0: at a bound), the angle of attack's within the map's range, and the share of a
  beat the flap drive spends at its torque limit;
- *climb rate left*: the largest flight path angle a trim holds within the bounds, times V (the
  drive at full power within its frequency and amplitude ranges and its torque limit, as the
  map measured it); negative where only a descent is steady;
- *tightest turn*: the smallest radius of a steady level turn whose lift, thrust and all three
  moments balance (:func:`fwa_mj.plants.flapping.solve.turn_trim`: the body rates' own
  moments counted, from the map's rotary balance), coordinated (no sideslip) and with a
  sideslip up to :data:`TURN_SIDESLIP_MAX_DEG` into the turn (its weathercock moment helps
  the rudder); the limit is whichever setting reaches its bound first.

What it cannot say: the map is the held body's beat average (no wingbeat ripple, no free-body
heave; docs/aero_database.md, "What it leaves out"); the turn's side force at a sideslip tilts
the bank by about side force / weight, which is reported, not balanced.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.outputs import atomic_write_bytes, atomic_write_json
from fwa_mj.plants.flapping.settings import SETTINGS
from fwa_mj.plants.flapping.solve import (
    MOMENT_ARM_M,
    TOLERANCE,
    Trim,
    TurnTrim,
    turn_trim,
)
from fwa_mj.plants.flapping.wrench_map import WrenchMap
from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

if TYPE_CHECKING:
    from fwa_mj.config import Scenario

Array = NDArray[np.float64]

__all__ = ["EnvelopePoint", "Envelope", "flight_envelope", "level_point", "level_range",
           "climb_rate", "tightest_turn", "TOLERANCE", "TURN_SIDESLIP_MAX_DEG",
           "EDGE_RESOLUTION_MPS"]

#: the sideslip into the turn the tightest turn may be flown at, deg
TURN_SIDESLIP_MAX_DEG = 10.0
#: flight path angles the climb search spans, rad
_GAMMA_RANGE = (-math.radians(45.0), math.radians(60.0))
_GAMMA_STEP = math.radians(5.0)
_BISECTIONS = 10
#: the largest turn rate searched, rad/s (a 1 m radius at 8 m/s)
_TURN_RATE_MAX = 8.0
_MARGIN_NAMES = (*SETTINGS, "alpha")
#: the level-flight range's edges are bisected to this, m/s
EDGE_RESOLUTION_MPS = 0.01


@dataclass(frozen=True)
class EnvelopePoint:
    """One airspeed of the envelope (module doc). trim: the least-power level flight (or the
    least-residual try); margin {actuator: share of its range to its nearer bound}; limits:
    what is at its bound (or at the drive's torque limit) at the trim; climb_rate_mps the
    steady climb rate left (None: no steady flight at any path angle); turn / turn_sideslip:
    the tightest level turns, coordinated and with sideslip (None: none); turn_limits: what
    bounds the tightest coordinated turn."""

    airspeed_mps: float
    trim: Trim
    margin: dict[str, float]
    limits: tuple[str, ...]
    climb_rate_mps: float | None
    turn: TurnTrim | None
    turn_sideslip: TurnTrim | None
    turn_limits: tuple[str, ...]

    @property
    def feasible(self) -> bool:
        return self.trim.feasible

    def as_dict(self) -> dict[str, Any]:
        t = self.trim
        return {"airspeed_mps": self.airspeed_mps, "feasible": self.feasible,
                "alpha_deg": math.degrees(t.alpha_rad),
                "settings": _settings_dict(t.settings), "power_W": t.power_W,
                "residual": {"X_w_N": float(t.residual[0]), "Z_w_N": float(t.residual[1]),
                             "M_y_Nm": float(t.residual[2])},
                "torque_limited_share": t.torque_limited, "margin": self.margin,
                "limits": list(self.limits), "climb_rate_mps": self.climb_rate_mps,
                "tightest_turn": _turn_dict(self.turn),
                "tightest_turn_with_sideslip": _turn_dict(self.turn_sideslip),
                "turn_limits": list(self.turn_limits)}


def _settings_dict(u: Array) -> dict[str, float]:
    return {"frequency_hz": float(u[0]),
            **{n + "_deg": math.degrees(float(v)) for n, v in zip(SETTINGS[1:], u[1:],
                                                                  strict=True)}}


def _turn_dict(t: TurnTrim | None) -> dict[str, Any] | None:
    if t is None:
        return None
    return {"radius_m": t.radius_m, "turn_rate_radps": t.turn_rate_radps,
            "bank_deg": math.degrees(t.bank_rad), "sideslip_deg": math.degrees(t.beta_rad),
            "alpha_deg": math.degrees(t.alpha_rad), "settings": _settings_dict(t.settings),
            "power_W": t.power_W, "side_force_N": t.side_force_N}


@dataclass(frozen=True)
class Envelope:
    """The envelope of one scenario's aircraft; map_key: the wrench map it was computed from."""

    scenario: str
    weight_N: float
    points: tuple[EnvelopePoint, ...]
    map_key: str
    sideslip_max_deg: float = TURN_SIDESLIP_MAX_DEG
    #: (lowest, highest) airspeed of steady level flight, each edge between two of the
    #: points bisected to EDGE_RESOLUTION_MPS (None: no feasible point)
    level_range_mps: tuple[float, float] | None = None

    @property
    def feasible_speeds(self) -> list[float]:
        return [p.airspeed_mps for p in self.points if p.feasible]

    @property
    def hover_feasible(self) -> bool:
        return bool(self.points and self.points[0].airspeed_mps == 0.0
                    and self.points[0].feasible)

    @property
    def min_level_speed_mps(self) -> float | None:
        """The lowest airspeed with a feasible level trim (the bisected edge; None: none)."""
        if self.level_range_mps is not None:
            return self.level_range_mps[0]
        ok = self.feasible_speeds
        return min(ok) if ok else None

    @property
    def max_level_speed_mps(self) -> float | None:
        """The highest airspeed with a feasible level trim (the bisected edge; None: none)."""
        if self.level_range_mps is not None:
            return self.level_range_mps[1]
        ok = self.feasible_speeds
        return max(ok) if ok else None

    @property
    def min_power_point(self) -> EnvelopePoint | None:
        ok = [p for p in self.points if p.feasible]
        return min(ok, key=lambda p: p.trim.power_W) if ok else None

    def format(self) -> str:
        deg = math.degrees
        lines = [f"Flight envelope: scenario {self.scenario!r}, weight {self.weight_N:.3f} N, "
                 f"body pitch free, map {self.map_key[:12]}",
                 f"  level: thrust = drag, lift = weight, no pitching moment, each within "
                 f"{100 * TOLERANCE:g} % of the weight (moments at {MOMENT_ARM_M:g} m); least "
                 f"servo power", "  climb: the steepest steady climb left; turn: the tightest "
                 f"steady level turn, coordinated / with sideslip <= "
                 f"{self.sideslip_max_deg:g} deg", "",
                 f"  {'V m/s':>5} {'level':>5} {'alpha':>6} {'f Hz':>5} {'A deg':>5} "
                 f"{'elev':>6} {'power W':>7} {'climb':>6} {'turn m':>6} {'slip m':>6}  "
                 f"limits (level; turn)"]
        for p in self.points:
            t = p.trim
            u = t.settings

            def radius(tt: TurnTrim | None) -> str:
                return f"{tt.radius_m:6.1f}" if tt is not None else f"{'-':>6}"
            climb = f"{p.climb_rate_mps:+6.2f}" if p.climb_rate_mps is not None else f"{'-':>6}"
            lim = ", ".join(p.limits) or "-"
            tl = ", ".join(p.turn_limits) or "-"
            lines.append(
                f"  {p.airspeed_mps:5.2f} {'yes' if p.feasible else 'no':>5} "
                f"{deg(t.alpha_rad):6.1f} {u[0]:5.2f} {deg(u[1]):5.1f} {deg(u[3]):6.1f} "
                f"{t.power_W:7.1f} {climb} {radius(p.turn)} {radius(p.turn_sideslip)}  "
                f"{lim}; {tl}")
        lo, hi = self.min_level_speed_mps, self.max_level_speed_mps
        best = self.min_power_point
        lines += ["", "  level flight: " + ("none" if lo is None else
                                            f"{lo:.2f} to {hi:.2f} m/s (edges to "
                                            f"{EDGE_RESOLUTION_MPS:g} m/s)")
                  + ("" if best is None else
                     f"; least power {best.trim.power_W:.1f} W at {best.airspeed_mps:.2f} m/s"),
                  f"  hover: {'feasible' if self.hover_feasible else 'not feasible'}"]
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        best = self.min_power_point
        return {"scenario": self.scenario, "weight_N": self.weight_N, "map_key": self.map_key,
                "tolerance_of_weight": TOLERANCE, "moment_arm_m": MOMENT_ARM_M,
                "body_pitch": "free", "turn_sideslip_max_deg": self.sideslip_max_deg,
                "hover_feasible": self.hover_feasible,
                "min_level_speed_mps": self.min_level_speed_mps,
                "max_level_speed_mps": self.max_level_speed_mps,
                "min_power_speed_mps": None if best is None else best.airspeed_mps,
                "points": [p.as_dict() for p in self.points]}

    def write(self, folder: Path) -> list[Path]:
        """<scenario>.envelope.json and, when matplotlib is installed, .envelope.png, each
        written atomically (fwa_mj/outputs.py)."""
        folder.mkdir(parents=True, exist_ok=True)
        js = folder / f"{self.scenario}.envelope.json"
        atomic_write_json(js, self.as_dict())
        out = [js]
        png = self.figure_png()
        if png is not None:
            path = folder / f"{self.scenario}.envelope.png"
            atomic_write_bytes(path, png)
            out.append(path)
        return out

    def figure_png(self) -> bytes | None:
        """The power curve (mechanical power against airspeed, the level-flight range
        shaded) over the trims' angle of attack, frequency, amplitude and elevator, as PNG
        bytes; None without matplotlib."""
        try:
            from matplotlib.figure import Figure
        except ImportError:
            return None
        pts = self.points
        V = np.array([p.airspeed_mps for p in pts])
        ok = np.array([p.feasible for p in pts])
        P = np.array([p.trim.power_W for p in pts])
        fig = Figure(figsize=(7.5, 7.0))
        ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2]})
        lo, hi = self.min_level_speed_mps, self.max_level_speed_mps
        if lo is not None and hi is not None:
            ax.axvspan(lo, hi, color="#d9f0d3",
                       label=f"level flight {lo:.2f}-{hi:.2f} m/s")
        ax.plot(V[ok], P[ok], "o-", color="#1b7837", label="least-power level trim")
        if (~ok).any():  # no level flight there: marked on the axis, no power to plot
            ax.plot(V[~ok], np.zeros(int((~ok).sum())), "x", color="0.5", clip_on=False,
                    label="no steady level flight")
        if ok.any():
            ax.set_ylim(0.0, 1.25 * float(P[ok].max()))
        best = self.min_power_point
        if best is not None:
            ax.annotate(f"{best.trim.power_W:.1f} W at {best.airspeed_mps:.1f} m/s",
                        (best.airspeed_mps, best.trim.power_W), textcoords="offset points",
                        xytext=(-60, -28))
        ax.set_ylabel("mechanical power, both wings (W)")
        ax.set_title(f"{self.scenario}: power curve, body pitch free ({self.weight_N:.2f} N)")
        ax.legend(loc="upper center", fontsize=8)
        ax.grid(alpha=0.3)
        deg = np.degrees
        for y, label, style in ((deg([p.trim.alpha_rad for p in pts]), "alpha (deg)", "o-"),
                                (np.array([p.trim.settings[0] for p in pts]) * 5.0,
                                 "frequency (Hz x 5)", "s-"),
                                (deg([p.trim.settings[1] for p in pts]), "amplitude (deg)",
                                 "^-"),
                                (deg([p.trim.settings[3] for p in pts]), "elevator (deg)",
                                 "v-")):
            ax2.plot(V, np.where(ok, y, np.nan), style, label=label, ms=4)
        ax2.axhline(0.0, color="0.6", lw=0.8)
        ax2.set_xlabel("airspeed (m/s)")
        ax2.set_ylabel("trim")
        ax2.legend(fontsize=8, ncol=2)
        ax2.grid(alpha=0.3)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        return buf.getvalue()


def _margins(wmap: WrenchMap, t: Trim) -> tuple[dict[str, float], tuple[str, ...]]:
    lo, hi = wmap.bounds()
    u = t.settings
    m = np.minimum(u - lo, hi - u) / (hi - lo)
    a_lo, a_hi = wmap.alpha_range_rad()
    ma = min(t.alpha_rad - a_lo, a_hi - t.alpha_rad) / (a_hi - a_lo)
    margin = {n: float(v) for n, v in zip(SETTINGS, m, strict=True)}
    margin["alpha"] = float(ma)
    margin["torque"] = float(1.0 - t.torque_limited)
    limits = [n for n in _MARGIN_NAMES if margin[n] <= 1e-6]
    if t.torque_limited > 0.0:
        limits.append("torque")
    return margin, tuple(limits)


def level_point(wmap: WrenchMap, V: float) -> Trim:
    """The least-power level flight at airspeed V (:meth:`WrenchMap.trim`)."""
    return wmap.trim(float(V))


def climb_rate(wmap: WrenchMap, V: float) -> float | None:
    """The steepest steady flight path's climb rate V sin(gamma) at airspeed V, m/s: from
    level flight up by bisection on gamma over the trims' feasibility, or, where level flight
    is not steady, down in steps of _GAMMA_STEP to the first steady descent (None: none
    within _GAMMA_RANGE)."""
    lo, hi = 0.0, _GAMMA_RANGE[1]
    if not wmap.trim(V).feasible:
        g = 0.0
        while True:
            g -= _GAMMA_STEP
            if g < _GAMMA_RANGE[0]:
                return None
            if wmap.trim(V, gamma_rad=g).feasible:
                lo, hi = g, g + _GAMMA_STEP
                break
    elif wmap.trim(V, gamma_rad=hi).feasible:
        return float(V * math.sin(hi))
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if wmap.trim(V, gamma_rad=mid).feasible else (lo, mid)
    return float(V * math.sin(lo))


def tightest_turn(wmap: WrenchMap, V: float, *, beta_max_rad: float = 0.0
                  ) -> TurnTrim | None:
    """The fastest steady level left turn at airspeed V (bisection on the logarithm of the
    turn rate), coordinated, or at any sideslip within [0, beta_max_rad] into the turn;
    None when not even a straight flight balances."""
    def at(rate: float) -> TurnTrim | None:
        t = turn_trim(wmap, V, rate, sideslip_max_rad=beta_max_rad if beta_max_rad > 0
                      else None)
        return t if t.feasible else None

    lo, hi = 1e-3, _TURN_RATE_MAX
    found = at(lo)
    if found is None:
        return None
    top = at(hi)
    if top is not None:
        return top
    for _ in range(_BISECTIONS):
        mid = math.sqrt(lo * hi)
        t = at(mid)
        if t is not None:
            lo, found = mid, t
        else:
            hi = mid
    return found


def _turn_limits(wmap: WrenchMap, V: float, t: TurnTrim | None) -> tuple[str, ...]:
    """What stops a slightly faster coordinated turn than `t`: the settings at their bounds
    in the closest try."""
    if t is None:
        return ()
    tries = turn_trim(wmap, V, t.turn_rate_radps * 1.05)
    lo, hi = wmap.bounds()
    u = tries.settings
    out = [n for n, v, a, b in zip(SETTINGS, u, lo, hi, strict=True)
           if min(v - a, b - v) <= 1e-6 * (b - a)]
    a_lo, a_hi = wmap.alpha_range_rad()
    if min(tries.alpha_rad - a_lo, a_hi - tries.alpha_rad) <= 1e-6:
        out.append("alpha")
    if tries.torque_limited > 0.0:
        out.append("torque")
    return tuple(out)


def flight_envelope(sc: Scenario, speeds_mps: Any = None, *,
                    sideslip_max_deg: float = TURN_SIDESLIP_MAX_DEG) -> Envelope:
    """The envelope of `sc`'s flapping aircraft (module doc). speeds_mps: the airspeeds
    (default 0 to the map's maximum in steps of 0.5 m/s)."""
    import dataclasses

    mj = dataclasses.replace(sc.plant.mujoco, actuation="flapping")
    sc = dataclasses.replace(sc, plant=sc.plant.with_settings("mujoco", mujoco=mj))
    wmap = load_or_build(sc)
    if speeds_mps is None:
        speeds_mps = np.arange(0.0, float(wmap.airspeeds[-1]) + 1e-9, 0.5)
    b_max = math.radians(sideslip_max_deg)
    pts = []
    for V in (float(v) for v in speeds_mps):
        t = level_point(wmap, V)
        margin, limits = _margins(wmap, t)
        turn = side = None
        if t.feasible and V > 0.0:
            turn = tightest_turn(wmap, V)
            side = tightest_turn(wmap, V, beta_max_rad=b_max)
        pts.append(EnvelopePoint(V, t, margin, limits,
                                 climb_rate(wmap, V) if V > 0.0 else None, turn, side,
                                 _turn_limits(wmap, V, turn)))
    return Envelope(sc.name, wmap.weight_N, tuple(pts), wmap.key, sideslip_max_deg,
                    level_range(wmap, [p.airspeed_mps for p in pts],
                                [p.feasible for p in pts]))


def level_range(wmap: WrenchMap, speeds: list[float], feasible: list[bool]
                ) -> tuple[float, float] | None:
    """(lowest, highest) airspeed of a feasible level trim: the lowest and highest feasible
    of `speeds`, each moved by bisection on the trim's feasibility toward its infeasible
    neighbour to within EDGE_RESOLUTION_MPS (None: none feasible)."""
    ok = [i for i, f in enumerate(feasible) if f]
    if not ok:
        return None

    def edge(inside: float, outside: float) -> float:
        while abs(outside - inside) > EDGE_RESOLUTION_MPS:
            mid = 0.5 * (inside + outside)
            inside, outside = (mid, outside) if wmap.trim(mid).feasible else (inside, mid)
        return inside

    i, j = ok[0], ok[-1]
    lo = edge(speeds[i], speeds[i - 1]) if i > 0 else speeds[i]
    hi = edge(speeds[j], speeds[j + 1]) if j + 1 < len(speeds) else speeds[j]
    return float(lo), float(hi)
