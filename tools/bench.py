#!/usr/bin/env python3
"""Benchmarks of the rig, medians over repeats, all figures from one run of this script.

    python tools/bench.py                 # everything
    python tools/bench.py --only reduced  # one section (reduced, mujoco, ..., scale, startup)
    python tools/bench.py --only scale --thousand   # + the 1,000-flight MuJoCo sweep (long)
    python tools/bench.py --repeats 7 --json bench.json

Sections
  reduced  real-time factor of paper_spiral_disturbed on the reduced plant (LADRC-MPC), and the
           MPC solve time (median, p99) inside those runs, with OSQP (the default) and with
           the dense solver (controller.mpc.solver: daqp). Target: >= 40x real time.
  mujoco   the same scenario on the MuJoCo plant, and the same model stepped bare (mj_step in a
           loop, no aerodynamics, no control) for as many physics steps; their ratio (the
           whole closed loop, controller included, per physics step: with 10 steps a period at
           the default 1 ms the controller's share per step is four times what it was at
           0.25 ms, so the old <= 4x no longer measures the plant; the speed section's plant
           ratio does). Target: >= 15x real time.
  record   wall time of a MuJoCo run with and without writing its Rerun recording.
           Target: recording <= 15 % of the run's wall time.
  sensors  the estimators' cost per control period (kf and complementary against truth, on the
           reduced plant, paper_spiral_imu_mocap for 10 s) and the IMU's cost inside the MuJoCo
           physics loop (mujoco_hover 5 s with and without sensors.imu, estimator truth);
           and each estimator's update() alone, replayed over the readings of that run
           (the cost of the filter itself, without the IMU model and the sensor chain),
           docs/design.md §13.
  sweep    Monte-Carlo samples per minute with 1 and 2 worker processes, parallel efficiency
           (throughput(2) / (2 throughput(1))), each a fresh `fwa-mj sweep`-like process timed
           from start to exit, medians of up to 3 alternating repeats. Target: >= 0.8.
  speed    issue #12's figures as a user meets them (docs/performance.md): the real-time
           factor `fwa-mj run` reports (metrics.json) for paper_spiral_disturbed on MuJoCo
           (target >= 40x) and on the reduced plant with OSQP (>= 100x) and daqp (>= 200x);
           the MuJoCo plant's cost per physics step over bare mj_step (<= 2x), with the
           compiled period loop and the per-step path side by side in one process; a 30 s
           MuJoCo `fwa-mj run` end to end with its recording (<= 1.5 s); warm start-up to the
           end of the first control period (<= 1 s); --cold adds a start with an empty
           kernel cache.
  startup  (docs/performance.md, "Start-up") what the forked recording helper and the forked
           sweep workers take off the critical path, each side by side with the path they
           replace, alternated in fresh processes: wall and CPU seconds (of the `fwa-mj`
           process alone, so other load does not count) to the end of the first control
           period of `fwa-mj run paper_spiral_disturbed --plant mujoco`, with the helper and
           with the recording written in process; a 30 s MuJoCo `fwa-mj run` end to end with
           its recording, both ways, and without a recording; the sweep efficiency at 2
           workers (as the scale section, --startup-samples flights) with forked and with
           spawned workers. Targets: first period <= 1 s, end to end <= 1.5 s, efficiency
           >= 0.9.
  flapping the MuJoCo plant flown by its wings (docs/design.md §12): real-time factor of
           flapping_cruise (--flapping-duration s of it), the allocation's cost per control
           period inside those runs (median, p99), the wrench map's build time cold (a fresh
           cache folder) and cached (read back), and the wall-time ratio of the flapping mode to
           the wrench mode on the same scenario (the modes alternate), with where the extra
           time per period goes (the allocator's solve; the attitude MPC's QP in each mode).
           --set KEY=VALUE sets a scenario key in both modes, e.g.
           --set plant.mujoco.integrator=implicitfast. Targets: >= 25x real time (issue
           #12), ratio <= 1.3x.
  scale    (docs/scaling.md) parallel efficiency at 2 workers on each plant with enough
           samples that the one-off start-up (about 2 s per process: imports, numba cache
           loads) is a small share, split into the parent's start-up and the sweep itself;
           and, with --thousand [N], the 1,000-flight MuJoCo robustness sweep
           (paper_spiral_robustness_mujoco at 30 s per flight) with 2 workers, timed from
           process start to exit (with N < 1000: N flights timed, the 1,000 extrapolated, said
           so). Targets: efficiency >= 0.9; 1,000 flights < 10 minutes.
Each run is single-threaded (BLAS threads pinned to 1), so "one core" figures are what they
say. The first run of each kind is a warm-up (numba JIT, OSQP, imports) and is not counted.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fwa_mj import compute_metrics, load_scenario, simulate  # noqa: E402
from fwa_mj.commands import set_value, yaml_value  # noqa: E402
from fwa_mj.plants.mujoco.config import physics_step  # noqa: E402
from fwa_mj.schema import ConfigError  # noqa: E402

SCENARIO = ROOT / "scenarios" / "paper_spiral_disturbed.yaml"


def _flapping_set_value(key: str, text: str) -> Any:
    """A --set value, read as ``fwa-mj run --set`` reads it."""
    return yaml_value(key, text, "--set")


def _median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def bench_reduced(repeats: int, solver: str = "osqp") -> dict[str, Any]:
    sc = load_scenario(SCENARIO, {"controller.mpc.solver": solver})
    simulate(sc)  # warm-up
    rtf, wall, med_us, p99_us = [], [], [], []
    for _ in range(repeats):
        res = simulate(sc)
        m = compute_metrics(res)
        wall.append(res.wall_s)
        rtf.append(res.t_end_s / res.wall_s)
        med_us.append(m["mpc"]["median_solve_us"])
        p99_us.append(m["mpc"]["p99_solve_us"])
    return {"scenario": sc.name, "solver": solver, "sim_s": sc.duration_s,
            "wall_s_median": _median(wall),
            "realtime_factor_median": _median(rtf), "mpc_median_solve_us": _median(med_us),
            "mpc_p99_solve_us": _median(p99_us), "target_realtime_factor": 40.0}


def _bare_step_seconds(sc: Any, n_steps: int) -> float:
    import mujoco

    from fwa_mj.plants.mujoco.plant import MujocoPlant

    plant = MujocoPlant(sc)
    model, data = plant.model, plant.data
    mujoco.mj_forward(model, data)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        mujoco.mj_step(model, data)
    return time.perf_counter() - t0


def bench_mujoco(repeats: int) -> dict[str, Any]:
    sc = load_scenario(SCENARIO, {"plant.kind": "mujoco"})
    simulate(sc)  # warm-up (numba compile, model load)
    n_phys = int(round(sc.duration_s / physics_step(sc.plant.mujoco)))
    rtf, wall, bare = [], [], []
    for _ in range(repeats):
        res = simulate(sc)
        wall.append(res.wall_s)
        rtf.append(res.t_end_s / res.wall_s)
        bare.append(_bare_step_seconds(sc, n_phys))
    w, b = _median(wall), _median(bare)
    # the same closed loop with the plain-numpy aerodynamics (docs/design.md §11: ~14x a bare step),
    # over 5 s: the compiled kernel's worth in one figure
    sc_np = load_scenario(SCENARIO, {"plant.kind": "mujoco", "duration_s": 5.0,
                                     "plant.mujoco.aero.backend": "numpy"})
    simulate(sc_np)
    np_wall = _median([simulate(sc_np).wall_s for _ in range(max(1, repeats // 2))])
    n_np = int(round(5.0 / physics_step(sc.plant.mujoco)))
    np_bare = _bare_step_seconds(sc_np, n_np)
    return {"numpy_aero_realtime_factor": 5.0 / np_wall,
            "numpy_aero_ratio_to_bare": np_wall / np_bare,
            "scenario": sc.name, "sim_s": sc.duration_s, "physics_steps": n_phys,
            "wall_s_median": w, "realtime_factor_median": _median(rtf),
            "bare_mj_step_s_median": b, "bare_us_per_step": b / n_phys * 1e6,
            "plant_us_per_physics_step": w / n_phys * 1e6, "ratio_to_bare": w / b,
            "target_realtime_factor": 15.0, "target_ratio_to_bare": 4.0}


def bench_record(repeats: int, plant: str) -> dict[str, Any]:
    from fwa_mj.record import write_recording

    sc = load_scenario(SCENARIO, {"plant.kind": plant})
    res = simulate(sc)
    m = compute_metrics(res)
    with tempfile.TemporaryDirectory() as tmp:
        write_recording(res, m, Path(tmp) / "warm.rrd")
        run_wall, rec_wall = [], []
        for i in range(repeats):
            res = simulate(sc)
            m = compute_metrics(res)
            t0 = time.perf_counter()
            write_recording(res, m, Path(tmp) / f"r{i}.rrd")
            rec_wall.append(time.perf_counter() - t0)
            run_wall.append(res.wall_s)
        size = (Path(tmp) / "r0.rrd").stat().st_size
    r, w = _median(rec_wall), _median(run_wall)
    return {"plant": plant, "run_wall_s_median": w, "record_wall_s_median": r,
            "record_fraction_of_run": r / w, "rrd_bytes": size, "target_fraction": 0.15}


def _sweep_in_fresh_process(samples: int, workers: int, plant: str) -> dict[str, Any]:
    """benchmark_throughput in a new interpreter, as `fwa-mj sweep` runs: every worker count
    pays the same cold start (imports, numba cache loads), the in-process 1-worker case too."""
    import subprocess

    code = ("import json, sys; from fwa_mj import sweep; print(json.dumps("
            f"sweep.benchmark_throughput({str(SCENARIO)!r}, samples={samples}, "
            f"workers={workers}, plant={plant!r})))")
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    wall = time.perf_counter() - t0  # interpreter start to exit, as a user waits for it
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    result["process_wall_s"] = wall
    result["samples_per_minute"] = 60.0 * samples / wall
    return result


def bench_sweep(samples: int, repeats: int) -> dict[str, Any]:
    """paper_spiral_disturbed flown `samples` times (derived seeds) as a sweep: every sample
    costs the same, so the throughput ratio is the parallel efficiency. Each measurement runs
    in a fresh interpreter and includes everything a user waits for (start-up included)."""
    out: dict[str, Any] = {}
    for plant in ("reduced", "mujoco"):
        n = samples if plant == "reduced" else max(4, samples // 2)
        _sweep_in_fresh_process(2, 1, plant)  # warm the on-disk numba cache once
        rates: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(repeats):  # alternate, so a slow spell of the machine hits both
            for w in (1, 2):
                rates[w].append(_sweep_in_fresh_process(n, w, plant)["samples_per_minute"])
        s1, s2 = _median(rates[1]), _median(rates[2])
        out[plant] = {"samples": n, "repeats": repeats, "samples_per_minute_1_worker": s1,
                      "samples_per_minute_2_workers": s2,
                      "parallel_efficiency": s2 / (2 * s1), "target_efficiency": 0.8}
    return out


def bench_scale(samples: tuple[int, int], repeats: int) -> dict[str, Any]:
    """Parallel efficiency at 2 workers, reduced and MuJoCo, each measurement a fresh process
    (as bench_sweep), with the start-up share shown: `parent_startup_s` is interpreter start,
    imports and loading the study (paid once, whatever the workers), `sweep_wall_s` the rest
    (worker start-up, flights, journal, CSV and summary)."""
    out: dict[str, Any] = {}
    for plant, n in zip(("reduced", "mujoco"), samples, strict=True):
        _sweep_in_fresh_process(2, 1, plant)  # warm the on-disk numba cache once
        runs: dict[int, list[dict[str, Any]]] = {1: [], 2: []}
        for _ in range(repeats):  # alternate, so a slow spell of the machine hits both
            for w in (1, 2):
                runs[w].append(_sweep_in_fresh_process(n, w, plant))
        med = {w: {k: _median([r[k] for r in rs]) for k in ("process_wall_s", "wall_s")}
               for w, rs in runs.items()}
        s1, s2 = med[1]["process_wall_s"], med[2]["process_wall_s"]
        out[plant] = {
            "samples": n, "repeats": repeats, "process_wall_s_1_worker": s1,
            "process_wall_s_2_workers": s2, "parallel_efficiency": s1 / (2 * s2),
            "parent_startup_s": _median([r["process_wall_s"] - r["wall_s"]
                                         for rs in runs.values() for r in rs]),
            "sweep_wall_s_1_worker": med[1]["wall_s"], "sweep_wall_s_2_workers": med[2]["wall_s"],
            "sweep_phase_efficiency": med[1]["wall_s"] / (2 * med[2]["wall_s"]),
            "sample_cpu_s_mean": _median([r["sample_cpu_s_mean"] for r in runs[1]]),
            "target_efficiency": 0.9}
    return out


THOUSAND_SWEEP = ROOT / "scenarios" / "sweeps" / "paper_spiral_robustness_mujoco.yaml"


def bench_thousand(n: int, workers: int = 2) -> dict[str, Any]:
    """The MuJoCo robustness sweep at 30 s per flight, `n` samples, `workers` processes, in a
    fresh interpreter timed from start to exit; extrapolated to 1,000 flights when n < 1000
    (the start-up counted once, the flights scaled)."""
    import subprocess

    code = ("import json, sys, tempfile, time; t0 = time.perf_counter(); "
            "from pathlib import Path; from fwa_mj.sweep import load_sweep, run_sweep; "
            f"st = load_sweep({str(THOUSAND_SWEEP)!r}, duration_s=30.0, samples={n}); "
            "d = tempfile.mkdtemp(); t1 = time.perf_counter(); "
            f"o = run_sweep(st, Path(d), workers={workers}); "
            "print(json.dumps({**o.timing, 'startup_s': t1 - t0, 'samples': len(o.rows), "
            "'completed': sum(r['status'] == 'completed' for r in o.rows)}))")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    r: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    fixed = r["startup_s"]
    per_flight = (wall - fixed) / n
    return {"sweep": THOUSAND_SWEEP.stem, "flight_s": 30.0, "workers": workers, "samples": n,
            "completed": r["completed"], "process_wall_s": wall, "startup_s": fixed,
            "wall_s_per_flight": per_flight, "extrapolated": n < 1000,
            "wall_s_1000": wall if n >= 1000 else fixed + 1000 * per_flight,
            "target_wall_s_1000": 600.0}


def bench_sensors(repeats: int) -> dict[str, Any]:
    imu_sc = ROOT / "scenarios" / "paper_spiral_imu_mocap.yaml"
    walls: dict[str, float] = {}
    for kind in ("truth", "complementary", "kf"):
        ov: dict[str, Any] = {"duration_s": 10.0, "estimator.kind": kind}
        sc = load_scenario(imu_sc, ov)
        simulate(sc)  # warm-up
        walls[kind] = _median([simulate(sc).wall_s for _ in range(repeats)])
    n = 1000  # periods in 10 s
    hover = ROOT / "scenarios" / "mujoco_hover.yaml"
    mj: dict[str, float] = {}
    for label, ov in (("no_imu", {}), ("imu", {"sensors.imu.enabled": True})):
        sc = load_scenario(hover, {"duration_s": 5.0, **ov})
        simulate(sc)
        mj[label] = _median([simulate(sc).wall_s for _ in range(repeats)])
    n_phys = int(round(5.0 / 0.0005))
    return {"kf_us_per_period": (walls["kf"] - walls["truth"]) / n * 1e6,
            "complementary_us_per_period": (walls["complementary"] - walls["truth"]) / n * 1e6,
            "imu_us_per_physics_step": (mj["imu"] - mj["no_imu"]) / n_phys * 1e6,
            "walls_s": {**walls, **{f"mujoco_{k}": v for k, v in mj.items()}}}


# ------------------------------------------------------------------ speed (issue #12)

_FIRST_PERIOD_CHILD = """
import os, sys
import fwa_mj.sim as _sim
from fwa_mj.cli.common import process_age_s
_orig = _sim.simulate
def _simulate(sc, progress=None, stop=None, **kw):
    polls = []
    def _stop():
        polls.append(1)
        if len(polls) == 2:  # polled before period 1: period 0 has been flown
            print("FIRST_PERIOD_S", process_age_s(), flush=True)
            os._exit(0)
        return False
    return _orig(sc, progress, _stop, **kw)
