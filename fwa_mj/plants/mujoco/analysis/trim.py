"""Trim report of the MuJoCo ornithopter: what the flapping wings give, what is left to the motors.

The aircraft is held fixed at the scenario's initial attitude (the free joint is restored before
every physics step, :meth:`MujocoPlant.hold_run`) while the wings flap on their schedule; the
aerodynamic wrench (article Eqs. 4-7) is averaged over exactly one wingbeat after one settling
beat, as the zero-order-hold mean of the per-physics-step forces MuJoCo actually receives.

- hover: still air.
- level flight at airspeed V: the air streams at the held aircraft as a headwind
  ``-V (cos psi, sin psi, 0)`` (nose into the wind). V is the reference's mean horizontal speed
  over the run, or ``speed_mps``; ``sweep_mps`` adds more speeds.

What the actuators must then supply to hold the aircraft still (body axes) is
``F_act = m g R_WB^T e_z - F_aero`` and ``M_act = -M_aero``, compared with the limits.

Physics to expect (docs/design.md §9): the stroke plane is vertical (flapping about the body x
axis), so in hover a strip moves up and down, its lift is horizontal (thrust, from the feathered
upstroke) and the only vertical force is the drag asymmetry between the flat downstroke and the
feathered upstroke. Forward speed tilts the relative wind and with it the lift upward. The report
shows the numbers whatever they are; nothing here is tuned to make them look good.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import Scenario, resolved_aircraft
from fwa_mj.plants.base import PlantState
from fwa_mj.plants.mujoco.aero import PART_NAMES
from fwa_mj.plants.mujoco.plant import MujocoPlant
from fwa_mj.references import make_reference
from fwa_mj.rotations import euler_to_quat, quat_to_rotmat

Array = NDArray[np.float64]

__all__ = ["TrimCase", "TrimReport", "trim_report", "reference_speed", "zoh_mean"]


@dataclass(frozen=True)
class TrimCase:
    """One held-aircraft case. Body-frame vectors (3,): forces N, moments N m about the com.

    aero_*: cycle-mean aerodynamic force / moment, all parts; part_*: per part (wings,
    fuselage, tail); peak_force_N: largest |aero force| within the beat (the wingbeat ripple);
    actuator_*: what the motors must supply to hold the aircraft; force_use / moment_use:
    |actuator| / limit per axis (> 1: beyond the actuators).
    """

    label: str
    airspeed_mps: float
    aero_force_B: Array
    aero_moment_B: Array
    part_force_B: dict[str, Array]
    part_moment_B: dict[str, Array]
    peak_force_N: float
    actuator_force_B: Array
    actuator_moment_B: Array
    force_use: Array
    moment_use: Array


@dataclass(frozen=True)
class TrimReport:
    """Cycle-averaged aerodynamics of the held aircraft and the actuator margin
    (docs/design.md §9)."""

    scenario: str
    coefficients: str
    flap_frequency_hz: float
    timestep_s: float
    weight_N: float
    attitude_deg: Array
    force_limit_N: Array
    moment_limit_Nm: Array
    cases: tuple[TrimCase, ...]
    notes: tuple[str, ...]

    @property
    def hover(self) -> TrimCase:
        return self.cases[0]

    @property
    def level(self) -> TrimCase | None:
        """The level-flight case at the reference (or requested) speed, if there is one."""
        return self.cases[1] if len(self.cases) > 1 else None

    def format(self) -> str:
        """A readable text table."""
        beat = 1.0 / self.flap_frequency_hz
        lines = [
            f"Trim report: scenario {self.scenario!r}, wing coefficients {self.coefficients}",
            f"  aircraft held at roll/pitch/yaw {_v(self.attitude_deg, '.1f')} deg; "
            f"wingbeat {self.flap_frequency_hz:g} Hz ({beat * 1e3:.1f} ms, "
            f"{beat / self.timestep_s:.1f} physics steps); weight m g = {self.weight_N:.3f} N",
            f"  limits |F_B| <= {_v(self.force_limit_N, '.3g')} N, "
            f"|M_B| <= {_v(self.moment_limit_Nm, '.3g')} N m",
            "  body axes x forward, y left, z up; moments about the centre of mass; "
            "means over one wingbeat",
            "",
            f"  {'case':<18}{'V m/s':>7}  {'mean aero F_B (N)':<27}{'mean aero M_B (N m)':<29}"
            f"{'peak |F| N':>10}",
        ]
        for c in self.cases:
            lines.append(f"  {c.label:<18}{c.airspeed_mps:>7.2f}  {_v(c.aero_force_B):<27}"
                         f"{_v(c.aero_moment_B, '+.4f'):<29}{c.peak_force_N:>10.2f}")
            for name in PART_NAMES:
                lines.append(f"  {'  ' + name:<18}{'':>7}  {_v(c.part_force_B[name]):<27}"
                             f"{_v(c.part_moment_B[name], '+.4f'):<29}")
        lines += ["", f"  {'case':<18}{'actuators must give F_B (N)':<29}{'% of limit':<17}"
                      f"{'M_B (N m)':<29}{'% of limit':<14}"]
        for c in self.cases:
            lines.append(f"  {c.label:<18}{_v(c.actuator_force_B):<29}"
                         f"{_v(100 * c.force_use, '.0f'):<17}"
                         f"{_v(c.actuator_moment_B, '+.4f'):<29}"
                         f"{_v(100 * c.moment_use, '.0f'):<14}")
        if self.notes:
            lines.append("")
            lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(line.rstrip() for line in lines)


def _v(x: Array, fmt: str = "+.3f") -> str:
    return "(" + ", ".join(format(float(v), fmt) for v in x) + ")"


def zoh_mean(samples: Array, dt: float, t_start: float, t_end: float) -> Array:
    """Mean over [t_start, t_end] of a signal held at samples[k] on [k dt, (k + 1) dt).

    samples (n, ...); returns (...). The window must lie within [0, n dt].
    """
    n = samples.shape[0]
    if not 0.0 <= t_start < t_end <= n * dt * (1 + 1e-12):
        raise ValueError(f"window [{t_start}, {t_end}] s outside the {n * dt} s of samples")
    k = np.arange(n) * dt
    w = np.clip(np.minimum(k + dt, t_end) - np.maximum(k, t_start), 0.0, None)
    return np.tensordot(w, samples, axes=(0, 0)) / (t_end - t_start)


def reference_speed(scenario: Scenario) -> float:
    """Mean horizontal speed of the scenario's reference over the run, m/s."""
    if scenario.reference is None:
        return 0.0
    ref = make_reference(scenario.reference)
    n = int(min(10000, max(2, round(scenario.duration_s / scenario.control_period_s))))
    ts = np.linspace(0.0, scenario.duration_s, n)
    return float(np.mean([math.hypot(*ref.sample(float(t)).v_W[:2]) for t in ts]))


