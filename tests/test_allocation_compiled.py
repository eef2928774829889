"""The compiled control allocation (docs/design.md §12) against its numpy/scipy reference and
its box-constrained QP against independent solvers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENARIOS, make_scenario
from scipy.optimize import lsq_linear, minimize

from fwa_mj.plants.flapping.qp import box_qp
from fwa_mj.plants.mujoco.analysis.tunnel import allocator_for


def test_box_qp_is_the_bounded_least_squares_optimum() -> None:
    """min |A x - b|^2 on a box: the active-set QP reaches the optimum that an interior method
    (trf) and a quasi-Newton method (L-BFGS-B) find, on ill-conditioned random problems with
    bounds both active and inactive."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        A = rng.normal(size=(11, 5)) * rng.uniform(0.01, 100.0, size=5)
        b = rng.normal(size=11) * 10.0
        lo, hi = -rng.uniform(0.0, 1.0, 5), rng.uniform(0.0, 1.0, 5)
        lo[rng.random(5) < 0.2] = 0.0  # a variable starting on its bound
        x = np.empty(5)
        box_qp(A.T @ A, A.T @ b, lo, hi, x)
        assert np.all(x >= lo) and np.all(x <= hi)
        f = float(np.sum((A @ x - b) ** 2))
        trf = lsq_linear(A, b, bounds=(lo, hi), method="trf", tol=1e-14).x
        lb = minimize(lambda z, A=A, b=b: float(np.sum((A @ z - b) ** 2)), np.zeros(5),
                      jac=lambda z, A=A, b=b: 2 * A.T @ (A @ z - b),
                      bounds=list(zip(lo, hi, strict=True)), method="L-BFGS-B",
                      options={"ftol": 1e-16, "gtol": 1e-12, "maxiter": 10000})
        best = min(float(np.sum((A @ trf - b) ** 2)), float(lb.fun))
        assert f <= best * (1 + 1e-9) + 1e-12


@pytest.fixture(scope="module")
def small_map_scenario(tmp_path_factory):
    return make_scenario(SCENARIOS / "flapping_cruise.yaml",
                         {"plant.mujoco.allocation.cache_dir": str(tmp_path_factory.mktemp("m")),
                          "plant.mujoco.allocation.airspeed_points": 5,
                          "plant.mujoco.allocation.frequency_points": 4,
                          "plant.mujoco.allocation.amplitude_points": 5})


@pytest.fixture(scope="module")
def allocator(small_map_scenario):
    return allocator_for(small_map_scenario)


def test_compiled_allocation_equals_the_reference(allocator) -> None:
    """A run of demands around level flight (some far outside what the wings give): the
    compiled allocation and the numpy/scipy reference give the same settings and residual."""
    rng = np.random.default_rng(3)
    u = np.array([5.5, 0.5, 0.5, 0.0, 0.0])
    at_bound = 0
    for i in range(60):
        spread = np.array([0.5, 0.3, 0.5, 0.02, 0.02, 0.01]) * (4.0 if i % 5 == 0 else 1.0)
        d = np.array([1.0, 0.0, 5.9, 0.0, 0.0, 0.0]) + rng.normal(0.0, spread)
        v = np.array([-rng.uniform(0.0, 8.0), 0.0, 0.0])
        got = allocator.allocate(d, v, u)
        want = allocator.allocate_reference(d, v, u)
        np.testing.assert_allclose(got.settings, want.settings, rtol=0,
                                   atol=1e-8 * allocator.span.max())
        np.testing.assert_allclose(got.residual, want.residual, rtol=0, atol=1e-8)
        assert got.iterations == want.iterations
        at_bound += int(np.any(np.isclose(got.settings, allocator.lower)
                               | np.isclose(got.settings, allocator.upper)))
        u = got.settings
    assert at_bound > 5  # the bounds were really exercised