_sim.simulate = _simulate
from fwa_mj._entry import main
sys.argv = ["fwa-mj"] + sys.argv[1:]
sys.exit(main())
"""


def _fwa_mj_run(argv: list[str], env: dict[str, str] | None = None) -> dict[str, Any]:
    """`fwa-mj run ARGV` in a fresh process into a temporary --out folder: its metrics.json's
    realtime_factor and the process's wall time, interpreter start to exit."""
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-c", "from fwa_mj._entry import main; import sys; "
               "sys.argv = ['fwa-mj'] + sys.argv[1:]; sys.exit(main())", "run", *argv,
               "--out", tmp, "--quiet"]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, env=env, capture_output=True)
        wall = time.perf_counter() - t0
        metrics = json.loads(next(Path(tmp).glob("*.metrics.json")).read_text())
    return {"realtime_factor": metrics["realtime_factor"], "process_wall_s": wall,
            "wall_s": metrics["wall_s"]}


def _first_period_s(env: dict[str, str] | None = None) -> float:
    """Seconds from process start to the end of the first control period of `fwa-mj run
    paper_spiral_disturbed --plant mujoco` (imports, scenario, model build, controller,
    numba cache load or compilation, period 0)."""
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", _FIRST_PERIOD_CHILD, "run",
                              str(SCENARIO), "--plant", "mujoco", "--out", tmp, "--quiet"],
                             check=True, cwd=ROOT, env=env, capture_output=True, text=True)
    line = [x for x in out.stdout.splitlines() if x.startswith("FIRST_PERIOD_S")][-1]
    return float(line.split()[1])


