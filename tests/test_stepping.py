"""The MuJoCo plant's per-step work inside mj_step (fwa_mj/plants/mujoco/stepping/, docs/design.md
§11): the engine plugin against the Python path, what reaches the bodies at every RK4 stage
against the numpy specification (fwa_mj/plants/mujoco/aero.py), and what the plugin leaves
alone.

The plugin and the Python path run the same compiled function on the same arrays in the same
order, so after N periods the state, the applied wrench, the aerodynamic telemetry and the IMU
samples must be equal bit for bit (not close: equal), in both actuation modes; a NaN must stop
both at the same step with the same reason.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from fwa_mj import load_scenario, simulate
from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco import plant as plant_mod
from fwa_mj.plants.mujoco.stepping import plugin
from fwa_mj.sim import initial_state, make_plant

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SCENARIO = SCENARIOS / "paper_spiral_disturbed.yaml"
#: the article's helix tumbles within a second on the wings alone (README, "What the rig found"),
#: so the flapping mode is compared on the scenario written for it
FLAPPING = SCENARIOS / "flapping_cruise.yaml"
LIBRARY, WHY = plugin.library()

pytestmark = pytest.mark.skipif(LIBRARY is None, reason=f"no stepping plugin: {WHY}")
HOVER = np.array([0.0, 0.0, 5.9])


def _scenario(overrides: dict[str, object]) -> Any:
    path = FLAPPING if overrides.get("plant.mujoco.actuation") == "flapping" else SCENARIO
    return load_scenario(path, {"plant.kind": "mujoco", "duration_s": 3.0, **overrides})


def _python_plant(sc: Any, monkeypatch: pytest.MonkeyPatch) -> Any:
    """The same plant stepped from Python (what a machine without a C compiler flies)."""
    with monkeypatch.context() as mp:
        mp.setattr(plugin, "library", lambda: (None, "no C compiler (test)"))
        mp.setattr(plugin, "fallback_notice", lambda why: None)
        p = make_plant(sc)
    assert not p._stepper.compiled  # type: ignore[attr-defined]
    return p


@pytest.mark.parametrize("overrides", [
    {},
    {"plant.mujoco.actuation": "flapping", "duration_s": 2.5},
    {"sensors.imu.enabled": True, "plant.limits.lag_s": 0.02},
    {"plant.mujoco.integrator": "Euler", "sensors.imu.enabled": True, "duration_s": 2.5},
], ids=["wrench", "flapping", "wrench-imu-lag", "euler-imu"])
def test_the_plugin_flies_bit_for_bit_as_the_python_path(overrides: dict[str, object],
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    sc = _scenario(overrides)
    compiled, python = make_plant(sc), _python_plant(sc, monkeypatch)
    assert compiled._stepper.compiled  # type: ignore[attr-defined]
    a, b = (simulate(sc, plant=p) for p in (compiled, python))  # type: ignore[arg-type]
    assert a.status == b.status and a.reason == b.reason and a.n == b.n > 100
    for name in ("p_W", "v_W", "q_WB", "omega_B", "F_applied", "M_applied", "F_cmd", "M_cmd"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for part, w in a.extra["aero_wrench_W"].items():
        np.testing.assert_array_equal(w, b.extra["aero_wrench_W"][part], err_msg=part)
    for key in ("qpos", "qvel", "ctrl", "xfrc_applied"):
        np.testing.assert_array_equal(getattr(compiled.data, key), getattr(python.data, key))
    if sc.sensors.imu.enabled:
        ia, ib = compiled.imu_samples(), python.imu_samples()
        assert ia is not None and ib is not None and ia.t.shape[0] > 0
        for x, y in zip((ia.t, ia.gyro_B, ia.accel_B), (ib.t, ib.gyro_B, ib.accel_B),
                        strict=True):
            np.testing.assert_array_equal(x, y)


def test_a_period_is_one_mj_step_call_and_a_callable_wind_one_a_step(
        monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    step = mujoco.mj_step

    def counted(m: Any, d: Any, nstep: int = 1) -> None:
        calls.append(nstep)
        step(m, d, nstep=nstep)

    sc = _scenario({})
    p = make_plant(sc)
    p.reset(initial_state(sc))
    monkeypatch.setattr(mujoco, "mj_step", counted)
    p.step(0.0, HOVER, np.zeros(3))
    assert calls == [p.substeps]
    calls.clear()
    windy = plant_mod.MujocoPlant(sc, wind=lambda t, p_W: np.array([1.0, 0.0, 0.0]))
    windy.reset(initial_state(sc))
    windy.step(0.0, HOVER, np.zeros(3))
    assert calls == [1] * windy.substeps
    assert windy.warnings() is None


class _NanAfter:
    """A time-only disturbance (fwa_mj.disturbances.Disturbance's form) that turns NaN at t1."""

    o1_body = False
    elementwise_in_time = True

    def __init__(self, t1: float):
        self.t1 = t1

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        o = np.where((t >= self.t1)[:, None], np.nan, 0.0) * np.ones((t.shape[0], 3))
        return o, np.zeros_like(o)


@pytest.mark.parametrize("where", ["between periods", "mid-period table", "mid-period wind"])
def test_a_nan_stops_both_paths_at_the_same_step(where: str,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """Injected into a wing joint's velocity between periods, the check before the period's
    first step sees it; a NaN disturbance row (one mj_step call) or wind (a call per step)
    at step 4 of period 3 makes MuJoCo's accelerations non-finite in that step (its
    mjWARN_BADQACC), which the check at the step's end sees; the plant reports the same, and
    ends in the same state, on both paths."""
    sc = _scenario({})
    kw: dict[str, Any] = {}
    if where == "mid-period table":
        kw = {"disturbance": _NanAfter(0.0335)}
    elif where == "mid-period wind":
        kw = {"wind": lambda t, p_W: np.full(3, np.nan if t >= 0.0335 else 0.0)}
    plants = [plant_mod.MujocoPlant(sc, **kw)]
    with monkeypatch.context() as mp:
        mp.setattr(plugin, "library", lambda: (None, "no C compiler (test)"))
        mp.setattr(plugin, "fallback_notice", lambda why: None)
        plants.append(plant_mod.MujocoPlant(sc, **kw))
    reasons, states = [], []
    for p in plants:
        p.reset(initial_state(sc))
        for k in range(3):
            p.step(0.01 * k, HOVER, np.zeros(3))
        assert p.warnings() is None
        if where == "between periods":
            p.data.qvel[-1] = np.nan
        p.step(0.03, HOVER, np.zeros(3))
        reasons.append(p.warnings())
        states.append((p.data.qpos.copy(), p.data.qvel.copy(), float(p.data.time)))
    assert reasons[0] is not None and reasons[0] == reasons[1], reasons
    if where == "between periods":
        assert "non-finite state at t = 0.03 s" in reasons[0]
    else:
        assert reasons[0] == "MuJoCo warning at t = 0.035 s: mjWARN_BADQACC (info 0)"
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])
    assert states[0][2] == states[1][2]


