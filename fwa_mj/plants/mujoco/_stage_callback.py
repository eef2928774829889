"""The compiled RK4 stage callback of :mod:`fwa_mj.plants.mujoco.stages` (needs numba).

A module of its own, imported only when a stage-coupled plant is built with numba: the
callback and the intrinsics it uses are module-level, so numba's on-disk cache finds the
compiled callback again in the next process (a cfunc defined inside a function, with its
intrinsics, got a new cache entry in every process and compiled afresh, about 0.85 s).

The context's addresses are registered as symbols before the callback is compiled or loaded
(``llvmlite.binding.add_symbol``); the compiled code refers to them by name, as the period
loop refers to MuJoCo's functions, so nothing process-specific is baked into the cache.
"""

from __future__ import annotations

from typing import Any

import llvmlite.binding as llvm
from llvmlite import ir
from numba import carray, cfunc, types
from numba.extending import intrinsic

from fwa_mj.plants.mujoco.actuation import (
    _STAGE_C,
    KERNEL_WRENCH,
    _stage_flapping_nb,
    _stage_wrench_nb,
)
from fwa_mj.plants.mujoco.stages import (
    _CF_LEN,
    _CI_CTRL,
    _CI_CVEL,
    _CI_DIST,
    _CI_FB,
    _CI_IB,
    _CI_KERNEL,
    _CI_LEN,
    _CI_QPOS,
    _CI_QVEL,
    _CI_SITE_XMAT,
    _CI_SITE_XPOS,
    _CI_SUBCOM,
    _CI_WIND,
    _CI_XFRC,
    _CI_XIPOS,
    CF_DT,
    CF_T,
    CI_DATA,
    CI_K,
    CI_STAGE,
    CTX_F,
    CTX_I,
)

_SYM_I, _SYM_F = "fwa_mj_stage_ctx_i", "fwa_mj_stage_ctx_f"
llvm.add_symbol(_SYM_I, CTX_I.ctypes.data)
llvm.add_symbol(_SYM_F, CTX_F.ctypes.data)


def _global(builder: Any, name: str, ty: Any) -> Any:
    """An external global of the module being built, resolved by name at link time."""
    mod = builder.module
    gv = mod.globals.get(name)
    if gv is None:
        gv = ir.GlobalVariable(mod, ty, name=name)
        gv.linkage = "external"
    return gv


@intrinsic
def _ctx_i(typingctx: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _global(builder, _SYM_I, ir.IntType(64))
    return types.CPointer(types.int64)(), codegen


@intrinsic
def _ctx_f(typingctx: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _global(builder, _SYM_F, ir.DoubleType())
    return types.CPointer(types.float64)(), codegen


@intrinsic
def _f64(typingctx: Any, addr: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], ir.PointerType(ir.DoubleType()))
    return types.CPointer(types.float64)(types.int64), codegen


@intrinsic
def _i64(typingctx: Any, addr: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], ir.PointerType(ir.IntType(64)))
    return types.CPointer(types.int64)(types.int64), codegen


@cfunc(types.void(types.intp, types.intp), cache=True)
def callback(m: int, d: int) -> None:  # pragma: no cover - runs inside mj_step
    """mjcb_control(m, d): stages 2-4 of the step the context names (module doc)."""
    ci = carray(_ctx_i(), (_CI_LEN,))  # type: ignore[call-arg]
    if ci[CI_DATA] != d:
        return
    s = ci[CI_STAGE] + 1
    ci[CI_STAGE] = s
    if s < 2 or s > 4:
        return  # stage 1 is the step kernel's; nothing after stage 4
    cf = carray(_ctx_f(), (_CF_LEN,))  # type: ignore[call-arg]
    i = s - 1
    t = cf[CF_T] + _STAGE_C[i - 1] * cf[CF_DT]
    fb = carray(_f64(ci[_CI_FB]), (ci[_CI_FB + 1],))
    ib = carray(_i64(ci[_CI_IB]), (ci[_CI_IB + 1],))
    dist = carray(_f64(ci[_CI_DIST]), (ci[_CI_DIST + 1], 6))
    wind = carray(_f64(ci[_CI_WIND]), (ci[_CI_WIND + 1], 3))
    ctrl = carray(_f64(ci[_CI_CTRL]), (ci[_CI_CTRL + 1],))
    qpos = carray(_f64(ci[_CI_QPOS]), (ci[_CI_QPOS + 1],))
    qvel = carray(_f64(ci[_CI_QVEL]), (ci[_CI_QVEL + 1],))
    site_xpos = carray(_f64(ci[_CI_SITE_XPOS]), (ci[_CI_SITE_XPOS + 1], 3))
    site_xmat = carray(_f64(ci[_CI_SITE_XMAT]), (ci[_CI_SITE_XMAT + 1], 9))
    xipos = carray(_f64(ci[_CI_XIPOS]), (ci[_CI_XIPOS + 1], 3))
    cvel = carray(_f64(ci[_CI_CVEL]), (ci[_CI_CVEL + 1], 6))
    subtree_com = carray(_f64(ci[_CI_SUBCOM]), (ci[_CI_SUBCOM + 1], 3))
    xfrc = carray(_f64(ci[_CI_XFRC]), (ci[_CI_XFRC + 1], 6))
    if ci[_CI_KERNEL] == KERNEL_WRENCH:
        _stage_wrench_nb(i, t, ci[CI_K], fb, ib, dist, wind, ctrl, qpos, qvel, site_xpos,
                         site_xmat, xipos, cvel, subtree_com, xfrc)
    else:
        _stage_flapping_nb(i, t, ci[CI_K], fb, ib, dist, wind, ctrl, qpos, qvel, site_xpos,
                           site_xmat, xipos, cvel, subtree_com, xfrc)
