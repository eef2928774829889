"""The compiled RK4 stage callback of :mod:`fwa_mj.plants.mujoco.stepping.stages` (needs numba).

A module of its own, imported only when a stage-coupled plant is built with numba and
without the MuJoCo plant's ahead-of-time module (fwa_mj/_aot.py): the callback and the
intrinsics it uses are module-level, so numba's on-disk cache finds the compiled callback
again in the next process (a cfunc defined inside a function, with its intrinsics, got a new
cache entry in every process and compiled afresh, about 0.85 s).

The context's addresses are registered as symbols before the callback is compiled or loaded
(``llvmlite.binding.add_symbol``); the compiled code refers to them by name, as the period
loop refers to MuJoCo's functions, so nothing process-specific is baked into the cache. The
callback's body is :func:`fwa_mj.plants.mujoco.stepping._stage_body.stage_body`, which the
ahead-of-time callback runs too.
"""

from __future__ import annotations

from typing import Any

import llvmlite.binding as llvm
from llvmlite import ir
from numba import carray, cfunc, types
from numba.extending import intrinsic

from fwa_mj.plants.mujoco.stepping._stage_body import stage_body
from fwa_mj.plants.mujoco.stepping.stages import _CF_LEN, _CI_LEN, CTX_F, CTX_I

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


@cfunc(types.void(types.intp, types.intp), cache=True)
def callback(m: int, d: int) -> None:  # pragma: no cover - runs inside mj_step
    """mjcb_control(m, d): :func:`stage_body` on the context (module doc)."""
    stage_body(carray(_ctx_i(), (_CI_LEN,)), carray(_ctx_f(), (_CF_LEN,)), d)  # type: ignore[call-arg]
