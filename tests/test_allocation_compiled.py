"""The compiled control allocation (docs/design.md §12) against its numpy/scipy reference and
its box-constrained QP against independent solvers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENARIOS, make_scenario
from scipy.optimize import lsq_linear, minimize

from fwa_mj.allocation import _box_qp, allocator_for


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
        _box_qp(A.T @ A, A.T @ b, lo, hi, x)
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
def allocator(tmp_path_factory):
    sc = make_scenario(SCENARIOS / "flapping_cruise.yaml",
                       {"plant.mujoco.allocation.cache_dir": str(tmp_path_factory.mktemp("m")),
                        "plant.mujoco.allocation.airspeed_points": 5,
                        "plant.mujoco.allocation.frequency_points": 4,
                        "plant.mujoco.allocation.amplitude_points": 5})
    return allocator_for(sc)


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


def test_compiled_map_wrench_is_the_sum_of_its_parts_bit_for_bit(allocator) -> None:
    """WrenchMap.wrench (compiled, what the plant reports as delivered every period) adds the
    parts in the order of WrenchMap.parts, so it equals their numpy sum exactly, inside the
    grid, on its nodes and clipped beyond it."""
    m = allocator.map
    rng = np.random.default_rng(5)
    lo, hi = allocator.lower, allocator.upper
    points = [(float(V), rng.uniform(lo - 0.1 * allocator.span, hi + 0.1 * allocator.span))
              for V in rng.uniform(-1.0, m.airspeeds[-1] + 1.0, 400)]
    points += [(float(V), np.array([f, a, a, d, -d])) for V in m.airspeeds
               for f in m.frequencies for a in m.amplitudes[::3] for d in m.deflections[::3]]
    for V, u in points:
        got, want = m.wrench(V, u), m.wrench_reference(V, u)
        assert np.array_equal(got, want), (V, u, got - want)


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