def bench_speed(repeats: int, cold: bool) -> dict[str, Any]:
    """The figures of issue #12 as a user meets them (docs/performance.md), medians."""
    from fwa_mj.plants.mujoco.stepping import loop

    out: dict[str, Any] = {}
    _fwa_mj_run([str(SCENARIO), "--plant", "mujoco", "--no-record"])  # warm caches
    mj = [_fwa_mj_run([str(SCENARIO), "--plant", "mujoco"]) for _ in range(repeats)]
    out["mujoco_run_realtime_factor"] = _median([r["realtime_factor"] for r in mj])
    out["mujoco_run_end_to_end_s"] = _median([r["process_wall_s"] for r in mj])
    for solver in ("osqp", "daqp"):
        try:
            red = [_fwa_mj_run([str(SCENARIO), "--plant", "reduced", "--no-record", "--set",
                                f"controller.mpc.solver={solver}"]) for _ in range(repeats)]
        except Exception as exc:  # noqa: BLE001 - daqp not installed: say so, bench the rest
            out[f"reduced_{solver}_skipped"] = str(exc)
            continue
        out[f"reduced_{solver}_run_realtime_factor"] = _median([r["realtime_factor"]
                                                                for r in red])
    # the plant against bare mj_step, and the two period paths, in this process
    sc = load_scenario(SCENARIO, {"plant.kind": "mujoco", "duration_s": 5.0})
    from fwa_mj.sim import initial_state, make_plant

    per_step: dict[str, list[float]] = {"compiled": [], "per_step": [], "bare": []}
    F, M = np.array([0.0, 0.0, 5.9]), np.zeros(3)
    plants: dict[str, Any] = {"compiled": make_plant(sc), "per_step": make_plant(sc)}
    plants["per_step"]._loop = None
    n_per = 100
    for _ in range(repeats):  # alternate, so a slow spell of the machine hits all three
        for key, p in plants.items():
            p.reset(initial_state(sc))
            p.step(0.0, F, M)
            t0 = time.perf_counter()
            for k in range(1, n_per + 1):
                p.step(0.01 * k, F, M)
            per_step[key].append((time.perf_counter() - t0) / (n_per * p.substeps))
        n_bare = n_per * plants["compiled"].substeps
        per_step["bare"].append(_bare_step_seconds(sc, n_bare) / n_bare)
    c, ps, b = (_median(per_step[k]) * 1e6 for k in ("compiled", "per_step", "bare"))
    out.update({"plant_us_per_step_compiled": c, "plant_us_per_step_per_step_path": ps,
                "bare_us_per_step": b, "plant_ratio_to_bare": c / b,
                "per_step_path_over_compiled": ps / c, "compiled_loop": loop.AVAILABLE})
    warm = [_first_period_s() for _ in range(repeats)]
    out["warm_first_period_s"] = _median(warm)
    if cold:  # a fresh, empty kernel cache: every kernel compiles (tens of seconds)
        with tempfile.TemporaryDirectory() as cache:
            out["cold_first_period_s"] = _first_period_s({**os.environ,
                                                          "FWA_MJ_CACHE_DIR": cache})
    out["targets"] = {"mujoco_run_realtime_factor": 40.0, "plant_ratio_to_bare": 2.0,
                      "reduced_osqp_run_realtime_factor": 100.0,
                      "reduced_daqp_run_realtime_factor": 200.0,
                      "mujoco_run_end_to_end_s": 1.5, "warm_first_period_s": 1.0}
    return out


