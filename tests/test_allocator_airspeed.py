"""The allocator's sensitivity to its airspeed input (#22's "must be true"): fed the demands
of the article's LADRC-MPC on flapping_cruise, once with the instantaneous air velocity and
once with its beat average, its frequency should stay within 0.3 Hz of itself at every
period. Measured: it does not (docs/aero_database.md, "The allocator": both replays bang
between the frequency bounds at different periods, 6 Hz apart at worst), so the check is a
strict expected failure: it fails the suite the day an allocator meets it."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SCENARIOS, make_scenario

#: the largest frequency difference allowed between the two replays, Hz
MAX_FREQUENCY_GAP_HZ = 0.3


def _recorded_cruise(monkeypatch) -> tuple[object, np.ndarray, np.ndarray, np.ndarray]:
    """(allocator, demands (n, 6), air velocities (n, 3), body rates (n, 3)) of a
    flapping_cruise flight, recorded at the allocator's own calls."""
    import fwa_mj.plants.mujoco.analysis.tunnel as tunnel
    from fwa_mj import simulate

    calls: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    real = tunnel.allocator_for

    class Recording:
        def __init__(self, inner):
            self.inner, self.map = inner, inner.map
            self.lower, self.upper = inner.lower, inner.upper

        def allocate(self, demand, v_air_B, u_prev, omega_B=None):
            calls.append((np.array(demand, float), np.array(v_air_B, float),
                          np.zeros(3) if omega_B is None else np.array(omega_B, float)))
            return self.inner.allocate(demand, v_air_B, u_prev, omega_B)

    monkeypatch.setattr(tunnel, "allocator_for", lambda sc: Recording(real(sc)))
    sc = make_scenario(SCENARIOS / "flapping_cruise.yaml")
    simulate(sc)
    monkeypatch.undo()
    d, v, w = (np.array([c[i] for c in calls]) for i in range(3))
    return real(sc), d, v, w


def _replay(alloc, demands, air, rates, u0) -> np.ndarray:
    u, out = u0.copy(), []
    for d, v, w in zip(demands, air, rates, strict=True):
        u = alloc.allocate(d, v, u, w).settings
        out.append(u)
    return np.array(out)


@pytest.mark.xfail(strict=True, reason="measured 6 Hz apart (docs/aero_database.md)")
def test_beat_averaged_and_instantaneous_airspeed_give_the_same_frequency(monkeypatch) -> None:
    alloc, demands, air, rates = _recorded_cruise(monkeypatch)
    T = make_scenario(SCENARIOS / "flapping_cruise.yaml").control_period_s
    u0 = np.array([6.0, 0.5, 0.5, 0.0, 0.0])
    inst = _replay(alloc, demands, air, rates, u0)
    # the beat average: the trailing mean over one beat at the frequency flown
    avg = np.array([air[max(0, k - max(1, round(1.0 / (inst[k, 0] * T))) + 1):k + 1].mean(0)
                    for k in range(len(air))])
    assert np.linalg.norm(avg - air, axis=1).max() > 0.05  # the inputs do differ
    beat = _replay(alloc, demands, avg, rates, u0)
    gap = np.abs(inst[:, 0] - beat[:, 0])
    assert gap.max() <= MAX_FREQUENCY_GAP_HZ, (gap.max(), np.percentile(gap, 90))
