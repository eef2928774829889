"""The body of the RK4 stage callback (:mod:`fwa_mj.plants.mujoco.stepping.stages`), and its
ahead-of-time form (needs numba).

:func:`stage_body` is what MuJoCo's ``mjcb_control`` does in every RK4 stage while a
stage-coupled plant steps, given the process-wide context (``stages.CTX_I``, ``CTX_F``) as
arrays. Two callbacks run it:

- the numba ``cfunc`` of :mod:`fwa_mj.plants.mujoco.stepping._stage_callback`, which finds the
  context by symbol name (``llvmlite.binding.add_symbol``) and loads from numba's kernel cache;
- the ahead-of-time one (:func:`stage_callback_address`, built into the MuJoCo plant's
  ahead-of-time module by :mod:`fwa_mj._aot`): a C function ``void (const mjModel*, mjData*)``
  defined inside that module, which finds the context through two pointers the module keeps
  (:func:`stage_bind` sets them). Loading it never starts numba's compiler, whose first
  dispatch in a process costs about 0.2 s (docs/performance.md, "Ahead of time").

Both run the same numba source, compiled by the same LLVM for this CPU, so the two fly the
same numbers bit for bit (tests/test_aot.py).
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import carray, types
from numba.extending import intrinsic

from fwa_mj._jit import jit
from fwa_mj.plants.mujoco.actuation.flapping import _stage_flapping_nb
from fwa_mj.plants.mujoco.actuation.servos import _STAGE_C
from fwa_mj.plants.mujoco.actuation.wrench import KERNEL_WRENCH, _stage_wrench_nb
from fwa_mj.plants.mujoco.stepping.stages import (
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
)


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


def _stage_body(ci: Any, cf: Any, d: int) -> None:  # pragma: no cover - runs inside mj_step
    """mjcb_control(m, d) with the context ci (stages.CTX_I), cf (CTX_F): stages 2-4 of the
    step the context names (the module doc of :mod:`fwa_mj.plants.mujoco.stepping.stages`)."""
    if ci[CI_DATA] != d:
        return
    s = ci[CI_STAGE] + 1
    ci[CI_STAGE] = s
    if s < 2 or s > 4:
        return  # stage 1 is the step kernel's; nothing after stage 4
    i = s - 1
    t = cf[CF_T] + _STAGE_C[i - 1] * cf[CF_DT]
    fb = carray(_f64(ci[_CI_FB]), (ci[_CI_FB + 1],))  # type: ignore[call-arg]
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


stage_body = jit(_stage_body)

# ------------------------------------------------------------------ the ahead-of-time callback

#: the module's pointers to CTX_I and CTX_F (one definition each in the built module:
#: linkonce_odr merges the copies every exported function's IR module declares)
_G_CI, _G_CF = "fwa_mj_stage_ctx_i_ptr", "fwa_mj_stage_ctx_f_ptr"
_CALLBACK = "fwa_mj_stage_callback"


def _pointer_global(builder: Any, name: str) -> Any:
    mod = builder.module
    gv = mod.globals.get(name)
    if gv is None:
        gv = ir.GlobalVariable(mod, ir.IntType(64), name=name)
        gv.linkage = "linkonce_odr"
        gv.initializer = ir.Constant(ir.IntType(64), 0)
    return gv


@intrinsic
def _bind(typingctx: Any, ci_addr: Any, cf_addr: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        builder.store(args[0], _pointer_global(builder, _G_CI))
        builder.store(args[1], _pointer_global(builder, _G_CF))
        return context.get_dummy_value()
    return types.void(types.int64, types.int64), codegen


@intrinsic
def _bound_i(typingctx: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        addr = builder.load(_pointer_global(builder, _G_CI))
        return builder.inttoptr(addr, ir.PointerType(ir.IntType(64)))
    return types.CPointer(types.int64)(), codegen


@intrinsic
def _bound_f(typingctx: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        addr = builder.load(_pointer_global(builder, _G_CF))
        return builder.inttoptr(addr, ir.PointerType(ir.DoubleType()))
    return types.CPointer(types.float64)(), codegen


def _bound_body(m: int, d: int) -> None:  # pragma: no cover - runs inside mj_step
    """The ahead-of-time callback's body: :func:`stage_body` on the bound context."""
    stage_body(carray(_bound_i(), (_CI_LEN,)), carray(_bound_f(), (_CF_LEN,)), d)  # type: ignore[call-arg]


@intrinsic
def _callback_address(typingctx: Any) -> Any:
    """The address of a C function ``void (intptr m, intptr d)`` running :func:`_bound_body`,
    defined in the module being compiled (numba's own calling convention stays inside it)."""
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        mod = builder.module
        fn = mod.globals.get(_CALLBACK)
        if fn is None:
            fn = ir.Function(mod, ir.FunctionType(ir.VoidType(), [ir.IntType(64)] * 2),
                             name=_CALLBACK)
            fn.linkage = "internal"
            body = ir.IRBuilder(fn.append_basic_block("entry"))
            sig = types.void(types.int64, types.int64)
            cres = context.compile_subroutine(body, _bound_body, sig)
            # the body cannot raise (no bounds checks, no allocation): its status is ignored
            context.call_internal_no_propagate(body, cres.fndesc, sig, list(fn.args))
            body.ret_void()
        return builder.ptrtoint(fn, ir.IntType(64))
    return types.int64(), codegen


def stage_bind(ci_addr: int, cf_addr: int) -> None:
    """Point the ahead-of-time callback at the context (the data addresses of stages.CTX_I,
    CTX_F); exported by the MuJoCo plant's ahead-of-time module (fwa_mj/_aot.py)."""
    _bind(ci_addr, cf_addr)  # type: ignore[call-arg]


def stage_callback_address() -> int:
    """The ahead-of-time callback's address, for ``mjcb_control``; exported by the MuJoCo
    plant's ahead-of-time module (fwa_mj/_aot.py)."""
    return int(_callback_address())  # type: ignore[call-arg]