def _print_speed(r: dict[str, Any]) -> None:
    def line(label: str, key: str, fmt: str, more: bool) -> None:
        if key not in r:
            why = r.get(key.replace("_run_realtime_factor", "_skipped"), "")
            print(f"speed    {label}: skipped ({why})")
            return
        v, t = r[key], r["targets"][key]
        ok = v >= t if more else v <= t
        print(f"speed    {label}: {v:{fmt}} (target {'>=' if more else '<='} {t:g}: "
              f"{'met' if ok else 'MISSED by ' + format(abs(v - t) / t * 100, '.0f') + ' %'})")

    line("MuJoCo paper_spiral_disturbed, fwa-mj run's real-time factor (x)",
         "mujoco_run_realtime_factor", ".1f", True)
    line("reduced, OSQP, fwa-mj run's real-time factor (x)",
         "reduced_osqp_run_realtime_factor", ".1f", True)
    line("reduced, daqp, fwa-mj run's real-time factor (x)",
         "reduced_daqp_run_realtime_factor", ".1f", True)
    line("MuJoCo plant per physics step / bare mj_step", "plant_ratio_to_bare", ".2f", False)
    print(f"speed      ({r['plant_us_per_step_compiled']:.2f} us compiled loop, "
          f"{r['plant_us_per_step_per_step_path']:.2f} us per-step path, "
          f"{r['bare_us_per_step']:.2f} us bare; per-step path / compiled = "
          f"{r['per_step_path_over_compiled']:.2f}, same process)")
    line("30 s MuJoCo flight end to end with its recording (s)", "mujoco_run_end_to_end_s",
         ".2f", False)
    line("warm start-up to the end of the first control period (s)", "warm_first_period_s",
         ".2f", False)
    if "cold_first_period_s" in r:
        print(f"speed    cold start-up (empty kernel cache) to the end of the first control "
              f"period: {r['cold_first_period_s']:.1f} s (no target)")
