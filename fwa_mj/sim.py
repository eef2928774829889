"""The closed-loop runner: ``simulate(scenario) -> RunResult``.

Two rates, said out loud: the controller runs every `control_period_s`; the plant integrates
inside that period at its own step (RK4 sub-steps on the reduced plant, the MuJoCo timestep on
the MuJoCo plant), the command held constant over the period.

The runner owns the loop and nothing else. The plant and the controller come from their
components (:mod:`fwa_mj.registry`), the readings from the measurement chain
(:mod:`fwa_mj.sensors`), the divergence verdicts from small chained checks
(:mod:`fwa_mj.divergence`) and the derived histories from :mod:`fwa_mj.histories`. It never
plots, records or writes files.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj import divergence
from fwa_mj.config import Scenario, resolved_aircraft
from fwa_mj.control.base import (
    WRENCH,
    ActuatorSet,
    Command,
    Controller,
    ControllerContext,
    Measurement,
    Reference,
    SignalInterrupt,
)
from fwa_mj.disturbances import Disturbance
from fwa_mj.estimators.base import Estimator
from fwa_mj.histories import TelemetryLog, true_disturbance
from fwa_mj.plants.base import Plant, PlantState
from fwa_mj.references import make_reference
from fwa_mj.registry import (
    PlantBuild,
    controller_component,
    declared_telemetry,
    estimator_component,
    plant_component,
)
from fwa_mj.rotations import euler_to_quat, quat_to_euler
from fwa_mj.security import enforce_code_policy
from fwa_mj.sensors import MeasurementChain, SensorSuite

Array = NDArray[np.float64]

__all__ = ["ExitStatus", "RunResult", "BadCommand", "simulate", "make_controller", "make_plant",
           "controller_context", "initial_state", "ClosedLoop", "Observation", "EstimatorError",
           "make_estimator"]


class ExitStatus(enum.Enum):
    """How a run ended. INVALID: the run could not go on for a reason in its input, such as
    a controller that raised (the traceback is in RunResult.extra['traceback'])."""

    COMPLETED = "completed"
    DIVERGED = "diverged"
    INTERRUPTED = "interrupted"
    INVALID = "invalid"


@dataclass(frozen=True)
class RunResult:
    """Time histories of one run, one row per control period k (t_k = k ts).

    Row k holds the state and measurement at t_k and the command applied over [t_k, t_k+1).
    Shapes: (n,) or (n, 3) unless noted; units SI (m, m/s, rad, rad/s, N, N m, m/s^2).
    meas_v_air_B (in extra): the air-data reading the controller flew on, (n, 3) m/s.
    telemetry: the controller's own channels by name, (n, ...) each (e.g. the LADRC-MPC's
    ``eso_z`` (n, 3, 3), ``mpc_solve_s``); extra: the plant's own histories (e.g. the MuJoCo
    plant's ``body_poses``, ``wind_W``) and, for an invalid run, the ``traceback``.
    """

    scenario: Scenario
    status: ExitStatus
    reason: str
    t: Array
    p_W: Array
    v_W: Array
    q_WB: Array  # (n, 4) wxyz
    euler: Array  # roll, pitch, yaw (yaw unwrapped)
    omega_B: Array
    p_ref: Array
    v_ref: Array
    a_ref: Array
    euler_ref: Array
    meas_p: Array
    meas_euler: Array
    meas_omega: Array
    F_cmd: Array
    M_cmd: Array
    F_applied: Array
    M_applied: Array
    U_W: Array
    disturbance_true: Array  # total disturbance per channel: a_W - b0 U_applied (m/s^2)
    o1: Array  # the external o1 at t_k (m/s^2), in disturbance.force_frame (world by default)
    o2: Array  # the external o2 at t_k, body frame (rad/s^2)
    wall_s: float
    t_end_s: float
    telemetry: Mapping[str, NDArray[Any]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    #: (n, k) what an actuator-output controller asked of its k actuators (before the plant's
    #: clipping); (n, 0) for a wrench-output controller, whose F_cmd, M_cmd hold its output
    #: (and are NaN for an actuator output)
    actuator_cmd: Array = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def n(self) -> int:
        return int(self.t.size)


def _base_context(sc: Scenario) -> ControllerContext:
    ac, lim = sc.aircraft, sc.plant.limits
    return ControllerContext(
        mass_kg=ac.mass_kg, gravity_mps2=ac.gravity_mps2, inertia_kgm2=ac.inertia_kgm2,
        force_limit_N=lim.force_N, moment_limit_Nm=lim.moment_Nm,
        control_period_s=sc.control_period_s)


def actuator_set(sc: Scenario, output: str) -> ActuatorSet | None:
    """The actuators of `output` as the scenario's plant describes them (None for a wrench
    output); ValueError for an output the plant does not take (the loader refuses those
    first, :func:`fwa_mj.scenario.output_issues`)."""
    if output == WRENCH:
        return None
    plant = plant_component(sc)
    if output not in plant.outputs(sc) or plant.actuators is None:
        raise ValueError(f"the {plant.name} plant does not describe actuators {output!r}")
    return plant.actuators(sc, output)


def controller_context(sc: Scenario) -> ControllerContext:
    """What the flight computer knows: the nominal aircraft, the limits, the period; for a
    controller declared to output actuator commands, those actuators and the aerodynamic
    database the plant's component gives a flight computer (docs/design.md, "Components")."""
    ctx = _base_context(sc)
    output = controller_component(sc).output(sc)
    if output == WRENCH:
        return ctx
    plant = plant_component(sc)
    database = plant.aero_database(sc, output) if plant.aero_database is not None else None
    return dataclasses.replace(ctx, output=output, actuators=actuator_set(sc, output),
                               aero_database=database)


