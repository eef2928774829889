"""The wrench mode's inputs evaluated at every RK4 stage (fwa_mj/plants/mujoco/stages.py,
docs/design.md §9, "Stage coupling"): what it changes, where it acts and what it leaves alone."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fwa_mj import load_scenario, simulate
from fwa_mj.plants.mujoco import stages
from fwa_mj.plants.mujoco.config import (
    STEP_HELD_S,
    STEP_STAGE_COUPLED_S,
    MujocoPlantConfig,
    physics_step,
)
from fwa_mj.plants.mujoco.plant import MujocoPlant
from fwa_mj.schema import ConfigError
from fwa_mj.sim import initial_state


def _hover(coupling: str, timestep_s: float, duration_s: float = 1.0, **ov: object) -> np.ndarray:
    sc = load_scenario("mujoco_hover", {"duration_s": duration_s, "evaluation_start_s": 0.0,
                                        "plant.mujoco.coupling": coupling,
                                        "plant.mujoco.timestep_s": timestep_s, **ov})
    res = simulate(sc)
    assert res.status.value == "completed"
    return np.hstack([res.p_W, res.euler])


def test_stage_coupling_cuts_the_step_error_more_than_tenfold() -> None:
    """Against a 1/16 ms reference of the same physics, the hover flown with the inputs coupled
    per stage at the default 1 ms is closer than the hover with the inputs held over a step at
    the old default 0.25 ms (measured over 2 s: 0.005 against 0.15 mm, 3.6e-4 against 6.0e-4
    rad): the held inputs, not the integrator, set the step's error. Both schemes converge to
    the same flight (the held one at first order)."""
    ref = _hover("stage", 0.0000625)
    stage = _hover("stage", STEP_STAGE_COUPLED_S)
    held = _hover("step", STEP_HELD_S)
    held_fine = _hover("step", 0.0000625)
    err_stage = np.abs(stage[:, :3] - ref[:, :3]).max()
    err_held = np.abs(held[:, :3] - ref[:, :3]).max()
    err_held_fine = np.abs(held_fine[:, :3] - ref[:, :3]).max()
    assert err_stage < err_held / 10
    assert err_held_fine < err_held / 2.5  # first order: four times finer, about 4x closer
    assert err_stage < 2e-5  # m


def _plant(coupling: str, **ov: object) -> MujocoPlant:
    sc = load_scenario("mujoco_hover", {"plant.mujoco.coupling": coupling, **ov})
    plant = MujocoPlant(sc)
    plant.reset(initial_state(sc))
    return plant


@pytest.mark.parametrize("coupling", ["stage", "step"])
def test_the_servo_targets_are_the_schedules_at_the_last_stage(coupling: str) -> None:
    """After a period the wing servos' targets in ctrl are the schedule's at the last stage
    evaluated: the period's end (RK4's fourth stage of its last step) when coupled per stage,
    the last step's start when held over it."""
    plant = _plant(coupling)
    dt = plant.timestep_s
    plant.step(0.0, np.zeros(3), np.zeros(3))
    t_last = plant.control_period_s if coupling == "stage" else plant.control_period_s - dt
    want = np.zeros(len(plant._servo_act))
    sched = plant.schedule(t_last)
    for i, (sel, ff) in enumerate(zip(plant._servo_sel, plant._servo_ff, strict=True)):
        j = 3 * int(sel)
        want[i] = sched[j] + ff[0] * sched[j + 1] + ff[1] * sched[j + 2]
    np.testing.assert_allclose(plant.data.ctrl[plant._servo_act], want, rtol=0, atol=1e-12)


def test_the_callback_is_restored_and_acts_on_its_own_data_only() -> None:
    """While the plant steps it owns MuJoCo's process-wide control callback; afterwards the
    previous one is back, the context names no data, and another model's mj_forward runs the
    user's callback, not the plant's."""
    calls: list[int] = []

    def mine(m: object, d: object) -> None:
        calls.append(1)

    plant = _plant("stage")
    other_m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>")
    other_d = mujoco.MjData(other_m)
    mujoco.set_mjcb_control(mine)
    try:
        plant.step(0.0, np.zeros(3), np.zeros(3))
        assert calls == []  # the plant's steps ran its callback, not the user's
        assert mujoco.get_mjcb_control() is mine
        assert stages.CTX_I[stages.CI_DATA] == 0
        xfrc = other_d.xfrc_applied.copy()
        mujoco.mj_forward(other_m, other_d)
        assert calls == [1]
        np.testing.assert_array_equal(other_d.xfrc_applied, xfrc)
    finally:
        mujoco.set_mjcb_control(None)


def test_the_python_callback_flies_as_the_compiled_one() -> None:
    """The numpy aerodynamics (the reference path) step the stages from a Python callback; the
    flight matches the compiled callback's to the aerodynamics backends' own agreement."""
    compiled = _hover("stage", STEP_STAGE_COUPLED_S, 0.3)
    python = _hover("stage", STEP_STAGE_COUPLED_S, 0.3, **{"plant.mujoco.aero.backend": "numpy"})
    np.testing.assert_allclose(python, compiled, rtol=0, atol=1e-9)


def test_the_default_step_follows_the_coupling() -> None:
    """timestep_s: null flies 1 ms when the inputs are coupled per stage (RK4, wrench mode) and
    0.25 ms otherwise; a written step always wins."""
    base = MujocoPlantConfig()
    assert physics_step(base) == STEP_STAGE_COUPLED_S == 0.001
    import dataclasses

    assert physics_step(dataclasses.replace(base, coupling="step")) == STEP_HELD_S
    assert physics_step(dataclasses.replace(base, actuation="flapping")) == STEP_HELD_S
    assert physics_step(dataclasses.replace(base, integrator="implicitfast")) == STEP_HELD_S
    assert physics_step(dataclasses.replace(base, timestep_s=0.0005)) == 0.0005


@pytest.mark.parametrize("ov", [{"plant.mujoco.actuation": "flapping"},
                                {"plant.mujoco.integrator": "implicitfast"}])
def test_stage_coupling_where_it_is_not_built_is_refused_by_name(ov: dict[str, str]) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario("mujoco_hover", {"plant.mujoco.coupling": "stage", **ov})
    assert any(i.path == "plant.mujoco.coupling" for i in err.value.issues)
