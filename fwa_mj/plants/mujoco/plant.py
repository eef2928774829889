"""The MuJoCo ornithopter plant (docs/design.md §9): wings that really flap, aerodynamics every
step.

The plant owns MuJoCo. It loads ``models/ornithopter.xml`` through :class:`mujoco.MjSpec`, sets
it up from the scenario (timestep, integrator, gravity, actuator limits, wing strips, held
wings: :mod:`fwa_mj.plants.mujoco.model.setup`) and fits the fuselage's inertial so that the
composite mass and inertia about the "com" site equal the scenario's aircraft (article
Table 1) at the mid-stroke pose (:func:`fwa_mj.plants.mujoco.model.build._fit_fuselage`). Ids
are looked up by name once; nothing outside this package slices qpos.

Two rates (STYLE.md): :meth:`MujocoPlant.step` advances one control period ts, a whole number
of physics steps dt (default 1 ms). At every evaluation of the forward dynamics (RK4: four a
step) the plant's kernel runs inside ``mj_step`` (:mod:`fwa_mj.plants.mujoco.stepping`,
docs/design.md §11): the wing servos get their schedule with feedforward, the six body-wrench
motors the command (clipped, optionally lagged) or, in flapping mode, the drive and tail their
targets; the aerodynamics (article Eqs. 4-7, :mod:`fwa_mj.plants.mujoco.aero`) of that
evaluation's state go to ``xfrc_applied`` (world frame, every row overwritten), with the
disturbance o1, o2 on the fuselage at the com site (docs/design.md §9, "Stage coupling").
MuJoCo's warnings and the state's finiteness are read every step: a NaN ends the run with a
reason (``warnings()``), never a silent reset (auto-reset is disabled and enforced here).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import AircraftConfig, Scenario, resolved_aircraft
from fwa_mj.imu import ImuSamples
from fwa_mj.plants.base import PlantBase, PlantState
from fwa_mj.plants.mujoco import aero
from fwa_mj.plants.mujoco.actuation import make_actuation
from fwa_mj.plants.mujoco.config import physics_step, stage_coupled
from fwa_mj.plants.mujoco.imu_samples import ImuRecord
from fwa_mj.plants.mujoco.model.build import MassProperties, _composite, _fit_fuselage
from fwa_mj.plants.mujoco.model.files import model_file
from fwa_mj.plants.mujoco.model.setup import (
    FUSELAGE_DRAG_AREA_M2,
    aero_elements,
    balance_momentum,
    configure_spec,
    lookup_ids,
    mid_stroke_qpos,
)
from fwa_mj.plants.mujoco.stepping import layout as L
from fwa_mj.plants.mujoco.stepping import plugin
from fwa_mj.plants.mujoco.stepping.kernels import SP_LEN, flap_schedule
from fwa_mj.plants.mujoco.stepping.stepper import Stepper, writable_record
from fwa_mj.plants.mujoco.stepping.tables import (
    RunTables,
    TimeDisturbance,
    step_times,
    takes_one_argument,
)
from fwa_mj.plants.mujoco.telemetry import Telemetry
from fwa_mj.rotations import quat_to_rotmat

if TYPE_CHECKING:
    from fwa_mj.plants.flapping.allocator import Allocator

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: disturbance(t, state) -> (o1 (3,) m/s^2 world frame, o2 (3,) rad/s^2 body frame), per step
StateDisturbance = Callable[[float, PlantState], tuple[Array, Array]]
#: wind(t, p_W) -> (3,) m/s world-frame air velocity at p_W
WindField = Callable[[float, Array], Array]

__all__ = ["MujocoPlant", "flap_schedule", "FUSELAGE_DRAG_AREA_M2", "PITCH_TRANSITION_SHARPNESS"]

#: kappa of the feathering's tanh(kappa cos(2 pi f t)) transition: 3 keeps 3/4 of each half
#: stroke within 10 % of its pitch, the peak servo torque near 0.4 N m per wing (45 deg, 5.5 Hz)
PITCH_TRANSITION_SHARPNESS = 3.0
_WARNING_NAMES = tuple(mujoco.mjtWarning(i).name for i in range(L.N_WARNINGS))


class MujocoPlant(PlantBase):
    """The MJCF ornithopter as a :class:`~fwa_mj.plants.base.Plant` (docs/design.md §9).

    scenario: the resolved scenario (plant.limits, plant.mujoco, control period).
    aircraft: the aircraft the model is fitted to; default: the scenario's nominal aircraft
    scaled by plant.mass_scale and plant.inertia_scale (the plant flies the true aircraft, the
    controller keeps the nominal one).
    disturbance: article Eq. 29's o1 (m/s^2) and o2 (rad/s^2, body frame), applied on the
    fuselage at the com site as the force m o1 (world) and the torque R_WB (I o2). Two forms:
    a :class:`fwa_mj.disturbances.Disturbance`-like object (callable on an (n,) time array
    returning (o1 (n, 3), o2 (n, 3)), with attribute ``o1_body`` saying o1's frame), evaluated
    once per control period at every physics step's time; or a per-step callable
    ``disturbance(t, state) -> (o1 (3,) world, o2 (3,) body)``.
    wind: ``wind(t, p_W) -> (3,)`` m/s world, evaluated at the com once per physics step (the
    wind is taken uniform over the 1.1 m span; ``wind_at_elements=True`` evaluates it at each
    aerodynamic element instead, slower). None: the scenario's plant.mujoco.wind terms
    (uniform in space).
    model_path: MJCF file (default plant.mujoco.model, found by
    :func:`fwa_mj.plants.mujoco.model.files.model_file`).
    allocator: the flapping mode's control allocator (the component's build makes it from the
    wind tunnel's map, :func:`fwa_mj.plants.mujoco.build`); wind_tunnel: a flapping plant
    without one, its settings set directly (the tunnel itself).
    """

    #: True while MuJoCo's derived kinematics match qpos (after mj_forward, before a step)
    _kinematics_current = False

    def __init__(self, scenario: Scenario,
                 disturbance: TimeDisturbance | StateDisturbance | None = None,
                 wind: WindField | None = None,
                 model_path: str | Path | None = None,
                 *, wind_at_elements: bool = False, aircraft: AircraftConfig | None = None,
                 wind_tunnel: bool = False, allocator: Allocator | None = None):
        cfg = scenario.plant.mujoco
        self.aircraft = aircraft if aircraft is not None else resolved_aircraft(scenario)
        self.scenario = scenario
        self._timing(scenario)
        self.hold = bool(cfg.flapping.hold)
        self._bias = math.radians(cfg.flapping.bias_deg)
        self.aero_backend = aero.resolve_backend(cfg.aero.backend)
        #: how the controller's demand reaches the aircraft (docs/design.md §12)
        self.actuation = make_actuation(scenario, allocator=allocator, wind_tunnel=wind_tunnel)
        #: the aerodynamics, disturbance and wing schedule evaluated at every RK4 stage
        #: (plant.mujoco.coupling, docs/design.md §9)
        self.stage_coupled = stage_coupled(cfg)
        if cfg.coupling == "stage" and not self.stage_coupled:
            raise ValueError("plant.mujoco.coupling: stage coupling is built for RK4 only")
        self._disturbance(disturbance)
        self._wind_fn = wind
        self._wind_signal = None
        if wind is None and cfg.wind.terms:
            from fwa_mj.disturbances import Signal

            self._wind_signal = Signal(cfg.wind.terms)
        self._wind_at_elements = bool(wind_at_elements)
        self._tables = RunTables(self._dist_vec, self._wind_signal, self.control_period_s,
                                 self.timestep_s)
        lib = self._build_model(model_path if model_path is not None else cfg.model)
        self._buffers()
        self._stepper = self._make_stepper(lib)
        self._reason: str | None = None
        self._telemetry = Telemetry()
        self.reset(PlantState(np.zeros(3), np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3)))

    # -------------------------------------------------------------------------- set-up

    def _timing(self, scenario: Scenario) -> None:
        """The two rates: the control period and a whole number of physics steps in it."""
        self.control_period_s = float(scenario.control_period_s)
        dt = physics_step(scenario.plant.mujoco)
        ratio = self.control_period_s / dt
        n_sub = int(round(ratio))
        if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * ratio:
            raise ValueError(f"control_period_s = {self.control_period_s:g} s is not a whole "
                             f"multiple of the MuJoCo timestep plant.mujoco.timestep_s = {dt:g} s "
                             f"(ratio {ratio:.6g}); choose a timestep that divides the period")
        self.timestep_s = dt
        self.substeps = n_sub
        ac = self.aircraft
        self._mass = float(ac.mass_kg)
        self._inertia = np.asarray(ac.inertia_kgm2, dtype=float)
        self._rho = float(ac.air_density_kgpm3)
        self.flap_frequency_hz = float(ac.flap_frequency_hz)

    def _disturbance(self, disturbance: TimeDisturbance | StateDisturbance | None) -> None:
        self._dist_vec: TimeDisturbance | None = None
        self._dist_state: StateDisturbance | None = None
        self._o1_body = False
        if disturbance is not None:
            if hasattr(disturbance, "o1_body") or takes_one_argument(disturbance):
                self._dist_vec = cast(TimeDisturbance, disturbance)
                self._o1_body = bool(getattr(disturbance, "o1_body", False))
            else:
                self._dist_state = cast(StateDisturbance, disturbance)

    def _build_model(self, written: str | Path) -> plugin.Library | None:
        """Load, set up and fit the model; give it the stepping plugin's instance when the
        plugin is at hand (returned; None: the plant steps from Python, said once)."""
        sc = self.scenario
        path = model_file(written)
        self.model_path = path
        spec = mujoco.MjSpec.from_file(str(path))
        geom = configure_spec(spec, sc, self.aircraft, self.actuation, hold=self.hold,
                              bias_rad=self._bias)
        model = spec.compile()
        qmid = mid_stroke_qpos(model, hold=self.hold, bias_rad=self._bias)
        deficit = _fit_fuselage(spec, model, qmid, self._mass, self._inertia)
        lib, why = (plugin.library() if self.aero_backend == "numba" else
                    (None, "the numpy aerodynamics (plant.mujoco.aero.backend: numpy)"))
        if lib is not None:
            plugin.add_to_spec(spec, lib)
        else:
            plugin.fallback_notice(why)
        model = spec.compile()
        self.spec, self.model = spec, model
        self.data = mujoco.MjData(model)
        props = _composite(model, qmid)
        self.mass_properties = MassProperties(props.mass_kg, props.com_B, props.inertia_B,
                                              deficit)
        self._ids = lookup_ids(model, qmid, sc, hold=self.hold)
        self._motor_act = self.actuation.motor_ids(model)
        self._joint_qadr, self._joint_dadr = self._ids.joint_qadr, self._ids.joint_dadr
        self._servo_act, self._servo_sel = self._ids.servo_act, self._ids.servo_sel
        self._servo_ff = self._ids.servo_ff
        self._qadr, self._vadr, self._body = self._ids.qadr, self._ids.vadr, self._ids.body
        self.elements = aero_elements(model, sc.plant.mujoco.aero, geom)
        return lib

    def _buffers(self) -> None:
        """The kernels' arrays (docs/design.md §11, :mod:`fwa_mj.plants.mujoco.stepping.layout`)."""
        fl = self.scenario.plant.mujoco.flapping
        fb = np.zeros(L.FB_LEN)
        sp = fb[L.FB_SP:L.FB_SP + SP_LEN]  # the schedule (see flap_schedule)
        sp[0] = 0.0 if self.hold else math.radians(fl.amplitude_deg)
        sp[1] = self._bias
        sp[2] = 2.0 * math.pi * self.flap_frequency_hz
        up, down = math.radians(fl.pitch_up_deg), math.radians(fl.pitch_down_deg)
        sp[3], sp[4] = 0.5 * (up + down), 0.5 * (up - down)
        sp[5] = PITCH_TRANSITION_SHARPNESS
        sp[6] = 1.0 / math.tanh(PITCH_TRANSITION_SHARPNESS)
        tau, dt = float(self.scenario.plant.limits.lag_s), self.timestep_s
        a = math.exp(-dt / tau) if tau > 0 else 0.0  # the lag's exact discretisation
        fb[L.FB_LAG], fb[L.FB_LAG + 1] = a, (tau / dt * (1.0 - a) if tau > 0 else 0.0)
        fb[L.FB_RHO], fb[L.FB_MASS], fb[L.FB_DT] = self._rho, self._mass, dt
        fb[L.FB_INERTIA:L.FB_INERTIA + 3] = self._inertia
        ib = np.zeros(L.ib_length(), dtype=np.int64)
        ns = self._servo_act.shape[0]
        ib[L.IB_NSERVO], ib[L.IB_FUS], ib[L.IB_COM] = ns, self._ids.fuselage, self._ids.com_site
        ib[L.IB_SERVO_ACT:L.IB_SERVO_ACT + ns] = self._servo_act
        ib[L.IB_SERVO_SEL:L.IB_SERVO_SEL + ns] = self._servo_sel
        ib[L.IB_MOTOR:L.IB_MOTOR + 6] = self._motor_act
        ib[L.IB_O1BODY] = int(self._o1_body)
        ib[L.IB_WIND_EACH] = int(self._wind_at_elements and self._wind_fn is not None)
        ne = self.elements.count
        self._fb, self._ib = fb, ib
        self._sp = sp
        self._cmd, self._lag_state = fb[L.FB_CMD:L.FB_CMD + 6], fb[L.FB_LAGSTATE:L.FB_LAGSTATE + 6]
        self._applied_sum = fb[L.FB_APPLIED:L.FB_APPLIED + 6]
        self._sched = fb[L.FB_SCHED:L.FB_SCHED + 6]
        self._snap_parts = fb[L.FB_SNAP_PARTS:L.FB_SNAP_PARTS + 18].reshape(3, 6)
        self._seen = ib[L.IB_SEEN:L.IB_BROKE]
        self._parts, self._elem = np.zeros((3, 6)), np.zeros((ne, aero.ELEMENT_OUT))
        self._wind = np.zeros((ne, 3))
        self._elem_i = np.ascontiguousarray(self.elements.ints)
        self._elem_f = np.ascontiguousarray(self.elements.floats)

    def _make_stepper(self, lib: plugin.Library | None) -> Stepper:
        """The plant's runs of physics steps (:class:`fwa_mj.plants.mujoco.stepping.stepper
        .Stepper`), with the IMU's buffers when the scenario has one (docs/design.md §13)."""
        fd, di = self.actuation.bind(self)
        n_imu = self._imu_setup()
        ci = np.zeros(L.CI_LEN, dtype=np.int64)
        ci[L.CI_MODE] = self.actuation.kernel
        ci[L.CI_STAGES] = int(self.stage_coupled)
        ci[L.CI_QADR], ci[L.CI_VADR] = self._qadr, self._vadr
        if self._ids.imu_adr is not None:
            ci[L.CI_GYRO], ci[L.CI_ACCEL] = self._ids.imu_adr
        ci[L.CI_NFB], ci[L.CI_NIB], ci[L.CI_NTAB] = L.FB_LEN, self._ib.shape[0], 1
        ci[L.CI_NE], ci[L.CI_NS] = self.elements.count, self._servo_act.shape[0]
        ci[L.CI_NFD], ci[L.CI_NDI], ci[L.CI_NIMU] = fd.shape[0], di.shape[0], n_imu
        address, instance = None, -1
        if lib is not None:
            from fwa_mj.plants.mujoco.stepping import compiled

            address = compiled.kernel.address
            assert address is not None  # a compiled cfunc has one
            instance = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_PLUGIN,
                                         plugin.INSTANCE)
        buffers = {"fb": self._fb, "ib": self._ib, "imu": self._imu_rec.buffer,
                   "elem_f": self._elem_f, "wind": self._wind, "elem_out": self._elem,
                   "parts": self._parts, "ff": np.ascontiguousarray(self._servo_ff), "fd": fd,
                   "di": di, "elem_i": self._elem_i}
        return Stepper(self.model, self.data, buffers, ci, kernel_address=address,
                       instance=instance, numpy_aero=self.aero_backend == "numpy")

    def _imu_setup(self) -> int:
        """The IMU sampled every `_imu_every` physics steps (0: none), docs/design.md §13."""
        self._imu_every = 0
        self._imu: ImuSamples | None = None
        if self._ids.imu_adr is not None:
            rate = self.scenario.sensors.imu.rate_hz
            every = 1.0 / (rate * self.timestep_s)
            if abs(every - round(every)) > 1e-9 * every or round(every) < 1:
                raise ValueError(f"an IMU at {rate:g} Hz needs a whole number of physics "
                                 f"steps ({self.timestep_s:g} s) per sample")
            self._imu_every = int(round(every))
        self._imu_rec = ImuRecord(self._imu_every, self.substeps, self.timestep_s,
                                  self.aircraft.gravity_mps2)
        #: the MJCF accelerometer's readings of the last period
        self.imu_accel_instant_B = np.zeros((self._imu_rec.n, 3))
        return self._imu_rec.n

    # -------------------------------------------------------------------------- Plant protocol

    def reset(self, state: PlantState) -> None:
        """Put the aircraft in `state` at t = 0; wings on their schedule, actuators at rest."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._stepper.bind()
        q = np.asarray(state.q_WB, dtype=float)
        qa, va = self._qadr, self._vadr
        d.qpos[qa:qa + 3] = state.p_W
        d.qpos[qa + 3:qa + 7] = q / np.linalg.norm(q)
        d.qvel[va:va + 3] = state.v_W
        d.qvel[va + 3:va + 6] = state.omega_B  # free-joint angular qvel is in the body frame
        flap_schedule(0.0, self._sp, self._sched)
        for name, adr in self._joint_qadr.items():
            j = 0 if name.startswith("flap") else 3
            d.qpos[adr] = self._sched[j]
            d.qvel[self._joint_dadr[name]] = self._sched[j + 1]
        if self._joint_qadr:
            balance_momentum(m, d, self._vadr, self._body["fuselage"])
        d.time = 0.0
        d.xfrc_applied[:] = 0.0
        self._lag_state[:] = 0.0
        self.actuation.reset()
        self._parts[:] = 0.0
        self._elem[:] = 0.0
        self._seen[:] = 0
        self._reason = None
        mujoco.mj_forward(m, d)
        self._kinematics_current = True

    def step(self, t: float, F_B: Array, M_B: Array) -> None:
        """Advance one control period from t with the commanded (3,) F_B (N), (3,) M_B (N m)."""
        if self._reason is not None:
            return  # the run has ended; never step a broken state
        F = np.asarray(F_B, dtype=float)
        M = np.asarray(M_B, dtype=float)
        if not (np.isfinite(F).all() and np.isfinite(M).all()):
            self._reason = (f"non-finite command at t = {t:.6g} s: F_B = {F.tolist()}, "
                            f"M_B = {M.tolist()}")
            return
        self._snapshot()
        self.actuation.command(t, F, M)
        self._fly_period(t)

    def step_actuators(self, t: float, u: Array) -> None:
        """Advance one control period from t with the actuation mode's own actuator commands
        (the flapping mode's (5,) settings f Hz, A_L, A_R, elevator, rudder rad; clipped to
        their bounds)."""
        if self._reason is not None:
            return  # the run has ended; never step a broken state
        cmd = np.asarray(u, dtype=float)
        if not np.isfinite(cmd).all():
            self._reason = f"non-finite command at t = {t:.6g} s: actuators = {cmd.tolist()}"
            return
        self._snapshot()
        self.actuation.command_actuators(t, cmd)
        self._fly_period(t)

    def _fly_period(self, t: float) -> None:
        """The period's physics steps after the actuation took its command, then what was
        delivered and the IMU's samples."""
        done = self._advance(t, self.substeps)
        self.actuation.finish(done)
        if self._imu_every and done == self.substeps:
            self._imu_period()

    def _imu_period(self) -> None:
        """The period's IMU samples from the kernel's records (see :meth:`imu_samples`)."""
        d = self.data
        self.imu_accel_instant_B[:] = self._imu_rec.accel_instant
        self._imu = self._imu_rec.samples(d.qvel[self._vadr:self._vadr + 3],
                                          d.qpos[self._qadr + 3:self._qadr + 7])

    def imu_samples(self) -> ImuSamples | None:
        """The IMU's true samples of the last period, one every `_imu_every` physics steps:
        the MJCF gyro at the imu site (its rate at the sample's start) and the specific force
        as a delta-velocity accelerometer, R^T ((v_{j+1} - v_j) / dt + g e_z) with v the imu
        site's velocity (the free joint's origin) at the sample's bounds and R at its middle:
        the interval's mean, whatever the integrator does within it. The MJCF accelerometer
        (kept as imu_accel_instant_B) gives the acceleration at each step's first RK4 stage,
        which on the flapping model differs from the step's mean by some 5 m/s^2
        (docs/design.md §13)."""
        return self._imu

    def state(self) -> PlantState:
        """State of the com site read from the MJCF sensors (framepos, framelinvel, framequat,
        gyro): p_W, v_W (world), q_WB (wxyz), omega_B (body). mj_step leaves sensordata from
        before its last integration, so the sensors are recomputed for the current state
        first (mj_forward: one call per control period; the plant's kernel does nothing
        then). The rig adds its seeded noise to these; MuJoCo's own sensor noise attribute
        does nothing."""
        d = self.data
        mujoco.mj_forward(self.model, d)
        self._kinematics_current = True  # _snapshot needs no mj_kinematics of its own
        sd, a = d.sensordata, self._ids.sensor_adr
        return PlantState(sd[a["com_pos"]:a["com_pos"] + 3].copy(),
                          sd[a["com_linvel"]:a["com_linvel"] + 3].copy(),
                          sd[a["com_quat"]:a["com_quat"] + 4].copy(),
                          sd[a["com_gyro"]:a["com_gyro"] + 3].copy())

    def true_state(self) -> PlantState:
        """The free joint's own state (what the sensors measure), without recomputation."""
        qa, va = self._qadr, self._vadr
        d = self.data
        return PlantState(d.qpos[qa:qa + 3].copy(), d.qvel[va:va + 3].copy(),
                          d.qpos[qa + 3:qa + 7].copy(), d.qvel[va + 3:va + 6].copy())

    def applied(self) -> tuple[Array, Array]:
        """(F_B, M_B) delivered over the last period: in wrench mode the motors' period mean
        after limits and lag; in flapping mode the map's wrench of the actuators' state
        (:meth:`fwa_mj.plants.mujoco.actuation.flapping.FlappingActuation.applied`)."""
        return self.actuation.applied()

    def warnings(self) -> str | None:
        """Why the run must stop (non-finite command or state, MuJoCo warning), or None."""
        return self._reason

    # -------------------------------------------------------------------------- telemetry

    def _snapshot(self) -> None:
        """Body poses and wing angles at the start of the period (t_k), for log_step."""
        d, tel = self.data, self._telemetry
        if not self._kinematics_current:
            mujoco.mj_kinematics(self.model, d)
        ids = self._ids.body_ids
        tel.pose[:, 0:3] = d.xpos[ids]  # one gather each, not a loop over the bodies
        tel.pose[:, 3:7] = d.xquat[ids]
        if self.hold:
            tel.angles[:] = (self._bias, self._bias, 0.0, 0.0)
        for i, adr in enumerate(self._joint_qadr.values()):
            tel.angles[i] = d.qpos[adr]

    def log_step(self, k: int) -> None:
        """Keep row k of the telemetry (called by the runner after each step).

        Row k holds the values at the start of the period that was just flown (t_k, as the
        runner's other histories): body poses and wing angles, and the aerodynamic wrench and
        the wind (at the com) of that period's first physics step.
        """
        self._telemetry.keep(k)
        self.actuation.log_step(k)

    def history(self, n: int) -> dict[str, Any]:
        """The first n rows of the telemetry kept by :meth:`log_step`.

        body_poses: {body: (n, 7) [x y z qw qx qy qz] world}; wing_angles: {joint: (n,) rad};
        aero_wrench_W: {part: (n, 6) force N, moment N m about the com site, world};
        wind_W: (n, 3) m/s, the wind at the com, world (only when the plant has wind).
        """
        with_wind = self._wind_signal is not None or self._wind_fn is not None
        own = self._telemetry.history(n, self._body, with_wind)
        wind = {"wind_W": own.pop("wind_W")} if with_wind else {}
        return {**wind, **self.actuation.history(n), **own}

    def flap_angles(self) -> dict[str, float]:
        """Wing joint angles now, rad: flap_left/right (tip up +), pitch_left/right (LE up +)."""
        if self.hold:
            return {"flap_left": self._bias, "flap_right": self._bias, "pitch_left": 0.0,
                    "pitch_right": 0.0}
        return {name: float(self.data.qpos[adr]) for name, adr in self._joint_qadr.items()}

    def schedule(self, t: float) -> Array:
        """(6,) the wing schedule at t: phi, phi', phi'' (flap), theta, theta', theta'' (pitch).

        rad, rad/s, rad/s^2 (:func:`flap_schedule`); with flapping.hold, phi = bias, theta = 0.
        """
        out = np.zeros(6)
        if self.hold:
            out[0] = self._bias
        else:
            flap_schedule(t, self._sp, out)
        return out

    def body_poses(self) -> dict[str, tuple[Array, Array]]:
        """World poses now of fuselage, wing_left, wing_right, tail: (pos (3,) m, quat wxyz)."""
        mujoco.mj_kinematics(self.model, self.data)
        return {name: (self.data.xpos[b].copy(), self.data.xquat[b].copy())
                for name, b in self._body.items()}

    def wing_forces(self) -> dict[str, tuple[Array, Array]]:
        """Last physics step's aerodynamic wrench per part (wings, fuselage, tail).

        (force (3,) N, moment (3,) N m about the com site), both in the world frame.
        """
        return {name: (self._parts[i, 0:3].copy(), self._parts[i, 3:6].copy())
                for i, name in enumerate(aero.PART_NAMES)}

    def element_forces(self) -> tuple[tuple[str, ...], Array, Array]:
        """Last physics step's per-element forces: names, the points they acted at (n, 3) m
        (a wing strip's centre of pressure or the element's site, at that step's state) and the
        forces (n, 3) N, world."""
        return self.elements.names, self._elem[:, 3:6].copy(), self._elem[:, 0:3].copy()

    # -------------------------------------------------------------------------- inner loop

    def air_velocity_B(self, t: float, state: PlantState) -> Array:
        """(3,) air velocity relative to the com in the body frame, m/s: the plant's wind at
        the com at t minus the com's velocity (a headwind V gives (-V, 0, 0))."""
        if self._wind_signal is not None:
            w = self._wind_signal.at_scalar(t)
        elif self._wind_fn is not None:
            w = np.asarray(self._wind_fn(t, state.p_W), dtype=float)
        else:
            w = np.zeros(3)
        q = state.q_WB
        # sqrt(q . q) is np.linalg.norm's own arithmetic for a vector, without its wrapper
        return quat_to_rotmat(q / math.sqrt(q.dot(q))).T @ (w - state.v_W)

    def hold_run(self, n_steps: int, wind_W: Array | None = None,
                 elements: Array | None = None, omega_B: Array | None = None) -> Array:
        """Advance n physics steps with the fuselage pinned at its current pose and at rest.

        The wings flap on their schedule; the free joint's qpos/qvel are restored before every
        step, so the aerodynamics always see the held aircraft (trim analysis, tests). No
        disturbance, no motor command. wind_W (3,) m/s: uniform wind for the run (e.g. a
        headwind standing in for airspeed); None: still air.
        Returns (n, 3, 6): per step and part (wings, fuselage, tail) the aerodynamic force and
        moment about the com site, world frame (as :meth:`wing_forces`). elements: (n, ne, 6)
        receives each element's force (world, N) and point (world, m) per step. omega_B: (3,)
        rad/s, the held body turns at this constant body rate about the com site instead of
        resting: its pose stays pinned, so the air sees the rotation at that instant (a
        rotary balance: the body-rate derivatives of the wrench map, docs/design.md §12).
        The steps run inside one ``mj_step`` call as a flight's do (no Python per step).
        """
        qa, va = self._qadr, self._vadr
        pin = self.data.qpos[qa:qa + 7].copy()
        omega = np.zeros(3) if omega_B is None else np.asarray(omega_B, dtype=float)
        out = np.zeros((n_steps, len(aero.PART_NAMES), 6))
        self._cmd[:] = 0.0
        wind = np.zeros(3) if wind_W is None else np.asarray(wind_W, dtype=float)
        rec = None
        if elements is not None:
            rec = elements if writable_record(elements, n_steps, self.elements.count) \
                else np.zeros((n_steps, self.elements.count, 6))
        self._kinematics_current = False
        tab = self._stepper.table(1)
        tab[0] = 0.0
        tab[0, L.TAB_WIND:L.TAB_WIND + 3] = wind
        ib_each = int(self._ib[L.IB_WIND_EACH])
        self._ib[L.IB_WIND_EACH] = 0
        try:
            code, k = self._stepper.run(float(self.data.time), n_steps, stride=0,
                                        pin=(pin, omega), rec_parts=out, rec_elem=rec)
        finally:
            self._ib[L.IB_WIND_EACH] = ib_each
        if code != L.OK:
            self._set_reason(code, float(self.data.time) + k * self.timestep_s)
        if elements is not None and rec is not elements:
            elements[:n_steps] = rec
        self.data.qpos[qa:qa + 7] = pin
        self.data.qvel[va:va + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)
        return out

    def _advance(self, t0: float, n: int) -> int:
        """A control period's n physics steps from t0; returns how many were taken (fewer
        when the run broke): one ``mj_step`` call, or one a step when the wind or the
        disturbance is a Python callable evaluated per step."""
        self._kinematics_current = False  # the state moves on from here
        times = step_times(t0, n, self.timestep_s)
        tab = self._stepper.table(n)
        self._tables.fill(tab, times, held=False)
        hook = self._step_hook() if (self._dist_state is not None or (
            self._wind_fn is not None and self._wind_signal is None)) else None
        code, k = self._stepper.run(t0, n, hook=hook, imu_every=self._imu_every)
        self._telemetry.aero[:] = self._snap_parts
        self._telemetry.wind[:] = tab[0, L.TAB_WIND:L.TAB_WIND + 3]
        if code != L.OK:
            self._set_reason(code, t0 + k * self.timestep_s)
        return k

    def _step_hook(self) -> Callable[[int, float], None]:
        """Fill step k's table row from the Python callables before the step (the wind at the
        com, or at every element, and the state disturbance)."""
        m, d = self.model, self.data
        tab = self._stepper.tab
        each = bool(self._ib[L.IB_WIND_EACH])

        def hook(k: int, tk: float) -> None:
            if self._wind_fn is not None and self._wind_signal is None:
                mujoco.mj_kinematics(m, d)  # the elements' and the com's places now
                if each:
                    pts = d.site_xpos[self._elem_i[:, 0]]
                    for e in range(self.elements.count):
                        self._wind[e] = self._wind_fn(tk, pts[e])
                else:
                    tab[k, L.TAB_WIND:L.TAB_WIND + 3] = self._wind_fn(
                        tk, d.site_xpos[self._ids.com_site])
            if self._dist_state is not None:
                # the joint state is current; state() would re-run mj_forward inside the
                # physics loop for the sensors' sake
                o1, o2 = self._dist_state(tk, self.true_state())
                tab[k, L.TAB_DIST:L.TAB_DIST + 3], tab[k, L.TAB_DIST + 3:L.TAB_DIST + 6] = o1, o2

        return hook

    def _set_reason(self, code: int, t: float) -> None:
        if code == L.MJ_WARNING:
            warn = self.data.warning
            names = [f"{_WARNING_NAMES[i]} (info {int(warn.lastinfo[i])})"
                     for i in range(len(_WARNING_NAMES)) if warn.number[i] > self._seen[i]]
            self._reason = f"MuJoCo warning at t = {t:.6g} s: {', '.join(names)}"
        else:
            self._reason = f"non-finite state at t = {t:.6g} s"
        self._seen[:] = self.data.warning.number
