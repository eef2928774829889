#!/usr/bin/env python3
"""Where the time of one control period and one physics step goes (docs/performance.md).

    python tools/profile_period.py                    # paper_spiral_disturbed, both plants
    python tools/profile_period.py --plant mujoco --duration 10
    python tools/profile_period.py --flapping --duration 10   # flapping_cruise, both modes
    python tools/profile_period.py --flapping --set plant.mujoco.integrator=implicitfast

Flies the scenario with a timer around each stage of the closed loop (the runner's
observe / controller / checks / fly, and inside them the LESO, the MPC and its QP, the plant's
physics) and prints microseconds per control period by stage, median over --repeats flights;
for the MuJoCo plant also the cost of one physics step by part (bare mj_step, MuJoCo's
kinematics refresh, the compiled aerodynamics kernel), timed in isolation, and the period
loop's two paths (compiled, per-step) in the same process. The timers cost about 0.2 us
each (a handful per period), so the stage figures add up to slightly more than a flight
without them. The clock is this thread's CPU time (--clock wall for wall time): on a machine
shared with other work it counts only this process's, though caches shared with the others
still slow it; figures measured under load are good as ratios. --flapping profiles
flapping_cruise in both actuation modes instead (docs/design.md §12): the same stages, and in
the flapping mode the actuation's per-period command (the air velocity, the allocator's solve,
the settings) and finish (the delivered wrench), so the two columns show where the flapping
mode's extra time goes; --set KEY=VALUE sets a scenario key in both (e.g. the integrator).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fwa_mj import load_scenario, simulate  # noqa: E402
from fwa_mj import sim as sim_mod  # noqa: E402
from fwa_mj.commands import set_value, yaml_value  # noqa: E402
from fwa_mj.schema import ConfigError  # noqa: E402

SCENARIO = ROOT / "scenarios" / "paper_spiral_disturbed.yaml"
#: CPU time of this thread by default: on a shared machine it counts only this process's work
#: (--clock wall for wall time)
_clock: Callable[[], float] = time.thread_time


class _Timers:
    """Accumulated perf_counter seconds per stage name."""

    def __init__(self) -> None:
        self.s: dict[str, float] = defaultdict(float)

    def wrap(self, owner: Any, attr: str, name: str) -> Callable[[], None]:
        orig = getattr(owner, attr)
        acc = self.s

        def timed(*a: Any, **k: Any) -> Any:
            t0 = _clock()
            try:
                return orig(*a, **k)
            finally:
                acc[name] += _clock() - t0

        setattr(owner, attr, timed)
        return lambda: setattr(owner, attr, orig)


def _actuation_timers(timers: _Timers, plant: Any) -> list[Callable[[], None]]:
    """Timers on a MuJoCo plant's actuation mode (its command and finish) and, in flapping
    mode, inside them: the air velocity and the allocator's solve."""
    act = getattr(plant, "actuation", None)
    if act is None:
        return []
    undo = [timers.wrap(act, "command", "plant: actuation command (period start)"),
            timers.wrap(act, "finish", "plant: actuation finish (delivered wrench)")]
    allocator = getattr(act, "allocator", None)
    if allocator is not None:
        undo += [timers.wrap(allocator, "allocate", "  allocator solve (compiled)"),
                 timers.wrap(plant, "air_velocity_B", "  air velocity at the com (x2)")]
    return undo


def _timed_kernels(timers: _Timers, labels: dict[str, str]) -> Callable[[], None]:
    """Time the kernels the controller picks at its first period (fwa_mj._aot.kernel: the
    ahead-of-time build or numba's cached kernel) under `labels`; returns the undo."""
    from fwa_mj import _aot

    pick = _aot.kernel
    acc = timers.s

    def timed_pick(name: str, fallback: Callable[..., Any]) -> Callable[..., Any]:
        fn = pick(name, fallback)
        if name not in labels:
            return fn
        label = labels[name]

        def timed(*a: Any) -> Any:
            t0 = _clock()
            try:
                return fn(*a)
            finally:
                acc[label] += _clock() - t0

        return timed

    _aot.kernel = timed_pick  # type: ignore[assignment]
    return lambda: setattr(_aot, "kernel", pick)


