"""Reference feasibility (fwa_mj/plants/mujoco/analysis/feasibility.py): the reference's
speed, turn and climb against the flapping aircraft's envelope, in metrics.json and the
summary, with the flight run whatever the verdict."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import SCENARIOS, make_scenario

from fwa_mj.plants.mujoco.analysis.feasibility import reference_demands, reference_feasibility


def test_a_helix_reference_demands_its_speed_turn_rate_and_climb() -> None:
    """A helix of radius r at angular rate w climbing at c: speed r w, heading rate w, climb
    c at every sample (the analytic helix)."""
    sc = make_scenario(SCENARIOS / "flapping_turn.yaml",
                       {"reference.climb_mps": 0.3, "duration_s": 4.0})
    ref = sc.reference
    d = reference_demands(sc)
    assert d is not None
    np.testing.assert_allclose(d["speed_mps"], ref.radius_m * ref.omega_radps, rtol=1e-9)
    np.testing.assert_allclose(d["turn_rate_radps"], ref.omega_radps, rtol=1e-4)
    np.testing.assert_allclose(d["climb_mps"], 0.3, atol=1e-12)


def test_the_shipped_turn_is_flyable_and_its_bank_is_the_coordinated_one() -> None:
    sc = make_scenario(SCENARIOS / "flapping_turn.yaml")
    r = reference_feasibility(sc)
    assert r is not None and r["feasible"] and not r["notes"]
    V = sc.reference.radius_m * sc.reference.omega_radps
    assert r["turn"]["bank_deg"] == pytest.approx(
        math.degrees(math.atan(V * V / (9.8 * sc.reference.radius_m))), rel=1e-3)
    lo, hi = r["level_range_mps"]
    assert lo < V < hi


@pytest.mark.parametrize(("overrides", "what"), [
    ({"reference.omega_radps": 0.0018}, "speed"),   # 1.8 m/s: below the level-flight range
    ({"reference.radius_m": 2.0, "reference.omega_radps": 2.5}, "turn"),  # 5 m/s, r = 2 m
    ({"reference.climb_mps": 8.0}, "climb"),        # far above the climb left at 5 m/s
])
def test_an_unflyable_reference_is_named_for_what_it_exceeds(overrides, what) -> None:
    sc = make_scenario(SCENARIOS / "flapping_turn.yaml", overrides)
    r = reference_feasibility(sc)
    assert r is not None and not r["feasible"]
    if what == "speed":
        assert not r["speed_mps"]["feasible"]
    else:
        assert r["speed_mps"]["feasible"]
        assert not r[what]["feasible"]
    assert r["notes"]


def test_other_plants_and_modes_get_no_verdict() -> None:
    sc = make_scenario(SCENARIOS / "flapping_turn.yaml", {"plant.mujoco.actuation": "wrench",
                                                          "controller.kind": "ladrc_mpc"})
    assert reference_feasibility(sc) is None
    assert reference_feasibility(make_scenario(SCENARIOS / "paper_spiral.yaml")) is None


def test_an_unflyable_reference_still_flies_and_the_run_says_so(tmp_path) -> None:
    """paper_spiral_flapping (the article's 0.5 m/s spiral on the physical aircraft) is below
    the level-flight range: metrics.json's reference_feasibility says so, the summary names
    it, and the flight runs."""
    from fwa_mj import compute_metrics, simulate
    from fwa_mj.summary import summary_table

    sc = make_scenario(SCENARIOS / "paper_spiral_flapping.yaml",
                       {"duration_s": 0.2, "evaluation_start_s": 0.0})
    res = simulate(sc)
    assert res.n > 0
    m = compute_metrics(res)
    rf = m["reference_feasibility"]
    assert rf == reference_feasibility(sc)
    assert not rf["feasible"] and not rf["speed_mps"]["feasible"]
    assert "NOT flyable" in summary_table(m)
