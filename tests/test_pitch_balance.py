"""Pitch balance of the flapping airframe (docs/design.md §12, "Pitch balance";
fwa_mj/plants/mujoco/analysis/balance.py): the rule that places the wing, the derivation it
rests on, and the shipped model held to both."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import SCENARIOS, make_scenario

from fwa_mj.plants.mujoco.analysis.balance import (
    BALANCE_TOLERANCE_NM,
    cruise_trim,
    held_beat_mean,
    pitch_balance,
)

MODEL = Path(__file__).resolve().parent.parent / "models" / "ornithopter.xml"
WEIGHT_N = 0.6 * 9.8
#: a cruise-like setting (frequency Hz, amplitudes rad, tail centred) and airspeed
U_CRUISE = np.array([4.0, math.radians(50.0), math.radians(50.0), 0.0, 0.0])
V_CRUISE = 5.0


def _shifted_model(tmp_path: Path, dx_m: float) -> Path:
    """The shipped model with both wings moved forward by dx_m from where it puts them."""
    text = MODEL.read_text()
    pos = re.findall(r'<body name="wing_left" pos="([-0-9.e]+) 0 0">', text)
    assert len(pos) == 1, "the model's wing bodies are placed by their pos attribute"
    x = float(pos[0]) + dx_m
    for wing in ("wing_left", "wing_right"):
        text = re.sub(rf'<body name="{wing}" pos="[-0-9.e]+ 0 0">',
                      f'<body name="{wing}" pos="{x!r} 0 0">', text)
    out = tmp_path / "ornithopter_shifted.xml"
    out.write_text(text)
    return out


def test_a_wing_shift_keeps_the_forces_and_moves_the_pitching_moment_by_dx_times_lift(
        tmp_path) -> None:
    """The derivation of the rule: with the body held, moving both wings forward by dx keeps
    the beat-mean force and changes M_y by exactly -dx F_z,wings (r x F), so one held beat
    gives the balancing shift. Checked against a model whose wings really sit 20 mm further
    forward (the fuselage refit keeps the centre of mass at the com site). Not to the last digit:
    the held body is pinned between physics steps, not within RK4's stages, where the refit
    fuselage's mass matrix nudges the wing's motion (measured: 4e-4 N, 7e-5 of the weight)."""
    dx = 0.020
    sc0 = make_scenario(SCENARIOS / "flapping_cruise.yaml")
    sc1 = make_scenario(SCENARIOS / "flapping_cruise.yaml",
                        {"plant.mujoco.model": str(_shifted_model(tmp_path, dx))})
    whole0, wings0 = held_beat_mean(sc0, U_CRUISE, V_CRUISE)
    whole1, wings1 = held_beat_mean(sc1, U_CRUISE, V_CRUISE)
    assert wings0[2] > 0.5 * WEIGHT_N  # a lifting wing, so the moment change is large
    tol_F = 1e-3 * WEIGHT_N
    np.testing.assert_allclose(whole1[0:3], whole0[0:3], atol=tol_F)
    # 1 % of the moment change; a wrong sign or a missing lever arm misses by 100 %
    assert whole1[4] - whole0[4] == pytest.approx(-dx * wings0[2], rel=0.01)
    assert whole1[3] == pytest.approx(whole0[3], abs=tol_F * 0.01)  # roll, yaw untouched
    assert whole1[5] == pytest.approx(whole0[5], abs=tol_F * 0.01)


@pytest.mark.slow
def test_the_shipped_airframe_trims_cruise_with_the_elevator_centred_and_is_stable() -> None:
    """The rule (balance.py): zero beat-mean pitching moment at the 5 m/s cruise trim with the
    tail centred, within the envelope's moment tolerance, and a neutral point behind the
    centre of mass (dM_y/dalpha > 0: a nose-up angle of attack brings a nose-down moment)."""
    sc = make_scenario(SCENARIOS / "flapping_cruise.yaml")
    b = pitch_balance(sc)
    assert b.airspeed_mps == pytest.approx(V_CRUISE, rel=1e-3)
    assert abs(b.wrench[2] - WEIGHT_N) < 0.03 * WEIGHT_N   # level: the map's trim, held beat
    assert abs(b.wrench[0]) < 0.03 * WEIGHT_N
    assert abs(b.pitch_moment_Nm) <= BALANCE_TOLERANCE_NM
    assert abs(b.shift_m) < 1e-3
    assert b.stable and b.static_margin_m > 0.005


def test_the_cruise_trim_solves_level_flight_on_the_map(tmp_path) -> None:
    """cruise_trim returns a setting whose map wrench is level (F_z = weight, F_x = 0 within
    1e-6 of the weight) with the tail centred, and refuses an airspeed with no level trim."""
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    sc = make_scenario(SCENARIOS / "flapping_cruise.yaml")
    wmap = load_or_build(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    u = cruise_trim(wmap, V_CRUISE, WEIGHT_N, lo, hi)
    w = wmap.wrench(V_CRUISE, u)
    assert u[1] == u[2] and u[3] == 0.0 and u[4] == 0.0
    assert abs(w[2] - WEIGHT_N) < 1e-6 * WEIGHT_N and abs(w[0]) < 1e-6 * WEIGHT_N
    with pytest.raises(ValueError, match="no level trim"):
        cruise_trim(wmap, 0.0, WEIGHT_N, lo, hi)  # no hover (envelope)


@pytest.mark.parametrize("name", ["flapping_cruise", "flapping_turn", "flapping_slow"])
def test_the_flapping_scenarios_moment_limits_are_the_allocators_authority(name: str) -> None:
    """plant.limits.moment_Nm of each flapping scenario is what balance.moment_authority
    computes at its trim (the rule in balance.py): what tools/pitch_balance.py prints. A map
    or airframe change that moves the authority fails here until the scenario follows. And the
    bisection found a real edge: 10 % more on some sign of each axis is no longer met."""
    from fwa_mj.config import HelixRef
    from fwa_mj.plants.flapping.allocator import MOMENT_ARM_M, Allocator
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
    from fwa_mj.plants.mujoco.analysis.balance import moment_authority
    from fwa_mj.plants.mujoco.analysis.trim import reference_speed
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    sc = make_scenario(SCENARIOS / f"{name}.yaml")
    ref = sc.reference
    assert isinstance(ref, HelixRef)
    V = reference_speed(sc)
    bank = math.atan((ref.radius_m * ref.omega_radps) ** 2 / (9.8 * ref.radius_m))
    wmap = load_or_build(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    auth = moment_authority(wmap, V, WEIGHT_N, lo, hi, bank_rad=bank)
    np.testing.assert_allclose(auth, sc.plant.limits.moment_Nm, atol=1e-9)
    alloc = Allocator(wmap, lo, hi)
    u0 = cruise_trim(wmap, V, WEIGHT_N, lo, hi)
    for i, axis in enumerate((3, 4, 5)):
        missed = []
        for sign in (1.0, -1.0):
            d = np.array([0.0, 0.0, WEIGHT_N / math.cos(bank), 0.0, 0.0, 0.0])
            d[axis] = sign * 1.1 * auth[i]
            r = alloc.allocate(d, np.array([-V, 0.0, 0.0]), u0).residual
            missed.append(bool(np.any(np.abs(r[3:6]) > 0.01 * WEIGHT_N * MOMENT_ARM_M)
                               or np.any(np.abs(r[[0, 2]]) > 0.01 * WEIGHT_N)))
        assert any(missed), f"axis {axis}: 10 % above the authority is still met"
