"""How MuJoCo's integrators apply a position servo's torque over one step, against the model
the wing servos' work is booked with (fwa_mj.plants.mujoco.actuation.servos.servo_scheme,
held_servo_torque; docs/design.md §12). The oracle is MuJoCo itself: one mj_step of a single
hinge, whose rate change M (v1 - v0) / dt is the torque the step held."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from fwa_mj.plants.mujoco.actuation.servos import (
    SCHEME_HELD_EXPLICIT_KV,
    SCHEME_HELD_IMPLICIT_KV,
    SCHEME_PATH,
    held_servo_torque,
    servo_scheme,
)

_XML = """<mujoco><option timestep="0.001" gravity="0 0 0" integrator="{integrator}"/>
<worldbody><body><joint name="j" type="hinge" axis="1 0 0"/>
<geom type="box" size="0.1 0.02 0.01" mass="0.5"/></body></worldbody>
<actuator><position joint="j" kp="250" kv="1.4" forcelimited="true"
forcerange="-{lim} {lim}"/></actuator></mujoco>"""

KP, KV = 250.0, 1.4
Q0, V0, U = 0.1, 1.0, 0.099  # unclamped torque kp (u - q0) - kv v0 = -1.65 N m


def _one_step(integrator: str, lim: float) -> tuple[mujoco.MjModel, float, float, float]:
    """(model, J, q1, v1) after one step from (Q0, V0) with target U."""
    m = mujoco.MjModel.from_xml_string(_XML.format(integrator=integrator, lim=lim))
    d = mujoco.MjData(m)
    d.qpos[0], d.qvel[0], d.ctrl[0] = Q0, V0, U
    mujoco.mj_forward(m, d)
    M = np.zeros((1, 1))
    mujoco.mj_fullM(m, d, M)
    mujoco.mj_step(m, d)
    return m, float(M[0, 0]), float(d.qpos[0]), float(d.qvel[0])


@pytest.mark.parametrize("integrator", ["Euler", "implicit", "implicitfast"])
@pytest.mark.parametrize("lim", [2.0, 0.5])  # 0.5 N m: the torque at (q0, v0) is clamped
def test_a_semi_implicit_step_holds_the_torque_the_booking_assumes(integrator: str,
                                                                    lim: float) -> None:
    m, J, q1, v1 = _one_step(integrator, lim)
    dt = m.opt.timestep
    scheme = servo_scheme(m)
    assert scheme == (SCHEME_HELD_EXPLICIT_KV if integrator == "Euler"
                      else SCHEME_HELD_IMPLICIT_KV)
    tau = held_servo_torque(scheme, KP, KV, U, Q0, V0, v1, -lim, lim)
    assert J * (v1 - V0) / dt == pytest.approx(tau, rel=1e-9)
    assert q1 - Q0 == pytest.approx(dt * v1, rel=1e-12)  # position from the new rate
    if lim == 0.5:
        assert tau == -0.5
    else:  # the alternative damping treatment is measurably different here
        other = (SCHEME_HELD_IMPLICIT_KV if scheme == SCHEME_HELD_EXPLICIT_KV
                 else SCHEME_HELD_EXPLICIT_KV)
        assert abs(held_servo_torque(other, KP, KV, U, Q0, V0, v1, -lim, lim) - tau) > 0.1


def test_rk4_is_booked_along_its_path() -> None:
    m, J, q1, v1 = _one_step("RK4", 2.0)
    assert servo_scheme(m) == SCHEME_PATH
    # RK4 is no held-torque step: its position is not q0 + dt v1
    assert abs(q1 - Q0 - m.opt.timestep * v1) > 1e-6