# ------------------------------------------------------ startup (issue #12, items 5 and 6)

_IN_PROCESS_PATCH = """
import os, time
if os.environ.get("BENCH_IN_PROCESS_RECORDING") == "1":
    import fwa_mj.recording_helper as _forked
    _forked.start = lambda: None  # the recording written in this process, as before
"""
#: the speed section's child, with the process's CPU time printed beside its age
_FIRST_PRINT = 'print("FIRST_PERIOD_S", process_age_s(), flush=True)'
assert _FIRST_PRINT in _FIRST_PERIOD_CHILD
_STARTUP_CHILD = _IN_PROCESS_PATCH + _FIRST_PERIOD_CHILD.replace(
    _FIRST_PRINT, 'print("FIRST_PERIOD_S", process_age_s(), time.process_time(), flush=True)')

_RUN_CHILD = ("import os, sys\n"
              "if os.environ.get('BENCH_IN_PROCESS_RECORDING') == '1':\n"
              "    import fwa_mj.recording_helper as f; f.start = lambda: None\n"
              "from fwa_mj._entry import main\n"
              "sys.argv = ['fwa-mj'] + sys.argv[1:]; sys.exit(main())\n")


def _startup_first_period(in_process: bool) -> tuple[float, float]:
    """(wall s, CPU s of the process) to the end of period 0 of the MuJoCo headline run."""
    import subprocess

    env = {**os.environ, "BENCH_IN_PROCESS_RECORDING": "1" if in_process else "0"}
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-c", _STARTUP_CHILD, "run", str(SCENARIO),
                              "--plant", "mujoco", "--out", tmp, "--quiet"],
                             check=True, cwd=ROOT, env=env, capture_output=True, text=True)
    line = [x for x in out.stdout.splitlines() if x.startswith("FIRST_PERIOD_S")][-1]
    _, wall, cpu = line.split()
    return float(wall), float(cpu)


def _startup_run(args: list[str], in_process: bool) -> float:
    """Wall seconds of `fwa-mj run ARGS` into a temporary --out, process start to exit."""
    import subprocess

    env = {**os.environ, "BENCH_IN_PROCESS_RECORDING": "1" if in_process else "0"}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", _RUN_CHILD, "run", *args, "--out", tmp,
                        "--quiet"], check=True, cwd=ROOT, env=env, capture_output=True)
        return time.perf_counter() - t0


def _sweep_with(samples: int, workers: int, plant: str, start_method: str) -> float:
    """Process wall seconds of a sweep as the scale section flies it, workers started by
    `start_method` (fwa_mj.sweep.execute.START_METHOD)."""
    import subprocess

    code = ("import json; import fwa_mj.sweep.execute as ex; "
            f"ex.START_METHOD = {start_method!r}; "
            f"ex.benchmark_throughput({str(SCENARIO)!r}, samples={samples}, "
            f"workers={workers}, plant={plant!r})")
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                   cwd=ROOT)
    return time.perf_counter() - t0