def _stage_flight(sc: Any, compiled: bool) -> tuple[dict[str, float], int]:
    """One flight with timers; seconds per stage and the number of periods."""
    from fwa_mj.sim import ClosedLoop, make_controller

    timers = _Timers()
    ctrl = make_controller(sc)
    loop = ClosedLoop(sc)
    if not compiled and hasattr(loop.plant, "_loop"):
        loop.plant._loop = None  # type: ignore[attr-defined]
    undo = [timers.wrap(ClosedLoop, "observe", "observe: sensors, estimator, reference, "
                        "state checks"),
            timers.wrap(ClosedLoop, "verdict", "checks: command"),
            timers.wrap(loop.plant, "step", "plant: physics of the period"),
            timers.wrap(loop.plant, "log_step", "plant: telemetry (log_step)"),
            timers.wrap(sim_mod, "_checked", "runner: command copied and checked"),
            timers.wrap(sim_mod.TelemetryLog, "put", "runner: controller telemetry"),
            timers.wrap(ctrl, "update", "controller: total"),
            *_actuation_timers(timers, loop.plant)]
    pos = getattr(ctrl, "position", None)
    att = getattr(ctrl, "attitude", None)
    if getattr(ctrl, "compiled", False):  # LadrcMpc's compiled kernels, as the loop picks them
        undo.append(_timed_kernels(timers, {
            "ladrc_period": "controller: LADRC, force map, rates (one compiled call)",
            "mpc_prepare": "controller: MPC data update (compiled)",
            "mpc_accept": "controller: MPC accepted move (compiled)"}))
    elif pos is not None:
        undo.append(timers.wrap(pos, "update", "controller: LADRC (TD, LESO, law)"))
    if getattr(ctrl, "attitude_reference", None) is not None:
        undo.append(timers.wrap(ctrl.attitude_reference, "with_rates",
                                "controller: attitude reference"))
    if att is not None:
        undo.append(timers.wrap(att, "solve", "controller: MPC (model refresh, data, QP)"))
        undo.append(timers.wrap(att._qp, "solve", "controller: MPC QP solve"))
    t0 = _clock()
    try:
        res = simulate(sc, plant=loop.plant, controller=ctrl)
    finally:
        for u in undo:
            u()
    timers.s["total (simulate)"] = _clock() - t0
    return dict(timers.s), res.n


def stage_table(plant: str, duration: float, repeats: int, compiled: bool = True,
                sc: Any = None) -> dict[str, float]:
    """us per control period by stage, medians over `repeats` flights (after a warm-up);
    of SCENARIO on `plant`, or of the scenario sc when given."""
    if sc is None:
        sc = load_scenario(SCENARIO, {"plant.kind": plant, "duration_s": duration})
    _stage_flight(sc, compiled)  # warm-up: numba cache load, OSQP
    rows: dict[str, list[float]] = defaultdict(list)
    for _ in range(repeats):
        s, n = _stage_flight(sc, compiled)
        for k, v in s.items():
            rows[k].append(v / n * 1e6)
    return {k: float(statistics.median(v)) for k, v in rows.items()}


