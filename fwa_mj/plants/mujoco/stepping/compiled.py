"""The MuJoCo plant's compiled per-step kernel as a C function (a numba ``cfunc``), which the
plugin's C shim calls (fwa_mj/plants/mujoco/stepping/shim.c, :mod:`.plugin`).

The shim reads the arrays of the ``mjData`` it is called with and the model's sizes, and passes
them with the plant's context ``ci`` and the context's address slots typed as pointer tables
(``double**``, ``int64_t**``: the same memory, :mod:`.layout`); :func:`kernel` wraps each in
an array without a copy (``numba.carray``) and runs :func:`.evaluate.evaluate`. Nothing
process-specific is compiled in, so numba's on-disk cache holds it like any other kernel.

Importing this module compiles the kernel, or loads it from numba's cache (a few ms); the
first time, with every kernel it calls (some tens of seconds on two cores: the plant says so
and shows the progress, :mod:`fwa_mj.compile_progress`). :data:`SIGNATURE` must match the
shim's ``fwa_kernel`` type: :data:`ABI` names the version both are built for.
"""

from __future__ import annotations

from typing import Any

from numba import carray, cfunc, types

from fwa_mj.plants.mujoco.stepping.evaluate import evaluate, imu_offsets
from fwa_mj.plants.mujoco.stepping.layout import (
    CI_LEN,
    CI_NDI,
    CI_NE,
    CI_NFB,
    CI_NFD,
    CI_NIB,
    CI_NIMU,
    CI_NS,
    CI_NTAB,
    CI_REC_ELEM,
    CI_REC_PARTS,
    P_BROKE,
    P_DI,
    P_ELEM_F,
    P_ELEM_I,
    P_ELEM_OUT,
    P_FB,
    P_FD,
    P_FF,
    P_IB,
    P_IMU,
    P_PARTS,
    P_REC_ELEM,
    P_REC_PARTS,
    P_TAB,
    P_WIND,
    TAB_WIDTH,
)

__all__ = ["kernel", "SIGNATURE", "ABI"]

#: the kernel's calling convention, as the shim's ``fwa_kernel`` declares it (shim.c)
ABI = 1
_f8p, _i8p, _i4p, _i8 = (types.CPointer(types.float64), types.CPointer(types.int64),
                         types.CPointer(types.int32), types.int64)
#: (code, ci, float buffers, int buffers, qpos, qvel, ctrl, nq, nv, nu, site_xpos, site_xmat,
#: nsite, xipos, cvel, subtree_com, xfrc_applied, nbody, warning, nwarning, sensordata,
#: nsensordata)
SIGNATURE = types.void(_i8, _i8p, types.CPointer(_f8p), types.CPointer(_i8p),
                       _f8p, _f8p, _f8p, _i8, _i8, _i8,
                       _f8p, _f8p, _i8,
                       _f8p, _f8p, _f8p, _f8p, _i8,
                       _i4p, _i8, _f8p, _i8)


@cfunc(SIGNATURE, cache=True)
def kernel(code: int, ci_p: Any, fp: Any, ip: Any, qpos: Any, qvel: Any, ctrl: Any, nq: int,
           nv: int, nu: int, site_xpos: Any, site_xmat: Any, nsite: int, xipos: Any,
           cvel: Any, subtree_com: Any, xfrc: Any, nbody: int, warn: Any, nwarn: int,
           sd: Any, nsd: int) -> None:  # pragma: no cover - called by MuJoCo through the shim
    """:func:`.evaluate.evaluate` on the plant's buffers and the mjData's arrays."""
    ci = carray(ci_p, (CI_LEN,))
    ne, ns = ci[CI_NE], ci[CI_NS]
    evaluate(code, ci, carray(fp[P_FB], (ci[CI_NFB],)), carray(ip[P_IB], (ci[CI_NIB],)),
             carray(fp[P_TAB], (ci[CI_NTAB], TAB_WIDTH)),
             carray(fp[P_IMU], (imu_offsets(ci[CI_NIMU])[5],)),
             carray(fp[P_REC_PARTS], (ci[CI_REC_PARTS], 3, 6)),
             carray(fp[P_REC_ELEM], (ci[CI_REC_ELEM], ne, 6)),
             carray(ip[P_ELEM_I], (ne, 6)), carray(fp[P_ELEM_F], (ne, 5)),
             carray(fp[P_WIND], (ne, 3)), carray(fp[P_ELEM_OUT], (ne, 6)),
             carray(fp[P_PARTS], (3, 6)), carray(fp[P_FF], (ns, 2)),
             carray(fp[P_FD], (ci[CI_NFD],)), carray(ip[P_DI], (ci[CI_NDI],)),
             carray(fp[P_BROKE], (nq + nv,)), carray(qpos, (nq,)), carray(qvel, (nv,)),
             carray(ctrl, (nu,)),
             carray(site_xpos, (nsite, 3)), carray(site_xmat, (nsite, 9)),
             carray(xipos, (nbody, 3)), carray(cvel, (nbody, 6)),
             carray(subtree_com, (nbody, 3)), carray(xfrc, (nbody, 6)),
             carray(warn, (nwarn, 2)), carray(sd, (nsd,)))