def test_compiled_map_queries_equal_the_numpy_reference(allocator) -> None:
    """WrenchMap.wrench, power_W and derivatives (compiled, what the plant reports as
    delivered every period and the solvers follow) equal the map's numpy reference (its own
    interpolant, einsum over the tensor product) inside the grid, on its nodes and clipped
    beyond it, at any angle of attack and sideslip; on a node the wrench is the tables' sum."""
    m = allocator.map
    g = m.grids
    rng = np.random.default_rng(5)
    lo, hi = allocator.lower, allocator.upper
    a_lo, a_hi = m.alpha_range_rad()
    b_lo, b_hi = m.sideslip_range_rad()
    points = [(float(V), rng.uniform(lo - 0.1 * allocator.span, hi + 0.1 * allocator.span),
               float(rng.uniform(a_lo - 0.1, a_hi + 0.1)), float(rng.uniform(b_lo - 0.1,
                                                                            b_hi + 0.1)))
              for V in rng.uniform(-1.0, m.airspeeds[-1] + 1.0, 300)]
    points += [(float(V), np.array([f, a, a, d, -d]), float(al), 0.0) for V in m.airspeeds
               for f in g.frequencies for a in g.amplitudes[::3] for d in g.deflections[::3]
               for al in g.alphas[::2]]
    for V, u, al, be in points:
        got, want = m.wrench(V, u, al, be), m.wrench_reference(V, u, al, be)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=str((V, u)))
        assert m.power_W(V, u, al, be) == pytest.approx(m.power_reference(V, u, al, be),
                                                        rel=1e-12, abs=1e-12)
        d, r = m.derivatives(V, u, al, be), m.derivatives_reference(V, u, al, be)
        for a, b in zip(d, r, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10)
    # on a node of every axis (u symmetric, no sideslip) the wrench is the tables' sum
    i, a, j, k, e = 2, 3, 1, 2, 4
    b0 = g.sideslips.size // 2
    u = np.array([g.frequencies[j], g.amplitudes[k], g.amplitudes[k], g.deflections[e],
                  g.deflections[e]])
    from fwa_mj.plants.flapping.wrench_map import MIRROR

    node = (m.wing_left[i, a, b0, j, k, :6] + MIRROR * m.wing_left[i, a, b0, j, k, :6]
            + m.elevator[i, a, b0, e] + m.rudder[i, a, b0, e] + m.fuselage[i, a, b0])
    np.testing.assert_allclose(m.wrench(g.airspeeds[i], u, g.alphas[a], 0.0), node,
                               rtol=1e-12, atol=1e-12)


def test_signal_at_scalar_is_row_zero_of_at_bit_for_bit() -> None:
    """The scalar path of a wind signal (the plant's air velocity, twice a period) gives what
    the array path gives, at and around the gusts' edges and with a constant term."""
    from fwa_mj.config import ConstantDist, SinusoidDist, StepGustDist
    from fwa_mj.disturbances import Signal

    gusts = (StepGustDist((0.1, 1.5, -0.3), 1.0, 0.5), StepGustDist((0.7, -0.2, 0.05), 1.25, 2.0),
             ConstantDist((0.3, 0.0, -0.1)))
    times = [0.0, 1.0, np.nextafter(1.0, 0.0), 1.25, 1.5, np.nextafter(1.5, 2.0), 3.25, 9.0]
    times += list(np.random.default_rng(2).uniform(0.0, 4.0, 200))
    for terms in (gusts, (*gusts, SinusoidDist((0.2, 0.1, 0.0), (0.5, 1.0, 2.0), (0.0, 1.0, 2.0)))):
        s = Signal(terms)
        for t in times:
            assert np.array_equal(s.at_scalar(float(t)), s.at(np.array([t]))[0]), t


