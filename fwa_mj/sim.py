"""The closed-loop runner: ``simulate(scenario) -> RunResult``.

Two rates, said out loud: the controller runs every `control_period_s`; the plant integrates
inside that period at its own step (RK4 sub-steps on the reduced plant, the MuJoCo timestep on
the MuJoCo plant), the command held constant over the period.

The runner owns the loop and nothing else: it builds the plant, the controller, the reference,
the disturbances and the sensor noise from the scenario, flies, checks for divergence every
period and returns the complete time histories with an exit status. It never plots, records or
writes files.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import importlib.util
import math
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.config import AircraftConfig, Scenario
from fwa_mj.control.base import Command, Controller, ControllerContext, Measurement
from fwa_mj.disturbances import Disturbance, Signal
from fwa_mj.plants.base import Plant, PlantState
from fwa_mj.references import make_reference
from fwa_mj.rotations import euler_to_quat, quat_to_euler, quat_to_rotmat

Array = NDArray[np.float64]

__all__ = ["ExitStatus", "RunResult", "simulate", "make_controller", "make_plant",
           "controller_context"]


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
    eso_z: Array  # (n, 3, 3): channel x/y/z, state z1/z2/z3 (NaN when the controller has none)
    disturbance_true: Array  # total disturbance per channel: a_W - b0 U_applied (m/s^2)
    o1: Array  # the external o1 at t_k (m/s^2), in disturbance.force_frame (world by default)
    o2: Array  # the external o2 at t_k, body frame (rad/s^2)
    mpc_solve_s: Array
    mpc_iter: NDArray[np.int64]
    mpc_fallback: NDArray[np.bool_]
    wall_s: float
    t_end_s: float
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.t.size)


def controller_context(sc: Scenario) -> ControllerContext:
    ac, lim = sc.aircraft, sc.plant.limits
    return ControllerContext(
        mass_kg=ac.mass_kg, gravity_mps2=ac.gravity_mps2, inertia_kgm2=ac.inertia_kgm2,
        force_limit_N=lim.force_N, moment_limit_Nm=lim.moment_Nm,
        control_period_s=sc.control_period_s)


def make_controller(sc: Scenario) -> Controller:
    """The scenario's controller: ladrc_mpc, pid, or a user class named by `entry`."""
    ctx = controller_context(sc)
    c = sc.controller
    if c.kind == "ladrc_mpc":
        from fwa_mj.control.ladrc_mpc import LadrcMpc

        return LadrcMpc(c.ladrc, c.mpc, c.attitude_reference, ctx)
    if c.kind == "pid":
        from fwa_mj.control.pid import CascadedPid

        return CascadedPid(c.pid, c.attitude_reference, ctx)
    return load_custom_controller(str(c.entry), dict(c.params), ctx)


