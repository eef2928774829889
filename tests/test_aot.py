"""The ahead-of-time kernels (fwa_mj/_aot.py): the same trajectories bit for bit as numba's
cached kernels, used only for arguments of their declared types, and a failed build falls
back to numba (docs/performance.md, "Ahead of time")."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fwa_mj import _aot, _jit, load_scenario, simulate
from fwa_mj.control.ladrc_mpc import _kernels
from fwa_mj.plants.mujoco import plant as mujoco_plant
from fwa_mj.plants.mujoco.stepping import stages
from fwa_mj.plants.reduced import plant as reduced_plant
from fwa_mj.sim import ClosedLoop, make_controller

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "scenarios" / "paper_spiral_disturbed.yaml"

needs_aot = pytest.mark.skipif(_aot.module() is None,
                               reason="no ahead-of-time module (no numba, FWA_MJ_NO_AOT, or "
                                      "no C compiler: see its build-failed.txt)")

_FIELDS = ("p_W", "v_W", "q_WB", "omega_B", "F_cmd", "M_cmd", "F_applied", "M_applied", "U_W",
           "euler_ref", "disturbance_true")


def _flight(overrides: dict[str, Any], aot: bool) -> tuple[Any, Any, Any]:
    sc = load_scenario(SCENARIO, {"plant.kind": "reduced", "duration_s": 4.0,
                                  "evaluation_start_s": 0.0, **overrides})
    ctrl = make_controller(sc)
    loop = ClosedLoop(sc)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_aot, "_chosen", {})  # kernels chosen once a process: afresh here
        if not aot:  # numba's cached kernels, as without the module
            mp.setattr(_aot, "kernel", lambda name, fallback: fallback)
        res = simulate(sc, plant=loop.plant, controller=ctrl)
    return res, ctrl, loop.plant


@needs_aot
@pytest.mark.parametrize("overrides", [
    {},
    {"controller.mpc.solver": "daqp"},
    {"noise.position_sigma_m": [0.01, 0.01, 0.01], "faults.dropout_start_s": 1.0,
     "faults.dropout_duration_s": 0.3},
    {"controller.mpc.relinearize_radps": 0.0, "controller.mpc.linearize_about": "state"},
], ids=["osqp", "daqp", "noise-dropout", "relinearise-every-step"])
def test_the_ahead_of_time_kernels_fly_numbas_trajectories_bit_for_bit(
        overrides: dict[str, Any]) -> None:
    a, ctrl, plant = _flight(overrides, aot=True)
    mod = _aot.module()
    assert ctrl._ladrc_period is mod.ladrc_period  # type: ignore[union-attr]
    assert ctrl.attitude._prepare is mod.mpc_prepare  # type: ignore[union-attr]
    assert plant._step_period is mod.step_period  # type: ignore[union-attr]
    b, ctrl_b, plant_b = _flight(overrides, aot=False)
    assert ctrl_b._ladrc_period is _kernels.ladrc_period
    assert plant_b._step_period is reduced_plant.step_period
    assert a.status == b.status and a.n == b.n
    for f in _FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    for k in ("eso_z", "mpc_iterations", "mpc_fallback"):
        np.testing.assert_array_equal(a.telemetry[k], b.telemetry[k], err_msg=k)


def _fresh_flight(plant: str, scenario: Path = SCENARIO) -> str:
    """A 3 s flight of the helix (or `scenario`) in a fresh process: 'refreshed <numba's
    target context was set up> <status>'."""
    code = ("from fwa_mj import load_scenario, simulate; "
            f"r = simulate(load_scenario({str(scenario)!r}, {{'plant.kind': {plant!r}, "
            "'duration_s': 3.0})); "
            "from numba.core.registry import cpu_target; "
            "print('refreshed', bool(cpu_target.target_context._registries), r.status.name)")
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout


@needs_aot
def test_a_fresh_process_flies_the_reduced_plant_without_numbas_first_dispatch() -> None:
    out = _fresh_flight("reduced")
    assert "refreshed False COMPLETED" in out, out