def trim_report(scenario: Scenario, speed_mps: float | None = None,
                sweep_mps: Sequence[float] = ()) -> TrimReport:
    """Hover and level-flight trim of the scenario's MuJoCo aircraft (see the module doc).

    speed_mps: level-flight airspeed (default: the reference's mean horizontal speed; a
    reference with none gives no level case unless speed_mps is given). sweep_mps: more speeds.
    """
    if scenario.plant.mujoco.flapping.hold:
        notes = ["wings held at mid-stroke (flapping.hold): a gliding aircraft, no wingbeat"]
    else:
        notes = []
    sc = dataclasses.replace(scenario, plant=dataclasses.replace(scenario.plant, kind="mujoco"))
    plant = MujocoPlant(sc)
    e = np.radians(np.asarray(scenario.initial.euler_deg, dtype=float))
    q = euler_to_quat(float(e[0]), float(e[1]), float(e[2]))
    R = quat_to_rotmat(q)
    heading = np.array([math.cos(e[2]), math.sin(e[2]), 0.0])
    ac = resolved_aircraft(scenario)  # what the plant flies (plant.mass_scale included)
    weight = ac.mass_kg * ac.gravity_mps2
    F_lim = np.asarray(scenario.plant.limits.force_N, dtype=float)
    M_lim = np.asarray(scenario.plant.limits.moment_Nm, dtype=float)

    speeds: list[tuple[str, float]] = [("hover", 0.0)]
    v_ref = reference_speed(scenario) if speed_mps is None else float(speed_mps)
    if v_ref > 0:
        speeds.append((f"level {v_ref:.2f} m/s", v_ref))
    else:
        notes.append("the reference has no horizontal speed: no level-flight case (pass "
                     "--speed, or speed_mps in Python)")
    speeds += [(f"level {v:.2f} m/s", float(v)) for v in sweep_mps]

    dt = plant.timestep_s
    beat = 1.0 / ac.flap_frequency_hz
    n_steps = int(math.ceil(2.0 * beat / dt)) + 1
    cases = []
    for label, V in speeds:
        plant.reset(PlantState(np.zeros(3), np.zeros(3), q, np.zeros(3)))
        rec = plant.hold_run(n_steps, wind_W=-V * heading)
        mean_W = zoh_mean(rec, dt, beat, 2.0 * beat)              # (3 parts, 6), world
        k0, k1 = int(math.floor(beat / dt)), int(math.ceil(2.0 * beat / dt))
        peak = float(np.max(np.linalg.norm(rec[k0:k1, :, 0:3].sum(axis=1), axis=1)))
        part_F = {n: R.T @ mean_W[i, 0:3] for i, n in enumerate(PART_NAMES)}
        part_M = {n: R.T @ mean_W[i, 3:6] for i, n in enumerate(PART_NAMES)}
        F = R.T @ mean_W[:, 0:3].sum(axis=0)
        M = R.T @ mean_W[:, 3:6].sum(axis=0)
        F_act = weight * (R.T @ np.array([0.0, 0.0, 1.0])) - F
        M_act = -M
        cases.append(TrimCase(label, V, F, M, part_F, part_M, peak, F_act, M_act,
                              np.abs(F_act) / F_lim, np.abs(M_act) / M_lim))
        if plant.warnings():
            notes.append(f"{label}: {plant.warnings()}")
    notes.append("held aircraft: no wing-body inertial coupling, no wake or downwash; the "
                 "wingbeat ripple (peak |F|) remains for the controller in free flight")
    return TrimReport(scenario.name, scenario.plant.mujoco.aero.coefficients,
                      ac.flap_frequency_hz, dt, weight, np.degrees(e), F_lim, M_lim,
                      tuple(cases), tuple(notes))