def make_controller(sc: Scenario) -> Controller:
    """The scenario's controller, built by its registered component. Code the command line
    did not consent to is refused here, whatever resolved the scenario (fwa_mj/security.py)."""
    enforce_code_policy(sc, sc.name)
    return controller_component(sc).build(sc, controller_context(sc))


def make_estimator(sc: Scenario) -> Estimator:
    """The scenario's estimator, built by its registered component (docs/design.md §13)."""
    return estimator_component(sc).build(sc, _base_context(sc))


def make_plant(sc: Scenario, disturbance: Disturbance | None = None) -> Plant:
    """The scenario's plant, built by its registered component for the resolved aircraft."""
    enforce_code_policy(sc, sc.name)
    if disturbance is None:
        disturbance = Disturbance(sc.disturbance)
    dist = None if disturbance.is_zero else disturbance
    return plant_component(sc).build(PlantBuild(sc, resolved_aircraft(sc), dist))


def initial_state(sc: Scenario) -> PlantState:
    ini = sc.initial
    e = np.radians(np.asarray(ini.euler_deg, float))
    return PlantState(np.array(ini.position_m, float), np.array(ini.velocity_mps, float),
                      euler_to_quat(float(e[0]), float(e[1]), float(e[2])),
                      np.array(ini.body_rates_radps, float))


class BadCommand(ValueError):
    """A controller's output the runner cannot use (wrong type or shape, not numbers)."""


def _vector(cmd: Any, name: str, *, optional: bool) -> Array | None:
    value = getattr(cmd, name)
    if value is None and optional:
        return None
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        return value.copy()  # the common case: what np.array below makes of it, sooner
    try:
        v = np.array(value, dtype=np.float64)  # a copy: the controller may reuse its buffers
    except (TypeError, ValueError, OverflowError) as exc:
        raise BadCommand(f"Command.{name}: expected 3 numbers, got {type(value).__name__} "
                         f"({exc})") from None
    if v.shape != (3,):
        raise BadCommand(f"Command.{name}: expected 3 numbers, got shape {v.shape}")
    return v


