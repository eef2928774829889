#!/usr/bin/env python3
"""The MuJoCo plant's step kernels against another commit's, in one process (docs/performance.md,
"Step kernels (session 8)").

    python tools/step_kernels.py                          # wrench mode, against HEAD~1
    python tools/step_kernels.py --mode flapping --against 4da1f8e --rounds 5

The other commit's package is exported (``git archive``) into a temporary folder under another
name (``fwa_mj_ref``; its first run compiles its kernels into the kernel cache), so both
versions' kernels load side by side. Each builds the headline scenario's plant
(``paper_spiral_disturbed``, or ``flapping_cruise`` with ``--mode flapping``), steps it five
control periods, and then each piece is timed inside a compiled loop of 20,000 calls, best of
5 batches; the rounds alternate the two versions (a slow spell of the shared machine hits
both), and the table gives the median over the rounds. Pieces: the stage kernel of RK4's
stages 2-4 (the three stages in turn), the step kernel (checks, actuation, aerodynamics,
disturbance, servo work), the aerodynamics alone (``wrench_compiled``), ``_unpack`` (all 18
views of the packed buffers), a bare ``mj_step``, ``mj_step`` with the compiled stage callback
installed, and ``plant.step`` per physics step (50 periods). The kernels are called with the
plant's numpy buffers; in a flight the stage kernel gets the callback's carrays.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
REF = "fwa_mj_ref"


def export(commit: str, folder: Path) -> None:
    """`commit`'s package, models and scenarios into `folder`, the package renamed REF."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit, "fwa_mj", "models",
                              "scenarios", "pyproject.toml"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    (folder / "fwa_mj").rename(folder / REF)
    for path in (folder / REF).rglob("*.py"):
        path.write_text(path.read_text().replace("fwa_mj", REF))


def _module(pkg: str, *names: str) -> Any:
    """The first of the modules `names` (relative to `pkg`) that `pkg` has: the MuJoCo plant's
    modules moved into sub-packages (#24 item 3), and the other commit may predate the move."""
    for name in names[:-1]:
        try:
            return importlib.import_module(pkg + name)
        except ModuleNotFoundError:
            pass
    return importlib.import_module(pkg + names[-1])