def test_without_the_plugin_the_plant_says_so_once_and_flies(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(plugin, "library", lambda: (None, "no C compiler (cc) to build it"))
    monkeypatch.setattr(plugin, "_said", set())
    sc = _scenario({})
    first, second = make_plant(sc), make_plant(sc)
    err = capsys.readouterr().err
    assert err.count("no C compiler (cc) to build it") == 1  # said once
    assert "A C compiler and numba make it fast" in err
    first.step(0.0, HOVER, np.zeros(3))
    assert first.warnings() is None and not second._stepper.compiled  # type: ignore


def test_the_plugin_leaves_the_users_callbacks_and_other_data_alone() -> None:
    """The plugin is the model's, not a process-wide callback: the user's mjcb_control and
    mjcb_passive stay installed while the plant flies and after, the flight's numbers are the
    same with them, and a copy of the plant's data steps without the plant's kernel."""
    sc = _scenario({"duration_s": 0.2, "evaluation_start_s": 0.1})
    reference = simulate(sc)
    calls: list[str] = []
    p = make_plant(sc)  # (MjSpec.compile does not take Python callbacks: set them after)
    mujoco.set_mjcb_control(lambda m, d: calls.append("control"))
    mujoco.set_mjcb_passive(lambda m, d: calls.append("passive"))
    try:
        with_callbacks = simulate(sc, plant=p)
        assert calls.count("control") >= 4 * 20 and calls.count("passive") >= 4 * 20
        np.testing.assert_array_equal(with_callbacks.p_W, reference.p_W)
        assert mujoco.get_mjcb_control() is not None and mujoco.get_mjcb_passive() is not None
    finally:
        mujoco.set_mjcb_control(None)
        mujoco.set_mjcb_passive(None)
    p = make_plant(sc)
    p.reset(initial_state(sc))
    p.step(0.0, HOVER, np.zeros(3))
    other = copy.copy(p.data)  # MuJoCo's copy: the plugin's instance has no context there
    assert int(other.plugin_data[0]) == 0
    other.xfrc_applied[:] = 0.0
    mujoco.mj_step(p.model, other, nstep=5)
    assert not other.xfrc_applied.any()  # nobody wrote the aerodynamics into the copy


@pytest.mark.parametrize("path", ["paper_spiral", "flapping_cruise"])
def test_every_stage_gets_the_specifications_aerodynamics(path: str) -> None:
    """At every evaluation of the forward dynamics (RK4: four a step, the inputs coupled per
    stage) the wrench the plugin wrote into xfrc_applied is what the numpy specification
    (aero.wrench_numpy) gives for that evaluation's own kinematics and the wind, within 1e-12
    of the weight (moments: of the weight times a metre), in both actuation modes: checked
    from a user's mjcb_control, which MuJoCo calls right after the plugin and before the
    accelerations read xfrc_applied (the scenarios have no disturbance)."""
    sc = load_scenario(SCENARIOS / f"{path}.yaml", {
        "plant.kind": "mujoco", "duration_s": 0.3, "evaluation_start_s": 0.1,
        "plant.mujoco.wind.terms": [{"kind": "constant", "value": [1.5, -0.5, 0.2]}]})
    p = make_plant(sc)
    p.reset(initial_state(sc))
    weight = p.aircraft.mass_kg * p.aircraft.gravity_mps2
    el = p.elements
    worst: list[float] = []

    def check(m: Any, d: Any) -> None:
        ci = p._stepper.ci  # type: ignore[attr-defined]
        if d is not p.data or not ci[0]:  # the plant's own steps only (armed)
            return
        row = p._stepper.tab[int(ci[2])]  # type: ignore[attr-defined]  # step k's row
        wind = np.ascontiguousarray(np.broadcast_to(row[6:9], (el.count, 3)))
        xfrc, parts, elem = np.zeros((m.nbody, 6)), np.zeros((3, 6)), np.zeros((el.count, 6))
        aero.wrench_numpy(d.site_xpos, d.site_xmat, d.xipos, d.cvel, d.subtree_com, wind,
                          el.ints, el.floats, p.aircraft.air_density_kgpm3,
                          d.site_xpos[m.site("com").id], xfrc, parts, elem)
        worst.append(float(np.abs(d.xfrc_applied - xfrc).max()) / weight)

    mujoco.set_mjcb_control(check)
    try:
        for k in range(5):
            p.step(0.01 * k, HOVER if path == "paper_spiral" else np.zeros(3), np.zeros(3))
    finally:
        mujoco.set_mjcb_control(None)
    assert len(worst) == 5 * p.substeps * 4
    assert 0.0 < max(worst) <= 1e-12, max(worst)