def _held_turning_mean(sc, V: float, omega_B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(6,) beat-mean aerodynamic wrench of the whole aircraft held level in a headwind V,
    turning at the body rate omega_B, at the nominal drive settings (second beat), measured
    here with the plant's own hold_run, not through the map's build; and those settings."""
    from fwa_mj.plants.base import PlantState
    from fwa_mj.plants.mujoco.analysis.trim import zoh_mean
    from fwa_mj.plants.mujoco.analysis.tunnel import element_wrench
    from fwa_mj.plants.mujoco.plant import MujocoPlant

    plant = MujocoPlant(sc, wind_tunnel=True)
    act = plant.actuation
    u0 = act.nominal()
    dt = plant.timestep_s
    beat = 1.0 / float(u0[0])
    n, k0 = int(np.ceil(2.0 * beat / dt)) + 1, int(np.floor(beat / dt))
    rec = np.zeros((n - k0, plant.elements.count, 6))
    plant.reset(PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3)))
    act.set_settings(u0, immediate=True)
    wind = np.array([-V, 0.0, 0.0])
    plant.hold_run(k0, wind_W=wind, omega_B=omega_B)
    plant.hold_run(n - k0, wind_W=wind, elements=rec, omega_B=omega_B)
    every = np.ones(plant.elements.count, dtype=bool)
    return (zoh_mean(element_wrench(rec, every), dt, beat - k0 * dt, 2.0 * beat - k0 * dt),
            u0)


def test_rate_derivatives_are_damping_and_predict_a_held_turning_body(
        small_map_scenario, allocator) -> None:
    """The map's body-rate derivatives (a rotary balance in the wind tunnel): the aircraft
    damps rotation about every axis (dM_x/dp, dM_y/dq, dM_z/dr < 0; roll about -0.3 N m s/rad,
    the figure fitted in free flight, docs/design.md §12); a mirror-symmetric aircraft's pitch
    rate makes no lateral wrench and its roll and yaw rates no longitudinal one; and a body
    held at a combined rate it was not measured at (p = 0.3, q = -0.2, r = 0.4 rad/s) at a
    speed between grid points feels the rate-free beat mean plus D(V) omega, within 2 % of
    the weight (linear and additive)."""
    m = allocator.map
    ac = small_map_scenario.aircraft
    weight = ac.mass_kg * ac.gravity_mps2
    V, omega = 4.3, np.array([0.3, -0.2, 0.4])
    still, u0 = _held_turning_mean(small_map_scenario, V, np.zeros(3))
    D = m.rate_derivatives(5.0, u0)  # at the nominal drive (the free-flight fit's)
    assert D[3, 0] < -0.2 and D[4, 1] < 0.0 and D[5, 2] < 0.0
    assert D[3, 0] == pytest.approx(-0.3, abs=0.05)
    lateral, longitudinal = [1, 3, 5], [0, 2, 4]
    assert np.abs(D[lateral, 1]).max() < 1e-6 * np.abs(D).max() + 1e-9
    assert np.abs(D[np.ix_(longitudinal, [0, 2])]).max() < 1e-6 * np.abs(D).max() + 1e-9
    turning, _ = _held_turning_mean(small_map_scenario, V, omega)
    predicted = m.rate_wrench(V, omega, u0)
    assert np.abs(predicted[3:]).max() > 0.05  # a real moment, not noise
    assert np.abs((turning - still) - predicted).max() < 0.02 * weight


def test_allocation_with_body_rates_meets_the_demand_less_the_rate_wrench(allocator) -> None:
    """With the body rate given, the settings are those for the demand minus the rate wrench,
    what is achievable includes it, and the compiled allocation still equals the reference."""
    m = allocator.map
    u = np.array([5.5, 0.5, 0.5, 0.0, 0.0])
    d = np.array([0.8, 0.0, 5.9, 0.02, -0.01, 0.03])
    v = np.array([-5.0, 0.0, 0.0])
    omega = np.array([0.4, 0.1, -0.5])
    rate = m.rate_wrench(5.0, omega, u)  # at the drive of the last command
    with_rates = allocator.allocate(d, v, u, omega)
    shifted = allocator.allocate(d - rate, v, u)
    # the same problem; the rate wrench is summed in another order in each (rounding only)
    np.testing.assert_allclose(with_rates.settings, shifted.settings, rtol=0,
                               atol=1e-10 * allocator.span.max())
    np.testing.assert_allclose(with_rates.achievable, shifted.achievable + rate, atol=1e-12)
    np.testing.assert_allclose(with_rates.residual, d - with_rates.achievable, atol=1e-15)
    ref = allocator.allocate_reference(d, v, u, omega)
    np.testing.assert_allclose(with_rates.settings, ref.settings, rtol=0,
                               atol=1e-8 * allocator.span.max())
    np.testing.assert_allclose(with_rates.residual, ref.residual, rtol=0, atol=1e-8)