needs_mujoco_aot = pytest.mark.skipif(
    _aot.module(_aot.MUJOCO_MODULE) is None,
    reason="no ahead-of-time MuJoCo module (no numba, FWA_MJ_NO_AOT, no C compiler, or its "
           "MuJoCo symbols did not resolve: see its build-failed.txt)")


def _mujoco_flight(scenario: str, overrides: dict[str, Any], aot: bool) -> tuple[Any, Any]:
    sc = load_scenario(ROOT / "scenarios" / f"{scenario}.yaml",
                       {"plant.kind": "mujoco", "duration_s": 2.0, "evaluation_start_s": 0.0,
                        **overrides})
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(stages, "_BUILT", False)  # the plant finds its callback afresh
        mp.setattr(stages, "_COMPILED", None)
        mp.setattr(_aot, "_chosen", {})  # and its kernels (chosen once a process)
        if not aot:  # numba's cached kernels and cfunc, as without the module
            mp.setattr(_aot, "kernel", lambda name, fallback: fallback)
            mp.setattr(_aot, "_modules", {**_aot._modules, _aot.MUJOCO_MODULE: None})
        plant = ClosedLoop(sc).plant
        res = simulate(sc, plant=plant)
        address = stages._COMPILED
    return res, (plant, address)


@needs_mujoco_aot
@pytest.mark.parametrize("scenario, overrides", [
    ("paper_spiral_disturbed", {}),
    ("flapping_cruise", {}),
    ("mujoco_hover_imu", {}),
], ids=["wrench", "flapping", "imu"])
def test_the_ahead_of_time_mujoco_kernels_fly_numbas_trajectories_bit_for_bit(
        scenario: str, overrides: dict[str, Any]) -> None:
    mod = _aot.module(_aot.MUJOCO_MODULE)
    a, (plant_a, cb_a) = _mujoco_flight(scenario, overrides, aot=True)
    assert plant_a._loop is mod.mujoco_period_loop  # type: ignore[union-attr]
    assert plant_a._check is mod.mujoco_check_state  # type: ignore[union-attr]
    assert cb_a == mod.mujoco_stage_callback_address()  # type: ignore[union-attr]
    b, (plant_b, cb_b) = _mujoco_flight(scenario, overrides, aot=False)
    assert plant_b._loop is not plant_a._loop and cb_b != cb_a  # numba's kernel and cfunc
    assert a.status == b.status and a.n == b.n
    for f in _FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@needs_mujoco_aot
@pytest.mark.parametrize("scenario", ["paper_spiral_disturbed", "flapping_cruise",
                                      "paper_spiral_imu_mocap"])
def test_a_fresh_process_flies_the_mujoco_plant_without_numbas_first_dispatch(
        scenario: str) -> None:
    out = _fresh_flight("mujoco", ROOT / "scenarios" / f"{scenario}.yaml")
    assert "refreshed False COMPLETED" in out, out


def test_accepts_refuses_what_the_module_would_misread() -> None:
    v = np.zeros(3)
    ok = (v, v, v.copy(), v.copy(), v, v, v.copy(), v.copy(), np.empty(3))
    assert _aot.accepts("mpc_accept", ok)
    for i, bad in ((0, np.zeros(6)[::2]), (1, np.zeros(3, np.float32)), (0, [0.0, 0.0, 0.0]),
                   (2, np.zeros((3, 1)))):
        args = list(ok)
        args[i] = bad
        assert not _aot.accepts("mpc_accept", args), (i, bad)
    assert not _aot.accepts("mpc_accept", ok[:-1])
    G_F, G_C = np.zeros((5, 3), order="F"), np.zeros((5, 3))
    z, c1, c2 = np.zeros((3, 3)), np.zeros(3), np.zeros((4, 3))
    base = [z, np.zeros((2, 3)), np.zeros((3, 5)), np.zeros((3, 5)), G_F, np.zeros(5),
            np.zeros(10), c1, np.eye(3), c1, c1, c1, c1, c1, c1, 0, c2, np.zeros(6)]
    assert _aot.accepts("ladrc_period", base)
    for i, bad in ((4, G_C), (15, 0.0), (15, True)):
        args = list(base)
        args[i] = bad
        assert not _aot.accepts("ladrc_period", args), (i, bad)
    sense = np.zeros(4, np.intc)
    assert _aot.accepts("active_set", (sense, sense, np.zeros(4)))
    assert not _aot.accepts("active_set", (sense.astype(np.int64), sense, np.zeros(4)))
    prep = [np.zeros(6), np.zeros((1, 3)), c1, False, c1, 0.1, True, np.zeros(10),
            np.zeros((4, 10)), np.zeros(4), 1, 1, False, c1]
    assert _aot.accepts("mpc_prepare", prep)
    prep[5] = 1  # an int where a float is declared
    assert not _aot.accepts("mpc_prepare", prep)