def physics_step_parts(reps: int = 4000) -> dict[str, float]:
    """us per physics step of the MuJoCo plant's parts, each timed alone (same model)."""
    import mujoco

    from fwa_mj.plants.mujoco.plant import _substep_nb
    from fwa_mj.sim import initial_state, make_plant

    sc = load_scenario(SCENARIO, {"plant.kind": "mujoco", "duration_s": 5.0})
    p: Any = make_plant(sc)
    p.reset(initial_state(sc))
    m, d = p.model, p.data
    F, M = np.array([0.0, 0.0, 5.9]), np.zeros(3)
    for k in range(5):
        p.step(0.01 * k, F, M)
    out: dict[str, float] = {}
    t0 = _clock()
    for _ in range(reps):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
    out["mj_kinematics + mj_comPos + mj_comVel (from Python)"] = (
        (_clock() - t0) / reps * 1e6)
    tables = p._tables(np.zeros(p.substeps), False, None)
    args = (p._fb, p._ib, *tables, d.ctrl, d.qpos, d.qvel, d.warning.number, d.site_xpos,
            d.site_xmat, d.xipos, d.cvel, d.subtree_com, d.xfrc_applied)
    _substep_nb(0, 0.05, *args)  # numba's load (the flights fly the ahead-of-time module)
    t0 = _clock()
    for _ in range(reps):
        _substep_nb(0, 0.05, *args)
    out["kernel: checks, actuation, aerodynamics, disturbance (numba, from Python)"] = (
        (_clock() - t0) / reps * 1e6)
    t0 = _clock()
    for _ in range(reps):
        mujoco.mj_step(m, d)
    out[f"bare mj_step ({sc.plant.mujoco.integrator})"] = (_clock() - t0) / reps * 1e6
    for label, compiled in (("compiled period loop", True), ("per-step path", False)):
        q: Any = make_plant(sc)
        if not compiled:
            q._loop = None
        q.reset(initial_state(sc))
        n = max(20, reps // q.substeps // 2)
        q.step(0.0, F, M)
        t0 = _clock()
        for k in range(1, n + 1):
            q.step(0.01 * k, F, M)
        out[f"plant.step per physics step, {label}"] = (
            (_clock() - t0) / (n * q.substeps) * 1e6)
    return out


class _NoQp:
    """A QP backend that answers "solved, no move" at once: the MPC's own cost alone."""

    #: status values, as a backend declares them (fwa_mj/control/ladrc_mpc/mpc.py)
    solved, solved_inaccurate, interrupted = 1, -101, -102

    def __init__(self, n: int, m: int) -> None:
        self.result = (self.solved, "solved", 0, np.zeros(n), np.zeros(m))

    def solve(self, q: Any, lo: Any, hi: Any) -> Any:
        return self.result

    def warm_start(self, x: Any, y: Any) -> None:
        pass

    def update_matrices(self, Px: Any, Ax: Any, Ax_idx: Any) -> None:
        pass


def _best_us(fn: Callable[[], Any], n: int = 2000, batches: int = 5) -> float:
    """us per call of fn, the fastest of `batches` batches of n calls (least disturbed by a
    shared machine)."""
    best = float("inf")
    for _ in range(batches):
        t0 = _clock()
        for _ in range(n):
            fn()
        best = min(best, (_clock() - t0) / n)
    return best * 1e6


def reduced_period_parts() -> dict[str, tuple[float, float]]:
    """us per call of each part of a reduced-plant period, timed alone on the state of a real
    flight (paper_spiral_disturbed after 3 s): (Python reference, compiled), NaN where a part
    has no twin. The QP is left out: solving one QP again from its own answer is not what a
    flight solves (the stage table has it)."""
    import math

    from fwa_mj import divergence
    from fwa_mj.control.ladrc_mpc import _kernels
    from fwa_mj.control.ladrc_mpc.controller import LadrcMpc
    from fwa_mj.control.ladrc_mpc.ladrc import force_exact, virtual_from_force
    from fwa_mj.histories import TelemetryLog
    from fwa_mj.rotations import euler_rates_matrix, euler_to_rotmat
    from fwa_mj.sim import ClosedLoop, controller_context

    sc = load_scenario(SCENARIO, {"plant.kind": "reduced", "duration_s": 3.0})
    c = sc.controller
    ctrls = {flag: LadrcMpc(c.ladrc, c.mpc, c.attitude_reference, controller_context(sc),
                            compiled=flag) for flag in (False, True)}
    loop = ClosedLoop(sc)
    for ctrl in ctrls.values():
        simulate(sc, controller=ctrl)
    obs = loop.observe(0)
    ref_c, fast_c = ctrls[False], ctrls[True]
    meas, ref = obs.measurement, obs.reference
    cmd = fast_c.update(obs.t, meas, ref)
    nan = math.nan
    out: dict[str, tuple[float, float]] = {}
    pos, fpos = ref_c.position, fast_c.position
    p_ref = ref.p_W.tolist()
    out["TD, three channels (fhan)"] = (_best_us(lambda: pos.td._step(p_ref)), nan)
    u0 = np.zeros(3)
    out["LESO, three channels"] = (_best_us(lambda: pos.leso.update(meas.p_W, u0)), nan)
    Y, k = pos._Y, pos._k
    out["PD law with -z3 (one product)"] = (_best_us(lambda: Y @ k), nan)
    out["LADRC update (TD + LESO + law)"] = (
        _best_us(lambda: pos.update(meas.p_W, ref.p_W, u0)),
        _best_us(lambda: fpos.update(meas.p_W, ref.p_W, u0)))
    R = np.eye(3)
    m, g = ref_c.m, ref_c.g

    def force_map() -> None:
        virtual_from_force(meas.applied_F_B, R, m, g)
        e = meas.euler
        F = force_exact(u0, euler_to_rotmat(e[0], e[1], e[2]), m, g)
        np.clip(F, -ref_c.F_lim, ref_c.F_lim)
        euler_rates_matrix(e[0], e[1]) @ meas.omega_B

    o4 = np.empty((4, 3))
    args = (fpos._zs, fpos._v, fpos._X, fpos._Y, fpos._G, fpos._k, fast_c._prm, fast_c.F_lim,
            fast_c._R_prev, fast_c._euler_ok, meas.euler, meas.omega_B, meas.applied_F_B,
            meas.p_W, ref.p_W, 0, o4, fast_c._x6)
    out["force map, clip, Euler rates / with the LADRC in one kernel"] = (
        _best_us(force_map), _best_us(lambda: _kernels.ladrc_period(*args)))
    att = ref_c.attitude_reference
    out["attitude reference (heading law)"] = (
        _best_us(lambda: att.with_rates(ref, 0.3, o4[2])), nan)
    mpcs = (ref_c.attitude, fast_c.attitude)
    y_ref = np.zeros((sc.controller.mpc.Np, 3))
    lin = mpcs[0].linearization_rates  # no re-linearisation in the loop below
    for mpc in mpcs:
        mpc._qp = _NoQp(mpc._n, mpc._m)
    mpc_r, mpc_f = mpcs
    out["MPC step without the QP (checks, data update, accepted move)"] = (
        _best_us(lambda: mpc_r.solve(ref_c._x6, y_ref, lin)),
        _best_us(lambda: mpc_f.solve(fast_c._x6, y_ref, lin)))
    G, w, qlu = mpc_r._G, mpc_r._w, mpc_r._qlu
    out["  of which G w (150 x 160, one BLAS call)"] = (
        _best_us(lambda: np.dot(G, w, out=qlu)), nan)
    out["MPC condensing (a re-linearisation; once a helix flight)"] = (
        _best_us(lambda: mpc_r._condense(np.array([0.01, 0.02, 0.5])), n=200), nan)
    tel = TelemetryLog((), 10)
    telemetry = dict(cmd.telemetry or {})
    out["command copied and checked, non-finite and failure checks"] = (_best_us(lambda: (
        sim_mod._checked(cmd), divergence.non_finite_command(cmd),
        divergence.controller_failed(cmd))), nan)
    out["controller telemetry stored"] = (_best_us(lambda: tel.put(1, telemetry)), nan)
    s = obs.state
    e = obs.euler
    F0 = np.zeros(3)
    out["measurement chain (truth + noise)"] = (
        _best_us(lambda: loop.sensors.read(1, 0.01, s, e, F0, F0)), nan)
    chain = loop.sensors.read(1, 0.01, s, e, F0, F0)
    out["section-13 sensors (none) and estimator truth"] = (_best_us(lambda: loop.estimator.update(
        0.01, loop.suite.read(1, 0.01, s, 0.0, chain, None))), nan)
    out["reference sample (helix)"] = (_best_us(lambda: loop.reference.sample(1.0)), nan)
    watch = divergence.AttitudeWatch(sc.divergence, sc.control_period_s)
    out["state checks (position error, attitude watch)"] = (_best_us(lambda: (
        divergence.position_error(s, ref.p_W, 20.0), watch(s, e))), nan)
    pl = loop.plant
    F, M = np.array([0.1, 0.2, 5.9]), np.array([0.01, 0.0, -0.01])
    out["reduced plant: one period (clip, 10 RK4 sub-steps)"] = (
        nan, _best_us(lambda: pl.step(0.5, F, M)))
    out["reduced plant: state(), applied(), warnings()"] = (
        _best_us(lambda: (pl.state(), pl.applied(), pl.warnings())), nan)
    return out


def flapping_tables(duration: float, repeats: int, overrides: dict[str, Any],
                    clock: str) -> int:
    """Print the stage table of flapping_cruise in wrench and flapping mode side by side."""
    path = ROOT / "scenarios" / "flapping_cruise.yaml"
    tables = {mode: stage_table("mujoco", duration, repeats, True, load_scenario(
        path, {**overrides, "duration_s": duration, "plant.mujoco.actuation": mode}))
        for mode in ("wrench", "flapping")}
    sets = "".join(f", {k}={v}" for k, v in overrides.items())
    print(f"\nflapping_cruise{sets}: us per control period ({clock} time, median of {repeats} "
          f"flights of {duration:g} s)      wrench  flapping")
    keys = list(tables["flapping"]) + [k for k in tables["wrench"] if k not in tables["flapping"]]
    for k in keys:
        print(f"  {k:<58}" + "".join(f"{tables[m].get(k, float('nan')):10.1f}"
                                      for m in ("wrench", "flapping")))
    w, f = tables["wrench"]["total (simulate)"], tables["flapping"]["total (simulate)"]
    print(f"  flapping / wrench: {f / w:.2f}x")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", choices=("reduced", "mujoco"), action="append")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    ap.add_argument("--flapping", action="store_true",
                    help="flapping_cruise in both actuation modes (module doc)")
    ap.add_argument("--set", action="append", type=set_value, metavar="KEY=VALUE",
                    help="with --flapping: a scenario key set in both modes")
    args = ap.parse_args()
    global _clock
    _clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    if args.flapping:
        try:
            ov = {key: yaml_value(key, text, "--set") for key, text in args.set or ()}
            return flapping_tables(args.duration, args.repeats, ov, args.clock)
        except ConfigError as exc:  # a bad --set: the schema's message, exit 2
            print(f"error: {exc}", file=sys.stderr)
            return 2
    for plant in args.plant or ["reduced", "mujoco"]:
        paths = [True, False] if plant == "mujoco" else [True]
        tables = [stage_table(plant, args.duration, args.repeats, c) for c in paths]
        head = "  compiled  per-step" if plant == "mujoco" else "      us"
        print(f"\n{plant}: us per control period ({args.clock} time, median of "
              f"{args.repeats} flights of {args.duration:g} s){head}")
        for k in tables[0]:
            print(f"  {k:<58}" + "".join(f"{t.get(k, float('nan')):10.1f}" for t in tables))
        if plant == "reduced":
            print(f"\nreduced: us per call ({args.clock} time), each part alone, best of 5 "
                  f"batches        Python  compiled")
            for k, (py, nb) in reduced_period_parts().items():
                print(f"  {k:<66}{py:8.2f}{nb:10.2f}")
        if plant == "mujoco":
            print(f"\nmujoco: us per physics step ({args.clock} time), each part alone")
            for k, v in physics_step_parts().items():
                print(f"  {k:<76}{v:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
