"""MuJoCo plant vs the article's reduced plant (docs/design.md §9 cross-check).

With the aerodynamics off and the wings held, the MuJoCo ornithopter is one rigid body with
Table 1's mass and inertia about the com site, driven by the six site motors at the com: the
reduced plant's equations (docs/design.md §3) exactly. Both integrate with RK4 (MuJoCo at 0.5 ms,
the reduced plant at 10 sub-steps of 10 ms), so the same open-loop wrench sequence must give the
same trajectory to within 1e-4 m over 5 s.

"Wings held" means welded: ``flapping.hold`` removes the wing joints at load and fixes the wings
at mid-stroke, rather than holding them with stiff position servos. Servo-held wings still move a
little (the servo is a spring), and their relative motion makes the MuJoCo body a multibody
whose inertia and com wobble, which would test the servo, not the plant. The stroke bias is set
to 0 here so the held aircraft is exactly planar and meets Table 1 (Iz = Ix + Iy); with the
default 5 deg dihedral Iz is 0.2 % short (see test_mujoco_model).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fwa_mj.config import Scenario
from fwa_mj.plants.base import PlantState
from fwa_mj.plants.mujoco.plant import MujocoPlant
from fwa_mj.rotations import euler_to_quat

reduced = pytest.importorskip("fwa_mj.plants.reduced.plant")


def _held_scenario() -> Scenario:
    sc = Scenario()
    mj = sc.plant.mujoco
    mj = dataclasses.replace(
        mj, integrator="RK4",
        flapping=dataclasses.replace(mj.flapping, hold=True, bias_deg=0.0),
        aero=dataclasses.replace(mj.aero, wings=False, fuselage=False, tail=False))
    return dataclasses.replace(sc, plant=sc.plant.replace(kind="mujoco", mujoco=mj))


def _wrench(t: float, mg: float) -> tuple[np.ndarray, np.ndarray]:
    F = np.array([0.4 * np.sin(1.3 * t), 0.3 * np.cos(0.7 * t), mg + 0.5 * np.sin(2.1 * t)])
    M = np.array([0.004 * np.sin(1.7 * t), -0.003 * np.sin(0.9 * t + 0.4),
                  0.006 * np.cos(0.6 * t)])
    return F, M


def test_mujoco_plant_matches_reduced_plant_with_aero_off_and_wings_held() -> None:
    sc = _held_scenario()
    ts = sc.control_period_s
    mj = MujocoPlant(sc)
    rp = reduced.ReducedPlant(sc.aircraft, sc.plant.limits, ts, sc.plant.reduced.substeps)
    x0 = PlantState(np.array([0.0, 1.0, 0.5]), np.array([0.3, -0.2, 0.1]),
                    euler_to_quat(0.1, -0.05, 0.3), np.array([0.3, -0.2, 0.5]))
    mj.reset(x0)
    rp.reset(x0)
    mg = sc.aircraft.mass_kg * sc.aircraft.gravity_mps2
    worst_p = worst_q = 0.0
    travel = 0.0
    for k in range(int(round(5.0 / ts))):
        t = k * ts
        F, M = _wrench(t, mg)
        mj.step(t, F, M)
        rp.step(t, F, M)
        a, b = mj.state(), rp.state()
        worst_p = max(worst_p, float(np.abs(a.p_W - b.p_W).max()))
        sign = 1.0 if a.q_WB @ b.q_WB >= 0 else -1.0
        worst_q = max(worst_q, float(np.abs(a.q_WB - sign * b.q_WB).max()))
        travel = max(travel, float(np.linalg.norm(a.p_W - x0.p_W)))
    assert mj.warnings() is None
    np.testing.assert_allclose(mj.applied()[0], rp.applied()[0], atol=1e-12)
    assert travel > 1.0  # the trajectory goes somewhere: the check is not vacuous
    assert worst_p < 1e-4, worst_p
    assert worst_q < 1e-5, worst_q