def test_a_failed_build_is_recorded_and_the_numba_kernels_fly(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    if not _jit.HAVE_NUMBA or not _jit.CONTENT_CACHE:
        pytest.skip("numba missing or its cache is the user's (NUMBA_CACHE_DIR)")
    monkeypatch.setenv(_jit.CACHE_DIR_ENV, str(tmp_path))
    monkeypatch.delenv(_aot.NO_AOT_ENV, raising=False)
    calls = []

    def broken(name: str = _aot.MODULE) -> Path:
        calls.append(name)
        raise OSError("no C compiler")

    monkeypatch.setattr(_aot, "build", broken)
    monkeypatch.setattr(_aot, "_modules", {})
    assert _aot.module() is None and calls == [_aot.MODULE]
    marker = _aot.aot_dir() / "build-failed.txt"
    assert "no C compiler" in marker.read_text()
    assert _aot.kernel("step_period", reduced_plant.step_period) is reduced_plant.step_period
    # the MuJoCo plant's module records its own failure
    assert _aot.module(_aot.MUJOCO_MODULE) is None and calls[-1] == _aot.MUJOCO_MODULE
    assert "no C compiler" in (_aot.aot_dir()
                               / f"{_aot.MUJOCO_MODULE}-build-failed.txt").read_text()
    assert _aot.kernel("mujoco_check_state", mujoco_plant._check_state_nb) \
        is mujoco_plant._check_state_nb
    monkeypatch.setattr(_aot, "_modules", {})  # a new process: not retried
    assert _aot.module() is None and _aot.module(_aot.MUJOCO_MODULE) is None and len(calls) == 2
    monkeypatch.setenv(_aot.NO_AOT_ENV, "1")
    marker.unlink()
    monkeypatch.setattr(_aot, "_modules", {})
    assert _aot.module() is None and len(calls) == 2  # switched off: not even tried


_BUILD_CHILD = """
import numpy as np
from fwa_mj import _aot
from fwa_mj.control.ladrc_mpc import _kernels
m = _aot.module()
print("built", m is not None and _aot.aot_dir().is_dir())

def args():
    rng = np.random.default_rng(3)
    return [rng.standard_normal(30), rng.standard_normal(60), np.zeros(30), np.zeros(60),
            np.full(3, 0.05), np.full(3, 0.5), rng.standard_normal(3) * 0.4, np.zeros(3),
            np.zeros(3)]

a, b = args(), args()
same = m.mpc_accept(*a) == _kernels.mpc_accept(*b)
print("same", same and all(np.array_equal(x, y) for x, y in zip(a, b)))
"""


@pytest.mark.skipif(not _jit.HAVE_NUMBA or not _jit.CONTENT_CACHE or _aot.module() is None,
                    reason="no numba, NUMBA_CACHE_DIR set, or no C compiler here")
def test_a_cold_cache_builds_the_module_and_it_computes_what_numba_computes(
        tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != _aot.NO_AOT_ENV}
    env[_jit.CACHE_DIR_ENV] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", _BUILD_CHILD], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=600).stdout
    assert "built True" in out and "same True" in out, out
    assert list((tmp_path).glob(f"*/aot/{_aot.MODULE}*"))