def bench_startup(repeats: int, samples: tuple[int, int]) -> dict[str, Any]:
    """The startup section (module docstring), medians of `repeats` alternated runs."""
    out: dict[str, Any] = {}
    _startup_run([str(SCENARIO), "--plant", "mujoco", "--set", "duration_s=3"], False)
    fp: dict[str, list[tuple[float, float]]] = {"helper": [], "in_process": []}
    e2e: dict[str, list[float]] = {"helper": [], "in_process": [], "no_record": []}
    run30 = [str(SCENARIO), "--plant", "mujoco"]
    for _ in range(repeats):  # alternate, so a slow spell of the machine hits both
        for way in ("helper", "in_process"):
            fp[way].append(_startup_first_period(way == "in_process"))
        for way in e2e:
            argv = run30 + (["--no-record"] if way == "no_record" else [])
            e2e[way].append(_startup_run(argv, way == "in_process"))
    for way, xs in fp.items():
        out[f"first_period_wall_s_{way}"] = _median([w for w, _ in xs])
        out[f"first_period_cpu_s_{way}"] = _median([c for _, c in xs])
    for way, ws in e2e.items():
        out[f"mujoco_30s_end_to_end_s_{way}"] = _median(ws)
    for plant, n in zip(("reduced", "mujoco"), samples, strict=True):
        _sweep_with(2, 1, plant, "fork")  # warm the on-disk numba cache once
        walls: dict[str, list[float]] = {"one": [], "fork": [], "spawn": []}
        for _ in range(repeats):
            walls["one"].append(_sweep_with(n, 1, plant, "fork"))
            for method in ("fork", "spawn"):
                walls[method].append(_sweep_with(n, 2, plant, method))
        one = _median(walls["one"])
        out[f"sweep_{plant}"] = {
            "samples": n, "wall_s_1_worker": one,
            "wall_s_2_workers_fork": _median(walls["fork"]),
            "wall_s_2_workers_spawn": _median(walls["spawn"]),
            "efficiency_fork": one / (2 * _median(walls["fork"])),
            "efficiency_spawn": one / (2 * _median(walls["spawn"]))}
    return out


def _print_startup(r: dict[str, Any]) -> None:
    for way, label in (("helper", "recording helper forked"),
                       ("in_process", "recording stack imported in process")):
        print(f"startup  first control period, MuJoCo, {label}: "
              f"{r[f'first_period_wall_s_{way}']:.2f} s wall, "
              f"{r[f'first_period_cpu_s_{way}']:.2f} s CPU of the process (target <= 1 s)")
    print(f"startup  30 s MuJoCo run end to end: {r['mujoco_30s_end_to_end_s_helper']:.2f} s "
          f"with the helper, {r['mujoco_30s_end_to_end_s_in_process']:.2f} s recording in "
          f"process, {r['mujoco_30s_end_to_end_s_no_record']:.2f} s without a recording "
          f"(target <= 1.5 s)")
    for plant in ("reduced", "mujoco"):
        s_ = r[f"sweep_{plant}"]
        print(f"startup  sweep {plant}, {s_['samples']} flights: 1 worker "
              f"{s_['wall_s_1_worker']:.1f} s; 2 workers forked {s_['wall_s_2_workers_fork']:.1f}"
              f" s (efficiency {s_['efficiency_fork']:.2f}), spawned "
              f"{s_['wall_s_2_workers_spawn']:.1f} s ({s_['efficiency_spawn']:.2f}); target "
              f">= 0.9")


