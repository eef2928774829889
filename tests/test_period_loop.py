"""The compiled period loop (fwa_mj/plants/mujoco/stepping/loop.py) against the per-step path.

Both take the same operations in the same order, so after N periods the state, the applied
wrench, the aerodynamic telemetry and the IMU samples must be equal bit for bit (not close:
equal), in both actuation modes; a NaN mid-period must stop both at the same step with the same
reason.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fwa_mj import load_scenario, simulate
from fwa_mj.plants.mujoco.stepping import loop
from fwa_mj.sim import initial_state, make_plant

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SCENARIO = SCENARIOS / "paper_spiral_disturbed.yaml"
#: the article's helix tumbles within a second on the wings alone (README, "What the rig found"),
#: so the flapping mode is compared on the scenario written for it
FLAPPING = SCENARIOS / "flapping_cruise.yaml"

pytestmark = pytest.mark.skipif(not loop.AVAILABLE, reason=f"no compiled period loop: "
                                f"{loop.UNAVAILABLE_REASON}")


def _pair(overrides: dict[str, object]) -> tuple[object, object, object]:
    path = FLAPPING if overrides.get("plant.mujoco.actuation") == "flapping" else SCENARIO
    sc = load_scenario(path, {"plant.kind": "mujoco", "duration_s": 3.0, **overrides})
    compiled, per_step = make_plant(sc), make_plant(sc)
    assert compiled._loop is not None  # type: ignore[attr-defined]
    per_step._loop = None  # type: ignore[attr-defined]
    return sc, compiled, per_step


@pytest.mark.parametrize("overrides", [
    {},
    {"plant.mujoco.actuation": "flapping", "duration_s": 2.5},
    {"sensors.imu.enabled": True, "plant.limits.lag_s": 0.02},
], ids=["wrench", "flapping", "wrench-imu-lag"])
def test_compiled_loop_flies_bit_for_bit_as_the_per_step_path(overrides: dict[str, object]
                                                               ) -> None:
    sc, compiled, per_step = _pair(overrides)
    runs = [simulate(sc, plant=p) for p in (compiled, per_step)]  # type: ignore[arg-type]
    a, b = runs
    assert a.status == b.status and a.reason == b.reason and a.n == b.n > 100
    for name in ("p_W", "v_W", "q_WB", "omega_B", "F_applied", "M_applied", "F_cmd", "M_cmd"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for part, w in a.extra["aero_wrench_W"].items():
        np.testing.assert_array_equal(w, b.extra["aero_wrench_W"][part], err_msg=part)
    np.testing.assert_array_equal(compiled.data.qpos, per_step.data.qpos)  # type: ignore
    np.testing.assert_array_equal(compiled.data.qvel, per_step.data.qvel)  # type: ignore
    np.testing.assert_array_equal(compiled.data.act, per_step.data.act)  # type: ignore
    if sc.sensors.imu.enabled:
        ia, ib = compiled.imu_samples(), per_step.imu_samples()  # type: ignore[attr-defined]
        assert ia is not None and ib is not None
        for x, y in zip((ia.t, ia.gyro_B, ia.accel_B), (ib.t, ib.gyro_B, ib.accel_B),
                        strict=True):
            np.testing.assert_array_equal(x, y)


def test_a_nan_mid_period_stops_both_paths_at_the_same_step() -> None:
    sc, compiled, per_step = _pair({})
    reasons, times = [], []
    for p in (compiled, per_step):
        p.reset(initial_state(sc))  # type: ignore[attr-defined]
        for k in range(3):
            p.step(0.01 * k, np.array([0.0, 0.0, 5.9]), np.zeros(3))  # type: ignore
        # a NaN in a wing joint's velocity: the check before the 1st step of the period sees it
        p.data.qvel[-1] = np.nan  # type: ignore[attr-defined]
        p.step(0.03, np.array([0.0, 0.0, 5.9]), np.zeros(3))  # type: ignore[attr-defined]
        reasons.append(p.warnings())  # type: ignore[attr-defined]
        times.append(float(p.data.time))  # type: ignore[attr-defined]
    assert reasons[0] is not None and reasons[0] == reasons[1]
    assert "non-finite state at t = 0.03" in reasons[0]
    assert times[0] == times[1]


def test_without_the_library_the_plant_says_so_and_steps_from_python(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from fwa_mj.plants.mujoco import plant as plant_mod

    monkeypatch.setattr(loop, "period_loop", None)
    monkeypatch.setattr(loop, "UNAVAILABLE_REASON", "no libmujoco shared library in /nowhere")
    monkeypatch.setattr(plant_mod, "_said", set())
    sc = load_scenario(SCENARIO,
                       {"plant.kind": "mujoco", "duration_s": 3.0})
    first, second = make_plant(sc), make_plant(sc)
    assert first._loop is None and second._loop is None  # type: ignore[attr-defined]
    err = capsys.readouterr().err
    assert err.count("no libmujoco shared library in /nowhere") == 1  # said once
    first.step(0.0, np.array([0.0, 0.0, 5.9]), np.zeros(3))  # type: ignore[attr-defined]
    assert first.warnings() is None  # type: ignore[attr-defined]
