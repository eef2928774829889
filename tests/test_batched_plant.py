"""The batched reduced plant (fwa_mj/plants/reduced/batched.py) against the single one.

Oracle: the single ReducedPlant (the rig's, itself tested against analytic solutions in
tests/test_plant_reduced.py), fed the same commands, in copies that each differ in what the
batched plant must carry per copy: mass and inertia (model mismatch), the Eq. 29 disturbance
in the world and in the body frame, a steady wind through the drag model, a start with body
rates, and commands beyond the actuator limits. Tolerance: 1e-12 (m, m/s, quaternion, rad/s)
over 300 periods of random commands; measured 2e-16 (the same operations in the same order;
the drag's matrix products are summed in another order, which later periods of an unstable
open-loop flight amplify).
"""

from __future__ import annotations

import numpy as np
import pytest

from fwa_mj.plants.reduced.batched import (
    BatchedReducedPlant,
    quat_to_euler_batch,
    unsupported,
)
from fwa_mj.rotations import quat_to_euler
from fwa_mj.scenario import load_scenario
from fwa_mj.sim import initial_state, make_plant

TOL = 1e-12
PERIODS = 300
WIND = [{"kind": "constant", "value": [1.0, -0.5, 0.2]},
        {"kind": "sinusoid", "amplitude": [0.5, 0.2, 0.0], "frequency_hz": [0.3, 0.3, 0.3]}]


def _copies() -> list:
    return [
        load_scenario("paper_spiral_disturbed", {"plant.mass_scale": 1.1,
                                                 "plant.inertia_scale": [0.8, 1.2, 1.0]}),
        load_scenario("mujoco_hover", {"plant.kind": "reduced", "wind.terms": WIND,
                                       "initial.euler_deg": [5, -3, 40]}),
        load_scenario("paper_spiral_disturbed", {"disturbance.force_frame": "body",
                                                 "initial.body_rates_radps": [0.3, -0.2, 0.1]}),
        load_scenario("paper_altitude_step", {"plant.limits.force_N": [5.0, 6.0, 9.0]}),
    ]


def _state(p: object) -> np.ndarray:
    s = p.state()  # type: ignore[attr-defined]
    return np.concatenate([s.p_W, s.v_W, s.q_WB, s.omega_B])


def test_the_batch_flies_each_copy_as_the_single_plant_does() -> None:
    scs = _copies()
    n = len(scs)
    batch = BatchedReducedPlant(n, 0.01, 10)
    singles = []
    for i, sc in enumerate(scs):
        batch.configure(i, sc, initial_state(sc))
        p = make_plant(sc)
        p.reset(initial_state(sc))
        singles.append(p)
    rng = np.random.default_rng(0)
    scale = np.array([15, 15, 15, 0.5, 0.5, 0.5])
    worst, moved = 0.0, 0.0
    for k in range(PERIODS):
        # around hover, with one command in ten far beyond the limits
        u = rng.uniform(-0.3, 0.3, (n, 6)) * scale + [0, 0, 5.88, 0, 0, 0]
        u *= np.where(rng.random((n, 1)) < 0.1, 5.0, 1.0)
        batch.step(np.full(n, k), u[:, :3], u[:, 3:])
        F_app, M_app = batch.applied()
        for i, p in enumerate(singles):
            p.step(k * 0.01, u[i, :3].copy(), u[i, 3:].copy())
            worst = max(worst, float(np.max(np.abs(_state(p) - batch._x[:, i]))))
            F1, M1 = p.applied()
            np.testing.assert_array_equal(F_app[i], F1)
            np.testing.assert_array_equal(M_app[i], M1)
    for i, p in enumerate(singles):
        moved = max(moved, float(np.linalg.norm(p.state().p_W - initial_state(scs[i]).p_W)))
    assert worst < TOL, worst
    assert moved > 1.0  # they did fly somewhere (the comparison is not of resting bodies)
    assert batch.finite.all()


def test_copies_on_their_own_clocks_and_held_copies_keep_their_state() -> None:
    """Copy 1 starts 123 periods into its episode (as after an auto-reset); copy 0 is held
    for a period (the vector env's unflown verdict) and must not move or change its
    applied wrench."""
    sc = load_scenario("paper_spiral_disturbed")
    batch = BatchedReducedPlant(2, 0.01, 10)
    for i in range(2):
        batch.configure(i, sc, initial_state(sc))
    single = make_plant(sc)
    single.reset(initial_state(sc))
    u = np.array([[0.3, -0.2, 6.0, 0.01, 0.0, -0.01]] * 2)
    for k in range(123, 160):
        batch.step(np.array([0, k]), u[:, :3], u[:, 3:], active=np.array([False, True]))
        single.step(k * 0.01, u[1, :3].copy(), u[1, 3:].copy())
    assert np.max(np.abs(_state(single) - batch._x[:, 1])) < TOL
    np.testing.assert_array_equal(batch._x[:, 0], np.concatenate([
        initial_state(sc).p_W, initial_state(sc).v_W, initial_state(sc).q_WB,
        initial_state(sc).omega_B]))
    np.testing.assert_array_equal(batch.applied()[0][0], np.zeros(3))


def test_a_nan_command_makes_that_copy_non_finite_only() -> None:
    sc = load_scenario("paper_altitude_step")
    batch = BatchedReducedPlant(3, 0.01, 10)
    for i in range(3):
        batch.configure(i, sc, initial_state(sc))
    F = np.array([[0, 0, 6.0], [np.nan, 0, 6.0], [0, 0, 6.0]])
    batch.step(np.zeros(3, dtype=np.int64), F, np.zeros((3, 3)))
    assert batch.finite.tolist() == [True, False, True]


@pytest.mark.parametrize(("override", "key"), [
    ({"plant.kind": "mujoco"}, "plant.kind"),
    ({"plant.limits.lag_s": 0.05}, "plant.limits.lag_s"),
    ({"sensors.imu.enabled": True, "estimator.kind": "complementary"}, "sensors.imu.enabled"),
    ({"wind.turbulence.severity": "light"}, "wind.turbulence"),
])
def test_what_the_batch_cannot_fly_is_refused_by_key(override: dict, key: str) -> None:
    sc = load_scenario("paper_altitude_step", override)
    assert key in [k for k, _ in unsupported(sc)]
    batch = BatchedReducedPlant(1, 0.01, 10)
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        batch.configure(0, sc, initial_state(sc))
    assert unsupported(load_scenario("paper_altitude_step")) == []


def test_batched_euler_angles_are_the_rigs() -> None:
    q = np.random.default_rng(3).normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(quat_to_euler_batch(q), np.array([quat_to_euler(x) for x in q]),
                               atol=1e-14)