def bench_flapping(repeats: int, duration_s: float,
                   overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The flapping section (module docstring): flapping_cruise in both actuation modes (the
    two alternate, so a load that comes and goes falls on both), the allocator's per-period
    solve times, the map build cold and cached, and where the flapping mode's extra time per
    period goes: the allocator's solve, and the attitude MPC's QP, which works harder on the
    flapping plant (its mean solve time in each mode). overrides: dotted keys set on the
    scenario of both modes (``--set plant.mujoco.integrator=implicitfast``)."""
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    cruise = ROOT / "scenarios" / "flapping_cruise.yaml"
    with tempfile.TemporaryDirectory() as cache:
        ov: dict[str, Any] = {**(overrides or {}), "duration_s": duration_s,
                              "plant.mujoco.allocation.cache_dir": cache}
        sc = load_scenario(cruise, ov)
        t0 = time.perf_counter()
        load_or_build(sc)  # an empty cache: built in the wind tunnel, then written
        cold_s = time.perf_counter() - t0
        cached = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            load_or_build(sc)
            cached.append(time.perf_counter() - t0)
        walls: dict[str, list[float]] = {"flapping": [], "wrench": []}
        qp_us: dict[str, list[float]] = {"flapping": [], "wrench": []}
        solve_us: list[float] = []
        status = {}
        scs = {mode: load_scenario(cruise, {**ov, "plant.mujoco.actuation": mode})
               for mode in walls}
        for msc in scs.values():
            simulate(msc)  # warm-up
        for _ in range(repeats):
            for mode, msc in scs.items():
                res = simulate(msc)
                walls[mode].append(res.wall_s)
                status[mode] = res.status.value
                qp = np.asarray(res.telemetry.get("mpc_solve_s", np.zeros(0)), float)
                qp_us[mode].append(float(np.mean(qp[np.isfinite(qp)])) * 1e6 if qp.size
                                   else float("nan"))
                al = res.extra.get("allocation")
                if al is not None:
                    s_ = al["solve_s"][:, 0]
                    solve_us += list(s_[np.isfinite(s_)] * 1e6)
        n_periods = res.n
    wall = {mode: _median(w) for mode, w in walls.items()}
    sim_s = sc.duration_s
    return {"scenario": "flapping_cruise", "overrides": dict(overrides or {}), "sim_s": sim_s,
            "status": status, "realtime_factor_median": sim_s / wall["flapping"],
            "wall_s_median": wall, "ratio_flapping_to_wrench": wall["flapping"] / wall["wrench"],
            "extra_us_per_period": (wall["flapping"] - wall["wrench"]) / n_periods * 1e6,
            "allocation_mean_us": float(np.mean(solve_us)),
            "allocation_median_us": float(np.median(solve_us)),
            "allocation_p99_us": float(np.percentile(solve_us, 99)),
            "mpc_qp_mean_us": {mode: _median(v) for mode, v in qp_us.items()},
            "map_build_cold_s": cold_s, "map_load_cached_s_median": _median(cached),
            "target_realtime_factor": 25.0, "target_ratio": 1.3}


class _Keep:
    """An estimator that passes every reading through and keeps it (to replay them)."""

    def __init__(self, inner: Any):
        self.inner, self.readings = inner, []  # type: ignore[var-annotated]

    def reset(self, reading: Any) -> None:
        self.readings.append(reading)
        self.inner.reset(reading)

    def update(self, t: float, reading: Any) -> Any:
        self.readings.append(reading)
        return self.inner.update(t, reading)

    def history(self, n: int) -> dict[str, Any]:
        out: dict[str, Any] = self.inner.history(n)
        return out


def bench_estimator_update(repeats: int) -> dict[str, Any]:
    """The estimators' own cost: update() alone, timed over the readings (10 IMU samples and
    one motion-capture fix per period) of a 10 s paper_spiral_imu_mocap run, replayed."""
    from fwa_mj.estimators.complementary import ComplementaryEstimator
    from fwa_mj.estimators.kf import KalmanEstimator

    out: dict[str, Any] = {}
    for kind, cls in (("kf", KalmanEstimator), ("complementary", ComplementaryEstimator)):
        sc = load_scenario(ROOT / "scenarios" / "paper_spiral_imu_mocap.yaml",
                           {"duration_s": 10.0, "estimator.kind": kind})
        keep = _Keep(cls(sc))
        simulate(sc, estimator=keep)
        first, rest = keep.readings[0], keep.readings[1:]
        per = []
        for _ in range(repeats + 1):  # the first is a warm-up
            est = cls(sc)
            est.reset(first)
            t0 = time.perf_counter()
            for r in rest:
                est.update(r.t, r)
            per.append((time.perf_counter() - t0) / len(rest))
        out[f"{kind}_update_us_per_period"] = _median(per[1:]) * 1e6
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", choices=("reduced", "mujoco", "record", "sensors", "sweep",
                                       "flapping", "scale", "speed", "startup"),
                    action="append")
    ap.add_argument("--flapping-duration", type=float, default=10.0,
                    help="seconds of flapping_cruise per run in the flapping section")
    ap.add_argument("--set", action="append", type=set_value, metavar="KEY=VALUE",
                    help="flapping section: a dotted scenario key set in both modes, as "
                    "fwa-mj run --set (e.g. plant.mujoco.integrator=implicitfast)")
    ap.add_argument("--cold", action="store_true",
                    help="speed: also time a cold start (empty kernel cache; tens of seconds)")
    ap.add_argument("--sweep-samples", type=int, default=40,
                    help="samples per sweep on the reduced plant (half on MuJoCo); start-up "
                    "costs about 1 s per sweep, so small counts understate the efficiency")
    ap.add_argument("--scale-samples", type=int, nargs=2, default=(120, 40),
                    metavar=("REDUCED", "MUJOCO"), help="samples per sweep of the scale "
                    "section (30 s flights; default %(default)s)")
    ap.add_argument("--thousand", type=int, nargs="?", const=1000, metavar="N",
                    help="scale section: also time the 1,000-flight MuJoCo robustness sweep "
                    "with 2 workers (long: about 10 minutes idle; with N, fly N and "
                    "extrapolate)")
    ap.add_argument("--startup-samples", type=int, nargs=2, default=(40, 12),
                    metavar=("REDUCED", "MUJOCO"), help="flights per sweep of the startup "
                    "section (30 s each; default %(default)s)")
    ap.add_argument("--json", help="also write the figures to this file")
    args = ap.parse_args()
    sections = args.only or ["reduced", "mujoco", "record", "sensors", "sweep", "flapping", "scale",
                             "speed", "startup"]
    results: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0],
                                           "numpy": np.__version__}}
    if "reduced" in sections:
        for solver in ("osqp", "daqp"):
            key = "reduced" if solver == "osqp" else "reduced_daqp"
            try:
                results[key] = r = bench_reduced(args.repeats, solver)
            except Exception as exc:  # daqp not installed: say so, bench the rest
                print(f"reduced  ({solver}): skipped: {exc}")
                continue
            print(f"reduced  {r['scenario']} ({solver}): {r['realtime_factor_median']:.1f}x real "
                  f"time ({r['wall_s_median']:.3f} s for {r['sim_s']:g} s; target >= 40x); MPC "
                  f"solve median {r['mpc_median_solve_us']:.1f} us, p99 "
                  f"{r['mpc_p99_solve_us']:.0f} us")
    if "mujoco" in sections:
        results["mujoco"] = r = bench_mujoco(args.repeats)
        print(f"mujoco   {r['scenario']}: {r['realtime_factor_median']:.1f}x real time "
              f"({r['wall_s_median']:.3f} s; target >= 15x); bare mj_step "
              f"{r['bare_us_per_step']:.2f} us/step, closed loop (controller included) "
              f"{r['plant_us_per_physics_step']:.2f} us/step: {r['ratio_to_bare']:.2f}x bare "
              f"(the old target <= 4x assumed 20 physics steps a control period; the plant "
              f"alone against bare: the speed section); with numpy aerodynamics instead of numba "
              f"{r['numpy_aero_realtime_factor']:.1f}x real time, "
              f"{r['numpy_aero_ratio_to_bare']:.1f}x bare")
    if "record" in sections:
        for plant in ("reduced", "mujoco"):
            results[f"record_{plant}"] = r = bench_record(args.repeats, plant)
            print(f"record   {plant}: recording {r['record_wall_s_median']:.3f} s vs run "
                  f"{r['run_wall_s_median']:.3f} s = {100 * r['record_fraction_of_run']:.1f} % "
                  f"(target <= 15 % on mujoco); {r['rrd_bytes'] / 1e6:.1f} MB")
    if "sensors" in sections:
        results["sensors"] = r = bench_sensors(args.repeats)
        r.update(bench_estimator_update(args.repeats))
        print(f"sensors  estimator cost per control period over truth: kf "
              f"{r['kf_us_per_period']:.0f} us, complementary "
              f"{r['complementary_us_per_period']:.0f} us; IMU inside the MuJoCo physics loop "
              f"{r['imu_us_per_physics_step']:.2f} us per physics step (incl. the error model)")
        print(f"sensors  estimator update() alone per control period (10 IMU samples, one "
              f"fix): kf {r['kf_update_us_per_period']:.0f} us, complementary "
              f"{r['complementary_update_us_per_period']:.0f} us")
    if "sweep" in sections:
        results["sweep"] = sw = bench_sweep(args.sweep_samples, min(args.repeats, 3))
        for plant, r in sw.items():
            print(f"sweep    {plant}: {r['samples_per_minute_1_worker']:.1f} samples/min with 1 "
                  f"worker, {r['samples_per_minute_2_workers']:.1f} with 2: efficiency "
                  f"{r['parallel_efficiency']:.2f} (target >= 0.8)")
    if "flapping" in sections:
        try:
            flap_ov = {key: _flapping_set_value(key, text) for key, text in args.set or ()}
            results["flapping"] = r = bench_flapping(args.repeats, args.flapping_duration,
                                                     flap_ov)
        except ConfigError as exc:  # a bad --set: the schema's message, exit 2
            print(f"error: {exc}", file=sys.stderr)
            return 2
        ratio = r["ratio_flapping_to_wrench"]
        sets = "".join(f", {k}={v}" for k, v in flap_ov.items())
        rtf, rtf_target = r["realtime_factor_median"], r["target_realtime_factor"]
        print(f"flapping {r['scenario']} ({r['sim_s']:g} s{sets}, {r['status']['flapping']}): "
              f"{rtf:.2f}x real time in process (issue #12's target >= {rtf_target:g}x: "
              f"{'met' if rtf >= rtf_target else 'NOT met'}); flapping / wrench wall time "
              f"{ratio:.2f}x (target <= {r['target_ratio']:g}x: "
              f"{'met' if ratio <= r['target_ratio'] else 'NOT met'}); allocation per period "
              f"median {r['allocation_median_us']:.0f} us, p99 {r['allocation_p99_us']:.0f} us; "
              f"wrench map built cold in {r['map_build_cold_s']:.1f} s, read from the cache in "
              f"{1e3 * r['map_load_cached_s_median']:.1f} ms")
        qp = r["mpc_qp_mean_us"]
        print(f"flapping extra wall time per period {r['extra_us_per_period']:.0f} us: the "
              f"allocator's solve {r['allocation_mean_us']:.0f} us (mean); the attitude MPC's QP "
              f"{qp['flapping']:.0f} us against {qp['wrench']:.0f} us in wrench mode (mean)")
    if "scale" in sections or args.thousand:
        if "scale" in sections:
            results["scale"] = sc = bench_scale(tuple(args.scale_samples),
                                                min(args.repeats, 3))
            for plant, r in sc.items():
                print(f"scale    {plant}: {r['samples']} samples, 1 worker "
                      f"{r['process_wall_s_1_worker']:.1f} s, 2 workers "
                      f"{r['process_wall_s_2_workers']:.1f} s: efficiency "
                      f"{r['parallel_efficiency']:.2f} (target >= 0.9); start-up "
                      f"{r['parent_startup_s']:.1f} s of it, sweep phase alone "
                      f"{r['sweep_phase_efficiency']:.2f}")
        if args.thousand:
            results["thousand"] = r = bench_thousand(args.thousand)
            how = (f"extrapolated from {r['samples']} flights" if r["extrapolated"]
                   else "measured")
            print(f"thousand {r['sweep']} (30 s flights, 2 workers): 1,000 flights in "
                  f"{r['wall_s_1000'] / 60:.1f} min ({how}; {r['wall_s_per_flight']:.2f} s per "
                  f"flight after {r['startup_s']:.1f} s of start-up; target < 10 min)")
    if "speed" in sections:
        results["speed"] = r = bench_speed(args.repeats, args.cold)
        _print_speed(r)
    if "startup" in sections:
        results["startup"] = r = bench_startup(args.repeats, tuple(args.startup_samples))
        _print_startup(r)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
