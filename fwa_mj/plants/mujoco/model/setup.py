"""Setting the MuJoCo plant's model up from a scenario (docs/design.md §9): the options, limits,
held wings and blade-element strip sites on the MjSpec (:func:`configure_spec`), the ids the
plant looks up by name once (:func:`lookup_ids`), and the aerodynamic elements' tables
(:func:`aero_elements`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco.config import physics_step
from fwa_mj.plants.mujoco.model.check import (
    BODIES,
    IMU_SENSORS,
    IMU_SITE,
    SENSORS,
    SERVO_JOINTS,
)

if TYPE_CHECKING:
    from fwa_mj.config import AircraftConfig, Scenario

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = ["FUSELAGE_DRAG_AREA_M2", "WINGS", "Ids", "configure_spec", "mid_stroke_qpos",
           "lookup_ids", "aero_elements", "balance_momentum"]

#: Fuselage drag areas (C_D S) along body x, y, z, m^2 (article Eq. 5 gives no values).
#: x: C_D 0.4 (blunt nose, exposed battery and motor) on the frontal area pi 0.025^2;
#: y, z: C_D 1.2 (circular cylinder in cross flow, Re ~ 1e4) on the 0.40 x 0.05 m side area.
FUSELAGE_DRAG_AREA_M2 = (0.4 * math.pi * 0.025**2, 1.2 * 0.40 * 0.05, 1.2 * 0.40 * 0.05)

WINGS = ("wing_left", "wing_right")
_INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
                "RK4": mujoco.mjtIntegrator.mjINT_RK4,
                "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
_REL_TOL = 1e-6  # model geometry vs AircraftConfig


def _rot_x(angle: float) -> Array:
    """(4,) wxyz quaternion of a rotation by angle (rad) about +x."""
    return np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])


def configure_spec(spec: mujoco.MjSpec, sc: Scenario, aircraft: AircraftConfig,
                   actuation: Any, *, hold: bool, bias_rad: float) -> dict[str, float]:
    """Options, limits, held wings and strip sites on the spec (the actuation mode's own edits
    by its ``configure``); returns the wing geometry (chord, root, tip, x_le, m)."""
    cfg = sc.plant.mujoco
    opt = spec.option
    opt.timestep = physics_step(cfg)
    opt.integrator = _INTEGRATORS[cfg.integrator]
    opt.gravity = np.array([0.0, 0.0, -aircraft.gravity_mps2])
    opt.density = 0.0  # MuJoCo's fluid model stays off: the rig computes the aerodynamics
    opt.viscosity = 0.0
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    if all(g.contype == 0 and g.conaffinity == 0 for g in spec.geoms):
        # visual geoms only: skip collision detection (~0.5 us per RK4 stage); a model
        # with a collidable ground keeps its contacts
        opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    if not sc.sensors.imu.enabled:  # an accelerometer costs mj_rnePostConstraint per step
        for name in IMU_SENSORS:
            sensor = spec.sensor(name)
            if sensor is not None:  # a model without an IMU flies without one
                spec.delete(sensor)
    actuation.configure(spec, sc)
    geom = _wing_planform(spec, aircraft)
    # blade-element strips (article Eq. 4): sites at the quarter chord, mid-strip
    n = cfg.aero.strips
    for wing, side in zip(WINGS, (1.0, -1.0), strict=True):
        body = spec.body(wing)
        for j in range(n):
            y = side * (geom["root"] + (j + 0.5) * (geom["tip"] - geom["root"]) / n)
            body.add_site(name=f"{wing}_strip{j:02d}",
                          pos=[geom["x_le"] - 0.25 * geom["chord"], y, 0.0],
                          group=4, size=[0.004, 0.004, 0.004])
    if hold:  # wings welded at mid-stroke: one rigid body (docs/design.md §9 cross-check)
        for name in SERVO_JOINTS:
            spec.delete(spec.actuator(f"{name}_servo"))
            spec.delete(spec.joint(name))
        spec.body("wing_left").quat = _rot_x(bias_rad)
        spec.body("wing_right").quat = _rot_x(-bias_rad)
    return geom


def _wing_planform(spec: mujoco.MjSpec, ac: AircraftConfig) -> dict[str, float]:
    """The wing planform from the membrane geoms, checked against AircraftConfig
    (docs/design.md §2)."""
    g = spec.geom("wing_left_membrane")
    chord = 2.0 * float(g.size[0])
    root = abs(float(g.pos[1])) - float(g.size[1])
    tip = abs(float(g.pos[1])) + float(g.size[1])
    x_le = float(g.pos[0]) + float(g.size[0])
    area = 2.0 * (tip - root) * chord
    if abs(tip - ac.half_span_m) > _REL_TOL * ac.half_span_m or \
            abs(area - ac.wing_area_m2) > _REL_TOL * ac.wing_area_m2:
        raise ValueError(f"{spec.modelname or 'model'}: wing half-span {tip:.6g} m and area "
                         f"{area:.6g} m^2 do not match aircraft.half_span_m = "
                         f"{ac.half_span_m:g} and aircraft.wing_area_m2 = "
                         f"{ac.wing_area_m2:g}; edit the model's wing geoms")
    return {"chord": chord, "root": root, "tip": tip, "x_le": x_le}


def mid_stroke_qpos(model: mujoco.MjModel, *, hold: bool, bias_rad: float) -> Array:
    """qpos of the mid-stroke pose: fuselage at the origin, flap = bias, pitch = 0."""
    q = model.qpos0.copy()
    if not hold:
        for name in ("flap_left", "flap_right"):
            q[model.jnt_qposadr[model.joint(name).id]] = bias_rad
    return q


@dataclass
class Ids:
    """What the plant looks up in the compiled model, once (docs/design.md §9)."""

    qadr: int                       #: the free joint's qpos address
    vadr: int                       #: its dof address
    body: dict[str, int]            #: the aircraft's bodies (model/check.py BODIES)
    fuselage: int
    com_site: int
    sensor_adr: dict[str, int]      #: the com site's sensors
    imu_adr: tuple[int, int] | None  #: the IMU's gyro and accelerometer sensordata addresses
    joint_qadr: dict[str, int]      #: the wing hinges' qpos addresses (none when held)
    joint_dadr: dict[str, int]      #: their dof addresses
    servo_act: IntArray             #: (ns,) the wing servos' actuator ids
    servo_sel: IntArray             #: (ns,) what each follows: 0 flap, 1 pitch
    servo_ff: Array                 #: (ns, 2) their feedforward kv/kp, J/kp

    @property
    def body_ids(self) -> IntArray:
        return np.array(list(self.body.values()), dtype=np.int64)


def lookup_ids(m: mujoco.MjModel, qmid: Array, sc: Scenario, *, hold: bool) -> Ids:
    """The ids of the root joint, the bodies, the com and IMU sites and sensors and the wing
    servos (with the servos' feedforward at the mid-stroke pose qmid), checked."""
    root = m.joint("root")
    if root.type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError("the model's 'root' joint must be a free joint")
    body = {name: m.body(name).id for name in BODIES}
    site = m.site("com")
    if m.site_bodyid[site.id] != body["fuselage"] or np.any(m.site_pos[site.id]) \
            or np.any(m.site_quat[site.id] != [1, 0, 0, 0]):
        raise ValueError("the 'com' site must sit at the fuselage frame's origin, unrotated")
    sensor_adr = {}
    for name, dim in SENSORS.items():
        sid = m.sensor(name).id
        if int(m.sensor_dim[sid]) != dim:
            raise ValueError(f"sensor {name!r} must have dimension {dim}")
        sensor_adr[name] = int(m.sensor_adr[sid])
    ids = Ids(int(m.jnt_qposadr[root.id]), int(m.jnt_dofadr[root.id]), body,
              body["fuselage"], site.id, sensor_adr, _imu_adr(m, sc, body["fuselage"]), {},
              {}, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    if not hold:
        _servos(m, qmid, ids)
    return ids


def _imu_adr(m: mujoco.MjModel, sc: Scenario, fuselage: int) -> tuple[int, int] | None:
    if not sc.sensors.imu.enabled:
        return None
    imu = m.site(IMU_SITE)
    if m.site_bodyid[imu.id] != fuselage or np.any(m.site_pos[imu.id]) \
            or np.any(m.site_quat[imu.id] != [1, 0, 0, 0]):
        raise ValueError("the 'imu' site must sit at the fuselage frame's origin, "
                         "unrotated (its velocity is the free joint's)")
    gy, ac = (m.sensor(name) for name in IMU_SENSORS)
    if int(m.sensor_dim[gy.id]) != 3 or int(m.sensor_dim[ac.id]) != 3:
        raise ValueError("the IMU sensors imu_gyro and imu_accel must be 3-D")
    return int(m.sensor_adr[gy.id]), int(m.sensor_adr[ac.id])


def _servos(m: mujoco.MjModel, qmid: Array, ids: Ids) -> None:
    """The wing servos, with their feedforward kv/kp and J/kp (J: the hinge's diagonal of the
    mass matrix at mid-stroke)."""
    d = mujoco.MjData(m)
    d.qpos[:] = qmid
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    act, sel, ff = [], [], []
    for name in SERVO_JOINTS:
        j = m.joint(name).id
        a = m.actuator(f"{name}_servo")
        kp, kv = float(a.gainprm[0]), -float(a.biasprm[2])
        if a.biasprm[1] != -kp or kp <= 0:
            raise ValueError(f"actuator {name}_servo must be a position servo")
        J = float(M[m.jnt_dofadr[j], m.jnt_dofadr[j]])
        act.append(a.id)
        sel.append(0 if name.startswith("flap") else 1)
        ff.append((kv / kp, J / kp))
        ids.joint_qadr[name] = int(m.jnt_qposadr[j])
        ids.joint_dadr[name] = int(m.jnt_dofadr[j])
    ids.servo_act = np.array(act, dtype=np.int64)
    ids.servo_sel = np.array(sel, dtype=np.int64)
    ids.servo_ff = np.array(ff, dtype=float).reshape(-1, 2)


def aero_elements(m: mujoco.MjModel, acfg: Any, geom: dict[str, float]) -> aero.AeroElements:
    """The aerodynamic elements of the model (article Eqs. 4-6): the wing strips, the
    fuselage's drag, the tail surfaces, as :class:`fwa_mj.plants.mujoco.aero.AeroElements`."""
    rows = []
    coef = aero.COEFFICIENT_SETS.index(acfg.coefficients)
    nul = (0.0, 0.0, 0.0)

    def add(name: str, site: str, part: int, kind: int, cid: int, area: float,
            cda: tuple[float, float, float]) -> None:
        sid = m.site(site).id
        body = int(m.site_bodyid[sid])
        rows.append((name, sid, body, int(m.body_rootid[body]), part, kind, cid, area, cda))

    if acfg.wings:
        dA = (geom["tip"] - geom["root"]) * geom["chord"] / acfg.strips
        for wing in WINGS:
            for j in range(acfg.strips):
                add(f"{wing}_strip{j:02d}", f"{wing}_strip{j:02d}", aero.WINGS,
                    aero.SURFACE, coef, dA, nul)
    if acfg.fuselage:
        add("fuselage", "fuselage_cp", aero.FUSELAGE, aero.BODY_DRAG, 0, 0.0,
            FUSELAGE_DRAG_AREA_M2)
    if acfg.tail:
        gh, gv = m.geom("tail_horizontal"), m.geom("tail_vertical")
        add("tail_horizontal", "tail_h_cp", aero.TAIL, aero.SURFACE, aero.FLAT_PLATE,
            4.0 * float(gh.size[0] * gh.size[1]), nul)
        add("tail_vertical", "tail_v_cp", aero.TAIL, aero.SURFACE, aero.FLAT_PLATE,
            4.0 * float(gv.size[0] * gv.size[2]), nul)
    # a moving centre of pressure on the wing strips only: the tail surfaces are hinged at
    # their quarter chord and fly at small angles of attack (docs/design.md §9)
    cop_chord = geom["chord"] if acfg.center_of_pressure == "moving" else 0.0
    chords = [cop_chord if r[4] == aero.WINGS else 0.0 for r in rows]
    return aero.AeroElements.build(rows, chords)


def balance_momentum(m: mujoco.MjModel, d: mujoco.MjData, vadr: int, root: int) -> None:
    """Set the free joint's velocity so that the whole aircraft has the momentum the
    scenario's state gives it (docs/design.md §9); vadr: the free joint's dof address, root:
    the fuselage's body id.

    The scenario's (v_W, omega_B) is the fuselage's velocity with the wings at rest
    relative to it; the wings start moving on their schedule, and their momentum would
    otherwise be taken from (or given to) the fuselage for the whole run: a 0.33 m/s climb
    and a pitch rate at t = 0 with the shipped schedule. The centroidal momentum (linear
    momentum, angular momentum about the composite centre of mass, mj_subtreeVel) is linear
    in qvel at fixed qpos, so the free joint's six velocities that give the momentum of
    (v_W, omega_B, wings at rest) with the wings moving are the solution of a 6 x 6 system.
    """
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)

    def momentum(qvel: Array) -> Array:
        d.qvel[:] = qvel
        mujoco.mj_comVel(m, d)
        mujoco.mj_subtreeVel(m, d)
        return np.concatenate([d.subtree_linvel[root] * m.body_subtreemass[root],
                               d.subtree_angmom[root]])

    qvel = d.qvel.copy()
    target_q = np.zeros_like(qvel)
    target_q[vadr:vadr + 6] = qvel[vadr:vadr + 6]
    target = momentum(target_q)
    wings_q = qvel.copy()
    wings_q[vadr:vadr + 6] = 0.0
    wings = momentum(wings_q)
    A = np.zeros((6, 6))
    for i in range(6):
        e = np.zeros_like(qvel)
        e[vadr + i] = 1.0
        A[:, i] = momentum(e)
    qvel[vadr:vadr + 6] = np.linalg.solve(A, target - wings)
    d.qvel[:] = qvel