def load_custom_controller(entry: str, params: dict[str, Any],
                           ctx: ControllerContext) -> Controller:
    """Import 'package.module:Class' and build it as Class(params, ctx)."""
    if ":" not in entry:
        raise ValueError(f"controller.entry: expected 'package.module:Class', got {entry!r}")
    mod_name, _, attr = entry.rpartition(":")
    if mod_name.endswith(".py"):
        module = _import_file(Path(mod_name))
    else:
        try:
            module = importlib.import_module(mod_name)
        except ImportError as exc:
            raise ValueError(f"controller.entry: cannot import module {mod_name!r}: "
                             f"{exc}") from exc
    cls = getattr(module, attr, None)
    if cls is None:
        raise ValueError(f"controller.entry: module {mod_name!r} has no {attr!r}")
    try:
        ctrl = cls(params, ctx)
    except Exception as exc:  # the user's constructor refused its params: bad input
        raise ValueError(f"controller.entry: {entry} could not be built with params "
                         f"{params}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(ctrl, Controller):
        raise ValueError(f"controller.entry: {entry} does not implement the controller "
                         f"protocol (reset(measurement), update(t, measurement, reference))")
    return ctrl


def _import_file(path: Path) -> Any:
    """Import a controller from a .py file (the scenario loader made the path absolute)."""
    if not path.is_file():
        raise ValueError(f"controller.entry: no such file {str(path)!r}")
    name = f"fwa_mj_user_{abs(hash(str(path.resolve())))}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"controller.entry: cannot import {str(path)!r}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # the user's file failed to import: say so, with its error
        del sys.modules[name]
        raise ValueError(f"controller.entry: importing {str(path)!r} failed: "
                         f"{type(exc).__name__}: {exc}") from exc
    return module


def true_aircraft(sc: Scenario) -> AircraftConfig:
    """The aircraft the plant flies: the nominal one scaled by plant.mass_scale/inertia_scale
    (the controller keeps the nominal values)."""
    p = sc.plant
    if p.mass_scale == 1.0 and p.inertia_scale == (1.0, 1.0, 1.0):
        return sc.aircraft
    ix, iy, iz = (float(i * s) for i, s in zip(sc.aircraft.inertia_kgm2, p.inertia_scale,
                                                strict=True))
    inertia = (ix, iy, iz)
    return dataclasses.replace(sc.aircraft, mass_kg=sc.aircraft.mass_kg * p.mass_scale,
                               inertia_kgm2=inertia)


def make_plant(sc: Scenario, disturbance: Disturbance) -> Plant:
    dist = None if disturbance.is_zero else disturbance
    if sc.plant.kind == "reduced":
        from fwa_mj.plants.reduced import ReducedPlant

        return ReducedPlant(true_aircraft(sc), sc.plant.limits, sc.control_period_s,
                            sc.plant.reduced.substeps, dist, o1_body=disturbance.o1_body)
    from fwa_mj.plants.mujoco_plant import MujocoPlant

    return MujocoPlant(sc, disturbance=dist, wind=None)


def initial_state(sc: Scenario) -> PlantState:
    ini = sc.initial
    e = np.radians(np.asarray(ini.euler_deg, float))
    return PlantState(np.array(ini.position_m, float), np.array(ini.velocity_mps, float),
                      euler_to_quat(float(e[0]), float(e[1]), float(e[2])),
                      np.array(ini.body_rates_radps, float))


class _Sensors:
    """The measurement chain: truth + seeded noise, then outliers, dropout and latency.

    Each noise source has its own generator spawned from the run's seed (so turning one on
    never changes another's sequence); all draws are made for the whole run up front.
    Order: noise -> outliers -> dropout (held or NaN) -> delay.
    """

    def __init__(self, sc: Scenario, n: int):
        seq = np.random.SeedSequence(sc.seed)
        gens = [np.random.default_rng(s) for s in seq.spawn(5)]
        cfg = sc.noise
        sig = [np.asarray(s, float) for s in (cfg.position_sigma_m, cfg.velocity_sigma_mps,
                                              cfg.attitude_sigma_rad, cfg.body_rate_sigma_radps)]
        self.noise = [g.standard_normal((n, 3)) * s for g, s in zip(gens[:4], sig, strict=True)]
        f = sc.faults
        if f.outlier_probability > 0:
            g = gens[4]
            for i, s in enumerate(sig):
                hit = g.random(n) < f.outlier_probability
                signs = np.where(g.random((n, 3)) < 0.5, -1.0, 1.0)
                self.noise[i] += hit[:, None] * signs * (f.outlier_sigma * s)
        ts = sc.control_period_s
        self._drop = (-1, -1)
        if f.dropout_start_s is not None:
            k0 = int(math.ceil(f.dropout_start_s / ts - 1e-9))
            self._drop = (k0, k0 + int(round(f.dropout_duration_s / ts)))
        self._missing = f.dropout_mode == "missing"
        self._delay = f.sensor_delay_periods
        self._queue: list[Measurement] = []
        self._last: Measurement | None = None

    def read(self, k: int, t: float, s: PlantState, euler: Array, F_app: Array,
             M_app: Array) -> Measurement:
        nz = self.noise
        meas = Measurement(t=t, p_W=s.p_W + nz[0][k], v_W=s.v_W + nz[1][k],
                           euler=euler + nz[2][k], omega_B=s.omega_B + nz[3][k],
                           applied_F_B=F_app, applied_M_B=M_app)
        if self._drop[0] <= k < self._drop[1]:
            if self._missing or self._last is None:
                nan = np.full(3, np.nan)
                meas = Measurement(t, nan, nan.copy(), nan.copy(), nan.copy(), F_app, M_app)
            else:
                last = self._last
                meas = Measurement(last.t, last.p_W, last.v_W, last.euler, last.omega_B,
                                   F_app, M_app)
        else:
            self._last = meas
        if self._delay == 0:
            return meas
        self._queue.append(meas)
        if len(self._queue) > self._delay + 1:
            self._queue.pop(0)
        old = self._queue[0]  # the reading of `delay` periods ago (the oldest at the start)
        # actuator feedback is the flight computer's own, not delayed
        return Measurement(old.t, old.p_W, old.v_W, old.euler, old.omega_B, F_app, M_app)


def simulate(sc: Scenario, progress: Callable[[float, float], None] | None = None,
             stop: Callable[[], bool] | None = None,
             plant: Plant | None = None, controller: Controller | None = None) -> RunResult:
    """Fly `sc` and return its histories.

    progress(t, duration) is called about every simulated second. stop() is polled every
    period: when it returns true the run ends as interrupted (the CLI wires it to SIGINT and
    SIGTERM). A KeyboardInterrupt raised inside the loop (e.g. from OSQP) has the same effect.
    plant / controller: pre-built instances (tests), else built from the scenario.
    """
    wall0 = time.perf_counter()
    ts = sc.control_period_s
    n_max = int(round(sc.duration_s / ts))
    disturbance = Disturbance(sc.disturbance)
    ref_fn = make_reference(sc.reference)
    ctrl = controller if controller is not None else make_controller(sc)
    pl = plant if plant is not None else make_plant(sc, disturbance)
    sensors = _Sensors(sc, n_max + 1)
    act_delay = sc.faults.actuator_delay_periods
    cmd_queue: list[tuple[Array, Array]] = []
    b0 = sc.controller.ladrc.b0 if sc.controller.kind == "ladrc_mpc" else 1.0
    m, g = sc.aircraft.mass_kg, sc.aircraft.gravity_mps2
    div = sc.divergence
    max_tilt = math.radians(div.max_tilt_deg)
    persist_steps = max(1, int(math.ceil(div.persistence_s / ts)))

    H: dict[str, Array] = {
        k: np.full((n_max, 3), np.nan) for k in (
            "p_W", "v_W", "euler", "omega_B", "p_ref", "v_ref", "a_ref", "euler_ref",
            "meas_p", "meas_euler", "meas_omega", "F_cmd", "M_cmd", "F_applied", "M_applied",
            "U_W")}
    H["q_WB"] = np.full((n_max, 4), np.nan)
    eso = np.full((n_max, 3, 3), np.nan)
    mpc_s = np.full(n_max, np.nan)
    mpc_it = np.zeros(n_max, dtype=np.int64)
    mpc_fb = np.zeros(n_max, dtype=bool)
    v_next = np.full((n_max, 3), np.nan)

    pl.reset(initial_state(sc))
    zero3 = np.zeros(3)
    status, reason = ExitStatus.COMPLETED, ""
    filled = 0  # rows of the histories written so far
    extra_info: dict[str, Any] = {}
    s_next: PlantState | None = None
    F_done, M_done = zero3, zero3  # what the actuators delivered over the last period
    yaw_prev = None
    over_attitude = 0
    next_progress = 1.0
    extra_logger = getattr(pl, "log_step", None)
    try:
        for k in range(n_max):
            t = k * ts
            if stop is not None and stop():
                status, reason = ExitStatus.INTERRUPTED, "interrupted by signal"
                break
            s = s_next if s_next is not None else pl.state()  # the state the last step left
            e_true = quat_to_euler(s.q_WB)
            if yaw_prev is not None:  # unwrap yaw for the histories
                e_true[2] += 2 * math.pi * round((yaw_prev - e_true[2]) / (2 * math.pi))
            yaw_prev = float(e_true[2])
            F_app, M_app = (F_done, M_done) if k > 0 else (zero3, zero3)  # last period's
            meas = sensors.read(k, t, s, e_true, F_app, M_app)
            ref = ref_fn.sample(t)
            try:
                if k == 0:
                    ctrl.reset(meas)
                cmd: Command = ctrl.update(t, meas, ref)
                if not isinstance(cmd, Command):
                    raise TypeError(f"update() returned {type(cmd).__name__}, not a Command")
            except Exception as exc:  # a bug in (a user's) controller: stop, keep what flew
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
            H["F_cmd"][k], H["M_cmd"][k] = cmd.F_B, cmd.M_B
            if cmd.euler_ref is not None:
                H["euler_ref"][k] = cmd.euler_ref
            if cmd.U_W is not None:
                H["U_W"][k] = cmd.U_W
            if cmd.eso_z is not None:
                eso[k] = cmd.eso_z
            if cmd.mpc is not None:
                mpc_s[k], mpc_it[k], mpc_fb[k] = (cmd.mpc.solve_s, cmd.mpc.iterations,
                                                  cmd.mpc.fallback)
            # ---- divergence checks on this period's state and command
            if not (np.all(np.isfinite(cmd.F_B)) and np.all(np.isfinite(cmd.M_B))):
                status, reason = ExitStatus.DIVERGED, "non-finite command"
                break
            if cmd.failed:
                status, reason = ExitStatus.DIVERGED, cmd.failed
                break
            err = float(np.linalg.norm(s.p_W - ref.p_W))
            if err > div.max_position_error_m:
                status, reason = ExitStatus.DIVERGED, (
                    f"position error {err:.3g} m beyond the bound {div.max_position_error_m:g} m")
                break
            tilt = max(abs(e_true[0]), abs(e_true[1]))
            rate = float(np.linalg.norm(s.omega_B))
            if tilt > max_tilt or rate > div.max_rate_radps:
                over_attitude += 1
                if over_attitude >= persist_steps:
                    what = (f"tilt {math.degrees(tilt):.1f} deg beyond {div.max_tilt_deg:g} deg"
                            if tilt > max_tilt else
                            f"body rate {rate:.3g} rad/s beyond {div.max_rate_radps:g} rad/s")
                    status, reason = ExitStatus.DIVERGED, f"{what} for {div.persistence_s:g} s"
                    break
            else:
                over_attitude = 0
            # ---- fly one period (the command reaches the actuators act_delay periods late)
            if act_delay:
                cmd_queue.append((cmd.F_B, cmd.M_B))
                F_go, M_go = cmd_queue.pop(0) if len(cmd_queue) > act_delay else (zero3, zero3)
                pl.step(t, F_go, M_go)
            else:
                pl.step(t, cmd.F_B, cmd.M_B)
            if extra_logger is not None:
                extra_logger(k)
            F_done, M_done = pl.applied()
            H["F_applied"][k], H["M_applied"][k] = F_done, M_done
            warn = pl.warnings()
            s_next = pl.state()
            v_next[k] = s_next.v_W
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
    # True total disturbance per channel over each period (SPEC §4: what the LESO should see):
    # f = a_W - b0 U_applied, with a_W the period-mean acceleration and U_applied the virtual
    # control the delivered force gives through the attitude held at the period's start.
    F_app_h = H["F_applied"][:n]
    R = np.array([quat_to_rotmat(q) for q in H["q_WB"][:n]]) if n else np.zeros((0, 3, 3))
    U_app = np.einsum("nij,nj->ni", R, F_app_h) / m - np.array([0.0, 0.0, g])
    a_mean = (v_next[:n] - H["v_W"][:n]) / ts
    dist_true = a_mean - b0 * U_app
    t_hist = np.arange(n, dtype=np.float64) * ts
    o1_h, o2_h = disturbance(t_hist) if n else (np.zeros((0, 3)), np.zeros((0, 3)))
    return RunResult(
        scenario=sc, status=status, reason=reason, t=t_hist,
        p_W=H["p_W"][:n], v_W=H["v_W"][:n], q_WB=H["q_WB"][:n], euler=H["euler"][:n],
        omega_B=H["omega_B"][:n], p_ref=H["p_ref"][:n], v_ref=H["v_ref"][:n],
        a_ref=H["a_ref"][:n], euler_ref=H["euler_ref"][:n], meas_p=H["meas_p"][:n],
        meas_euler=H["meas_euler"][:n], meas_omega=H["meas_omega"][:n],
        F_cmd=H["F_cmd"][:n], M_cmd=H["M_cmd"][:n], F_applied=F_app_h,
        M_applied=H["M_applied"][:n], U_W=H["U_W"][:n], eso_z=eso[:n],
        disturbance_true=dist_true, o1=o1_h, o2=o2_h, mpc_solve_s=mpc_s[:n],
        mpc_iter=mpc_it[:n], mpc_fallback=mpc_fb[:n], wall_s=time.perf_counter() - wall0,
        t_end_s=n * ts, extra={**_plant_extra(pl, n), **extra_info})


def _plant_extra(pl: Plant, n: int) -> dict[str, Any]:
    get = getattr(pl, "history", None)
    return dict(get(n)) if get is not None else {}


__all__ += ["Signal", "initial_state", "load_custom_controller"]
