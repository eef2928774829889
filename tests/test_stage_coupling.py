"""The wrench mode's inputs evaluated at every RK4 stage (fwa_mj/plants/mujoco/stepping/stages.py,
docs/design.md §9, "Stage coupling"): what it changes, where it acts and what it leaves alone."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fwa_mj import load_scenario, simulate
from fwa_mj.plants.mujoco.config import (
    STEP_HELD_S,
    STEP_STAGE_COUPLED_S,
    MujocoPlantConfig,
    physics_step,
)
from fwa_mj.plants.mujoco.plant import MujocoPlant
from fwa_mj.plants.mujoco.stepping import stages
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
    """timestep_s: null flies 1 ms when the inputs are coupled per stage (RK4, either
    actuation mode) and 0.25 ms otherwise; a written step always wins."""
    import dataclasses

    base = MujocoPlantConfig()
    assert physics_step(base) == STEP_STAGE_COUPLED_S == 0.001
    assert physics_step(dataclasses.replace(base, actuation="flapping")) == 0.001
    assert physics_step(dataclasses.replace(base, coupling="step")) == STEP_HELD_S == 0.00025
    assert physics_step(dataclasses.replace(base, integrator="implicitfast")) == STEP_HELD_S
    assert physics_step(dataclasses.replace(base, timestep_s=0.0005)) == 0.0005


def test_stage_coupling_without_rk4_is_refused_by_name() -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario("mujoco_hover", {"plant.mujoco.coupling": "stage",
                                       "plant.mujoco.integrator": "implicitfast"})
    assert any(i.path == "plant.mujoco.coupling" for i in err.value.issues)


def _drive_targets_at(plant: MujocoPlant, frac: float) -> np.ndarray:
    """The flap drive's wing-servo targets a fraction `frac` of the way through the step just
    begun, from the step's starting drive state, written out from docs/design.md §12: f and
    the amplitudes on their exact first-order paths, the phase by the trapezoid of f."""
    from fwa_mj.plants.mujoco.actuation import servos as A

    fd = plant.actuation._fd  # type: ignore[attr-defined]
    dt = plant.timestep_s
    phase0, f0, al0, ar0 = (fd[A._D_STEP0 + j] for j in range(4))
    f = fd[A._D_FC] + (f0 - fd[A._D_FC]) * fd[A._D_AF] ** frac
    phase = phase0 + np.pi * (f0 + f) * frac * dt
    amp = [fd[c] + (a0 - fd[c]) * fd[A._D_AA] ** frac
           for a0, c in ((al0, A._D_ALC), (ar0, A._D_ARC))]
    sp = plant._sp  # type: ignore[attr-defined]
    w = 2 * np.pi * f
    th = np.tanh(sp[5] * np.cos(phase))
    ud = -sp[5] * w * np.sin(phase)
    udd = -sp[5] * w * w * np.cos(phase)
    sech2 = 1 - th * th
    pitch = (sp[3] + sp[4] * th * sp[6], sp[4] * sp[6] * sech2 * ud,
             sp[4] * sp[6] * (sech2 * udd - 2 * sech2 * th * ud * ud))
    out = []
    for i, (sel, ff) in enumerate(zip(plant._servo_sel, plant._servo_ff, strict=True)):
        if sel == 0:
            a = amp[i % 2]
            q = (a * np.sin(phase) + sp[1], a * w * np.cos(phase), -a * w * w * np.sin(phase))
        else:
            q = pitch
        out.append(q[0] + ff[0] * q[1] + ff[1] * q[2])
    return np.array(out)


def test_the_flap_drives_last_stage_targets_are_the_steps_end() -> None:
    """In the flapping mode, with the frequency and amplitudes moving (a new command), the
    servo targets left in ctrl after a period are the drive's at the end of its last step
    (RK4's fourth stage); the step's end state itself is what the drive advanced to."""
    from fwa_mj.plants.mujoco.actuation.servos import _D_AL, _D_F

    sc = load_scenario("flapping_cruise", {"plant.mujoco.coupling": "stage"})
    plant = MujocoPlant(sc, wind_tunnel=True)
    plant.reset(initial_state(sc))
    act = plant.actuation
    act.set_settings(np.array([7.0, 0.5, 0.4, 0.05, -0.05]))  # type: ignore[attr-defined]
    plant.hold_run(10, wind_W=np.array([-4.0, 0.0, 0.0]))
    fd = act._fd  # type: ignore[attr-defined]
    want = _drive_targets_at(plant, 1.0)
    np.testing.assert_allclose(plant.data.ctrl[plant._servo_act], want, rtol=0, atol=1e-12)
    assert fd[_D_F] != sc.aircraft.flap_frequency_hz and fd[_D_AL] != 0.5  # still moving