def _actuator_vector(cmd: Any, actuators: ActuatorSet) -> Array:
    """Command.actuators as a (k,) float copy (NaN is left for the divergence check)."""
    value, k = cmd.actuators, len(actuators)
    if value is None:
        raise BadCommand(f"Command.actuators: the controller is declared to output the "
                         f"actuator commands {actuators.name!r} ({', '.join(actuators.names)}),"
                         f" got none")
    try:
        v = np.array(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise BadCommand(f"Command.actuators: expected {k} numbers "
                         f"({', '.join(actuators.names)}), got {type(value).__name__} "
                         f"({exc})") from None
    if v.shape != (k,):
        raise BadCommand(f"Command.actuators: expected {k} numbers "
                         f"({', '.join(actuators.names)}), got shape {v.shape}")
    return v


def _checked(cmd: Any, actuators: ActuatorSet | None = None) -> Command:
    """The controller's output as a Command of float vectors (copies; NaN is left for the
    divergence check, docs/design.md §10): (3,) F_B and M_B from a wrench-output controller,
    (k,) actuators from one declared to output `actuators` and nothing of the other kind;
    BadCommand for anything else: a broken controller ends the run as invalid."""
    if not isinstance(cmd, Command):
        raise BadCommand(f"update() returned {type(cmd).__name__}, not a Command")
    u: Array | None = None
    if actuators is None:
        if cmd.actuators is not None:
            raise BadCommand("Command.actuators: the controller is declared to output a body "
                             "wrench (F_B, M_B), got actuator commands (declare the output: "
                             "docs/design.md, \"Components\")")
        F_B, M_B = _fast_copy(cmd.F_B), _fast_copy(cmd.M_B)  # the common case, without a call
        if F_B is None:
            F_B = _vector(cmd, "F_B", optional=False)
        if M_B is None:
            M_B = _vector(cmd, "M_B", optional=False)
    else:
        if cmd.F_B is not None or cmd.M_B is not None:
            raise BadCommand(f"Command.F_B, M_B: the controller is declared to output the "
                             f"actuator commands {actuators.name!r}, got a body wrench "
                             f"(return Command(actuators=...) without F_B and M_B)")
        u = _actuator_vector(cmd, actuators)
        F_B = M_B = None
    telemetry = cmd.telemetry
    if telemetry is not None and type(telemetry) is not dict \
            and not isinstance(telemetry, Mapping):  # a dict passes without the ABC check
        raise BadCommand(f"Command.telemetry: expected a mapping of name to value, got "
                         f"{type(telemetry).__name__}")
    if cmd.failed is not None and not isinstance(cmd.failed, str):
        raise BadCommand(f"Command.failed: expected a reason string or None, got "
                         f"{type(cmd.failed).__name__}")
    euler_ref = _fast_copy(cmd.euler_ref)
    U_W = _fast_copy(cmd.U_W)
    return Command(F_B, M_B,
                   euler_ref=(euler_ref if euler_ref is not None
                              else _vector(cmd, "euler_ref", optional=True)),
                   U_W=U_W if U_W is not None else _vector(cmd, "U_W", optional=True),
                   telemetry=telemetry, failed=cmd.failed, actuators=u)


def _fast_copy(value: Any) -> Array | None:
    """A copy of a (3,) float64 array (what :func:`_vector` makes of one), else None."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == (3,):
        return value.copy()
    return None


def _controller_step(ctrl: Controller, k: int, t: float, meas: Any, ref: Any,
                     tel: TelemetryLog, actuators: ActuatorSet | None) -> Command:
    """reset (at k = 0) and update, the output checked against the declared output (the
    actuators of an actuator output, None for a wrench) and its telemetry logged."""
    if k == 0:
        ctrl.reset(meas)
    cmd = _checked(ctrl.update(t, meas, ref), actuators)
    if cmd.telemetry:
        try:
            tel.put(k, cmd.telemetry)
        except (TypeError, ValueError) as exc:
            raise BadCommand(str(exc)) from None
    return cmd


class EstimatorError(Exception):
    """The scenario's estimator raised in :meth:`ClosedLoop.observe` (the message says what
    and when; the estimator's own exception is its ``__cause__``)."""


@dataclass
class Observation:
    """What the loop sees at the start of control period k (t = k ts).

    state: the true state; euler: its (3,) Euler angles, rad, yaw unwrapped; measurement: the
    controller's reading (the estimator's output, docs/design.md §13); reference: the
    reference at t; diverged: the state checks' verdict (position error, attitude), or None.
    """

    k: int
    t: float
    state: PlantState
    euler: Array
    measurement: Measurement
    reference: Reference
    diverged: str | None


class ClosedLoop:
    """One period of the rig's closed loop without the controller: the plant, the measurement
    chain, the §13 sensors and estimator, the reference, the actuator delay and the divergence
    checks of a scenario.

    :func:`simulate` and the Gymnasium environment (:mod:`fwa_mj.envs`) both fly through it,
    so the two cannot drift apart. Per period k: ``obs = loop.observe(k)``, a command from the
    controller (or a policy), ``loop.verdict(obs, cmd)`` (a reason to stop, or None), then
    ``loop.fly(obs, cmd)`` (the plant's reason to stop, or None).

    output: what the commands are (:data:`fwa_mj.control.base.WRENCH` or an actuator set the
    plant takes; default: the scenario's controller's declared output); ``actuators`` is then
    that set (None for a wrench), whose values at t = 0 the actuators hold until a delayed
    command arrives (a wrench output gets zeros).
    """

    def __init__(self, sc: Scenario, *, plant: Plant | None = None,
                 disturbance: Disturbance | None = None, estimator: Estimator | None = None,
                 output: str | None = None):
        self.scenario = sc
        self.output = output if output is not None else controller_component(sc).output(sc)
        self.actuators = actuator_set(sc, self.output)
        self.control_period_s = sc.control_period_s
        self.n_periods = int(round(sc.duration_s / sc.control_period_s))
        self.disturbance = disturbance if disturbance is not None else Disturbance(
            sc.disturbance)
        self.reference = make_reference(sc.reference)
        self.plant = plant if plant is not None else make_plant(sc, self.disturbance)
        self.sensors = MeasurementChain(sc, self.n_periods + 1)
        self.suite = SensorSuite(sc)
        self.estimator = estimator if estimator is not None else make_estimator(sc)
        self._act_delay = sc.faults.actuator_delay_periods
        self._cmd_queue: list[Command] = []
        self._attitude_watch = divergence.AttitudeWatch(sc.divergence, sc.control_period_s)
        self._zero3 = np.zeros(3)
        self._s_next: PlantState | None = None
        self._applied = (self._zero3, self._zero3)  # what the actuators delivered last period
        self._yaw_prev: float | None = None
        self.plant.reset(initial_state(sc))

    def observe(self, k: int) -> Observation:
        """State, reading, reference and state checks of period k (call once per period).

        The measurement chain reads the true state (noise, faults), the §13 sensors add the
        IMU's readings of the period just flown and the position fixes that arrived, and the
        estimator turns them into the Measurement the controller flies on; an estimator that
        raises is reported as :class:`EstimatorError`.
        """
        t = k * self.control_period_s
        s = self._s_next if self._s_next is not None else self.plant.state()
        e_true = quat_to_euler(s.q_WB)
        yaw = float(e_true[2])
        if self._yaw_prev is not None:  # unwrap yaw for the histories (in Python floats: the
            # same IEEE operations as on the array's scalars; the sum of 0 turns is skipped
            # only where it changes nothing, yaw != 0, so -0.0 + 0.0 stays +0.0)
            turns = round((self._yaw_prev - yaw) / (2 * math.pi))
            if turns or yaw == 0.0:
                yaw += 2 * math.pi * turns
                e_true[2] = yaw
        self._yaw_prev = yaw
        F_app, M_app = self._applied if k > 0 else (self._zero3, self._zero3)
        chain = self.sensors.read(k, t, s, e_true, F_app, M_app,
                                  self.plant.air_velocity_B(t, s))
        reading = self.suite.read(k, t, s, float(e_true[2]), chain,
                                  self.plant.imu_samples() if k > 0 else None)
        try:
            if k == 0:
                self.estimator.reset(reading)
            meas = self.estimator.update(t, reading)
        except (Exception, SystemExit, GeneratorExit) as exc:
            # a bug in (a user's) estimator stops the run, never the rig (Ctrl-C passes)
            raise EstimatorError(
                f"the estimator raised {type(exc).__name__}: {exc} at t = {t:.3f} s") from exc
        ref = self.reference.sample(t)
        why = (divergence.position_error(s, ref.p_W,
                                         self.scenario.divergence.max_position_error_m)
               or self._attitude_watch(s, e_true))
        return Observation(k, t, s, e_true, meas, ref, why)

    def verdict(self, obs: Observation, cmd: Command) -> str | None:
        """Why the run must stop before `cmd` is flown: the command checks, then the state's."""
        return (divergence.non_finite_command(cmd) or divergence.controller_failed(cmd)
                or obs.diverged)

    def fly(self, obs: Observation, cmd: Command) -> str | None:
        """Fly period k with `cmd` (it reaches the actuators act_delay periods late); the
        plant's reason to stop, or None. A command with ``actuators`` goes to the plant's
        :meth:`~fwa_mj.plants.base.Plant.step_actuators`, a wrench to its ``step``."""
        pl = self.plant
        go: Command | None = cmd
        if self._act_delay:
            self._cmd_queue.append(cmd)
            go = self._cmd_queue.pop(0) if len(self._cmd_queue) > self._act_delay else None
        if go is None:  # nothing has reached the actuators yet
            if self.actuators is not None:
                pl.step_actuators(obs.t, self.actuators.initial)
            else:
                pl.step(obs.t, self._zero3, self._zero3)
        elif go.actuators is not None:
            pl.step_actuators(obs.t, go.actuators)
        else:
            assert go.F_B is not None and go.M_B is not None
            pl.step(obs.t, go.F_B, go.M_B)
        pl.log_step(obs.k)
        self._applied = pl.applied()
        warn = pl.warnings()
        self._s_next = pl.state()
        return warn

    @property
    def applied(self) -> tuple[Array, Array]:
        """(F_B N, M_B N m) the actuators delivered over the last period flown."""
        return self._applied

    @property
    def next_state(self) -> PlantState:
        """The state the last period flown ended in."""
        assert self._s_next is not None, "fly() has not been called"
        return self._s_next


def simulate(sc: Scenario, progress: Callable[[float, float], None] | None = None,
             stop: Callable[[], bool] | None = None,
             plant: Plant | None = None, controller: Controller | None = None,
             estimator: Estimator | None = None) -> RunResult:
    """Fly `sc` and return its histories.

    progress(t, duration) is called about every simulated second. stop() is polled every
    period: when it returns true the run ends as interrupted (the CLI wires it to SIGINT and
    SIGTERM). A KeyboardInterrupt raised inside the loop (e.g. from OSQP) has the same effect.
    plant / controller / estimator: pre-built instances (tests), else built from the scenario.

    Each period: the measurement chain reads the true state (noise, faults), the §13 sensors
    add the IMU's readings of the period just flown and the position fixes that arrived, the
    estimator turns them into the Measurement the controller flies on (docs/design.md §13).
    """
    wall0 = time.perf_counter()
    ts = sc.control_period_s
    disturbance = Disturbance(sc.disturbance)
    component = controller_component(sc)
    ctrl = controller if controller is not None else make_controller(sc)
    loop = ClosedLoop(sc, plant=plant, disturbance=disturbance, estimator=estimator)
    pl, n_max, est = loop.plant, loop.n_periods, loop.estimator
    actuators = loop.actuators  # the declared actuator output (None: a wrench)

    H: dict[str, Array] = {
        k: np.full((n_max, 3), np.nan) for k in (
            "p_W", "v_W", "euler", "omega_B", "p_ref", "v_ref", "a_ref", "euler_ref",
            "meas_p", "meas_v", "meas_euler", "meas_omega", "F_cmd", "M_cmd", "F_applied",
            "M_applied", "U_W", "v_next", "meas_v_air_B")}
    H["q_WB"] = np.full((n_max, 4), np.nan)
    H["actuator_cmd"] = np.full((n_max, len(actuators) if actuators is not None else 0), np.nan)
    tel = TelemetryLog(component.telemetry, n_max, known=declared_telemetry())

    status, reason = ExitStatus.COMPLETED, ""
    filled = 0  # rows of the histories written so far
    extra_info: dict[str, Any] = {}
    next_progress = 1.0
    try:
        for k in range(n_max):
            t = k * ts
            if stop is not None and stop():
                status, reason = ExitStatus.INTERRUPTED, "interrupted by signal"
                break
            try:
                obs = loop.observe(k)
            except EstimatorError as exc:  # a bug in (a user's) estimator: keep what flew
                status, reason = ExitStatus.INVALID, str(exc)
                extra_info["traceback"] = traceback.format_exc()
                break
            s, e_true, meas, ref = obs.state, obs.euler, obs.measurement, obs.reference
            try:
                cmd = _controller_step(ctrl, k, t, meas, ref, tel, actuators)
            except BadCommand as exc:  # the controller's output is unusable: keep what flew
                status = ExitStatus.INVALID
                reason = f"the controller returned a bad command at t = {t:.3f} s: {exc}"
                break
            except KeyboardInterrupt as exc:
                # a real Ctrl-C: the CLI's stop flag is set, or OSQP caught it (SignalInterrupt)
                if stop is None or stop() or isinstance(exc, SignalInterrupt):
                    raise
                status, reason = ExitStatus.INVALID, (
                    f"the controller raised KeyboardInterrupt at t = {t:.3f} s (no signal "
                    f"arrived)")
                extra_info["traceback"] = traceback.format_exc()
                break
            except BaseException as exc:  # noqa: B036 - SystemExit, GeneratorExit too: a bug
                # in (a user's) controller stops the run, never the rig; keep what flew
                status = ExitStatus.INVALID
                reason = (f"the controller raised {type(exc).__name__}: {exc} at t = {t:.3f} s")
                extra_info["traceback"] = traceback.format_exc()
                break
            filled = k + 1
            H["p_W"][k], H["v_W"][k], H["q_WB"][k] = s.p_W, s.v_W, s.q_WB
            H["euler"][k], H["omega_B"][k] = e_true, s.omega_B
            H["p_ref"][k], H["v_ref"][k], H["a_ref"][k] = ref.p_W, ref.v_W, ref.a_W
            H["meas_p"][k], H["meas_euler"][k], H["meas_omega"][k] = (
                meas.p_W, meas.euler, meas.omega_B)
            H["meas_v"][k] = meas.v_W
            if meas.v_air_B is not None:
                H["meas_v_air_B"][k] = meas.v_air_B
            if cmd.actuators is not None:
                H["actuator_cmd"][k] = cmd.actuators
            else:
                H["F_cmd"][k], H["M_cmd"][k] = cmd.F_B, cmd.M_B
            if cmd.euler_ref is not None:
                H["euler_ref"][k] = cmd.euler_ref
            if cmd.U_W is not None:
                H["U_W"][k] = cmd.U_W
            # ---- divergence checks on this period's state and command
            why = loop.verdict(obs, cmd)
            if why:
                # a NaN or an infinity the controller returned is its own fault (issue #14):
                # the run is invalid; anything else is the flight diverging
                bad = divergence.non_finite_command(cmd)
                status = ExitStatus.INVALID if bad else ExitStatus.DIVERGED
                reason = (f"the controller returned a {bad} at t = {obs.t:.3f} s" if bad
                          else why)
                break
            # ---- fly one period
            warn = loop.fly(obs, cmd)
            H["F_applied"][k], H["M_applied"][k] = loop.applied
            H["v_next"][k] = loop.next_state.v_W
            if warn is not None:
                status, reason = ExitStatus.DIVERGED, warn
                break
            if progress is not None and t + ts >= next_progress:
                progress(t + ts, sc.duration_s)
                next_progress += 1.0
    except KeyboardInterrupt:
        status, reason = ExitStatus.INTERRUPTED, "interrupted (Ctrl-C)"
        filled = max(0, filled - 1)  # the row being written may be incomplete
    n = filled
    dist_true = true_disturbance(
        H["q_WB"][:n], H["v_W"][:n], H["v_next"][:n], H["F_applied"][:n],
        mass_kg=sc.aircraft.mass_kg, gravity_mps2=sc.aircraft.gravity_mps2,
        b0=component.input_gain(sc), ts=ts)
    t_hist = np.arange(n, dtype=np.float64) * ts
    o1_h, o2_h = disturbance(t_hist) if n else (np.zeros((0, 3)), np.zeros((0, 3)))
    return RunResult(
        scenario=sc, status=status, reason=reason, t=t_hist,
        p_W=H["p_W"][:n], v_W=H["v_W"][:n], q_WB=H["q_WB"][:n], euler=H["euler"][:n],
        omega_B=H["omega_B"][:n], p_ref=H["p_ref"][:n], v_ref=H["v_ref"][:n],
        a_ref=H["a_ref"][:n], euler_ref=H["euler_ref"][:n], meas_p=H["meas_p"][:n],
        meas_euler=H["meas_euler"][:n], meas_omega=H["meas_omega"][:n],
        F_cmd=H["F_cmd"][:n], M_cmd=H["M_cmd"][:n], F_applied=H["F_applied"][:n],
        M_applied=H["M_applied"][:n], U_W=H["U_W"][:n], disturbance_true=dist_true,
        o1=o1_h, o2=o2_h, wall_s=time.perf_counter() - wall0, t_end_s=n * ts,
        telemetry=tel.trimmed(n), actuator_cmd=H["actuator_cmd"][:n],
        extra={**pl.history(n), **est.history(n), **loop.suite.history(),
               "meas_v_W": H["meas_v"][:n], "meas_v_air_B": H["meas_v_air_B"][:n],
               **extra_info})