def pieces(pkg: str, mode: str, n_calls: int) -> dict[str, Any]:
    """{piece: () -> us per call} for the package `pkg`."""
    import mujoco
    from numba import njit

    scm = importlib.import_module(pkg + ".scenario")
    sim = importlib.import_module(pkg + ".sim")
    loop = _module(pkg, ".plants.mujoco.stepping.loop", ".plants.mujoco.loop")
    act = _module(pkg, f".plants.mujoco.actuation.{mode}", ".plants.mujoco.actuation")
    plant_mod = importlib.import_module(pkg + ".plants.mujoco.plant")
    aero = importlib.import_module(pkg + ".plants.mujoco.aero")
    scen = "paper_spiral_disturbed" if mode == "wrench" else "flapping_cruise"
    sc = scm.load_scenario(scen, {"plant.kind": "mujoco", "duration_s": 5.0})
    p = sim.make_plant(sc)
    p.reset(sim.initial_state(sc))
    m, d = p.model, p.data
    F, M = np.array([0.0, 0.0, 5.9]), np.zeros(3)
    for k in range(5):
        p.step(0.01 * k, F, M)
    dist_tab, wind_tab = p._tables(np.zeros(p.substeps), False, None)
    fb, ib = p._fb, p._ib
    stage = act._stage_wrench_nb if mode == "wrench" else act._stage_flapping_nb
    sub = act._substep_wrench_nb if mode == "wrench" else act._substep_flapping_nb
    wrench_c, mj_step = aero.wrench_compiled, loop._mj_step
    unpack = njit(plant_mod._unpack)

    @njit
    def t_stage(n, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel, a, b, c, e, f, x):
        for j in range(n):
            stage(1 + j % 3, 0.05, 0, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel, a, b, c, e,
                  f, x)

    @njit
    def t_sub(n, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel, warn, a, b, c, e, f, x):
        for _ in range(n):
            sub(0, 0.05, fb, ib, dist_tab, wind_tab, ctrl, qpos, qvel, warn, a, b, c, e, f, x)

    @njit
    def t_aero(n, fb, ib, a, b, c, e, f, x):
        r = unpack(fb, ib)
        parts, wind, elem, efl, eint = r[9], r[10], r[11], r[12], r[17]
        for _ in range(n):
            wrench_c(a, b, c, e, f, wind, eint, efl, 1.2, a[0], x, parts, elem)

    @njit
    def t_unpack(n, fb, ib):
        s = 0.0
        for _ in range(n):
            s += unpack(fb, ib)[0][0]
        return s

    @njit
    def t_step(n, m, d):
        for _ in range(n):
            mj_step(m, d)

    @njit
    def t_step_cb(n, m, d, ctx_i, ctx_f):
        for _ in range(n):
            ctx_i[1], ctx_i[2] = 0, 0  # stages.CI_STAGE, CI_K: step 0 of the tables
            ctx_f[0] = 0.05
            mj_step(m, d)

    args = (fb, ib, dist_tab, wind_tab, d.ctrl, d.qpos, d.qvel)
    mj = (d.site_xpos, d.site_xmat, d.xipos, d.cvel, d.subtree_com, d.xfrc_applied)
    saved = (d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.xfrc_applied.copy(), d.time,
             fb.copy(), ib.copy())

    def restore() -> None:
        d.qpos[:], d.qvel[:], d.ctrl[:], d.xfrc_applied[:] = saved[:4]
        d.time = saved[4]
        fb[:], ib[:] = saved[5], saved[6]
        mujoco.mj_forward(m, d)

    def timeit(fn: Any, *a: Any) -> float:
        fn(10, *a)
        best = 1e9
        for _ in range(5):
            restore()
            t0 = time.perf_counter()
            fn(n_calls, *a)
            best = min(best, time.perf_counter() - t0)
        restore()
        return best / n_calls * 1e6

    def with_callback() -> float:
        ctx_i, ctx_f = p._loop_ctx
        with p._stages.steps(dist_tab, wind_tab):
            return timeit(t_step_cb, m._address, d._address, ctx_i, ctx_f)

    def plant_step() -> float:
        best = 1e9
        for _ in range(5):
            p.reset(sim.initial_state(sc))
            p.step(0.0, F, M)
            t0 = time.perf_counter()
            for k in range(1, 51):
                p.step(0.01 * k, F, M)
            best = min(best, (time.perf_counter() - t0) / (50 * p.substeps))
        restore()
        return best * 1e6

    return {
        "stage kernel (RK4 stages 2-4)": lambda: timeit(t_stage, *args, *mj),
        "step kernel": lambda: timeit(t_sub, *args, d.warning.number, *mj),
        "aerodynamics alone": lambda: timeit(t_aero, fb, ib, *mj),
        "_unpack (18 views)": lambda: timeit(t_unpack, fb, ib),
        "bare mj_step": lambda: timeit(t_step, m._address, d._address),
        "mj_step with the stage callback": with_callback,
        "plant.step per physics step": plant_step,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=("wrench", "flapping"), default="wrench")
    ap.add_argument("--against", default="HEAD~1", help="the commit to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="fwa_mj_ref_"))
    try:
        export(args.against, folder)
        sys.path.insert(0, str(folder))
        sys.path.insert(0, str(ROOT))
        pkgs = (REF, "fwa_mj")
        S = {pkg: pieces(pkg, args.mode, args.calls) for pkg in pkgs}
        res: dict[str, dict[str, list[float]]] = {pkg: {k: [] for k in S[pkg]} for pkg in pkgs}
        for r in range(args.rounds):
            for name in S[REF]:
                for pkg in pkgs if r % 2 == 0 else pkgs[::-1]:
                    res[pkg][name].append(S[pkg][name]())
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    med = {pkg: {k: statistics.median(v) for k, v in res[pkg].items()} for pkg in pkgs}
    print(f"{args.mode} mode, us per call, median over {args.rounds} alternated rounds of "
          f"best-of-5 batches of {args.calls}; {args.against} against the working tree")
    print(f"{'piece':34s}{args.against:>12s}{'now':>10s}{'ratio':>8s}")
    for name in S[REF]:
        a, b = med[REF][name], med["fwa_mj"][name]
        print(f"{name:34s}{a:12.3f}{b:10.3f}{b / a:8.3f}")
    for pkg, label in ((REF, args.against), ("fwa_mj", "now")):
        v = med[pkg]
        cb = v["mj_step with the stage callback"] - v["bare mj_step"]
        print(f"{label}: the callback's three stages {cb:.2f} us a step; plant.step / bare "
              f"mj_step {v['plant.step per physics step'] / v['bare mj_step']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
