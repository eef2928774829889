"""The wrench map's compiled queries on its packed tables (docs/wrench_map.md): the map's
wrench, power and their derivatives at an air data and a setting, and its body-rate
derivatives. Its own module so that the trim and inverse solvers
(fwa_mj/plants/flapping/solve.py) and the map that offers them
(fwa_mj/plants/flapping/wrench_map.py) both build on it without importing each other."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit
from fwa_mj.plants.flapping.interp import interpolate

Array = NDArray[np.float64]

__all__ = ["WING_CHANNELS", "N_VARS", "evaluate", "rates_kernel"]

#: the wing table's channels: the wrench, then the wing's servo power and torque-limited share
WING_CHANNELS = ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm", "power_W",
                 "torque_limited")
_WING_C = len(WING_CHANNELS)
#: the packed tables, in order (their index in the kernels)
_T_WING, _T_ELEV, _T_RUD, _T_FUS, _T_RATES = 0, 1, 2, 3, 4
#: mirror signs of the wing channels, as constants the compiled code reads
_M8 = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0)
#: columns of the compiled evaluation's Jacobian: the five settings, alpha, beta
N_VARS = 7


# ---- the compiled queries on the packed tables (module doc)


def _evaluate(data: Array, li: Any, lf: Array, V: float, alpha: float, beta: float,
              u: Array, want_grad: bool, out: Array, jac: Array) -> None:
    """out (8,) = [W (6,), both wings' power W, the larger torque-limited share] at air data
    (V, alpha, beta) and settings u (5,); with want_grad, jac (7, 7) = d[W, power] /
    d[f, A_L, A_R, elevator, rudder, alpha, beta]."""
    x = np.empty(5)
    val = np.empty(_WING_C)
    grad = np.zeros((5, _WING_C))
    want = np.zeros(5, dtype=np.bool_)
    if want_grad:
        for a in range(1, 5):
            want[a] = True
    for r in range(7):
        out[r] = 0.0
        for c in range(N_VARS):
            jac[r, c] = 0.0
    out[7] = 0.0
    same = beta == 0.0 and u[1] == u[2]  # symmetric flight: the right wing mirrors the left
    for side in range(2):  # left wing at beta, right wing the mirror of the left at -beta
        sgn = 1.0 if side == 0 else -1.0
        x[0], x[1], x[2], x[3], x[4] = V, alpha, sgn * beta, u[0], u[1 + side]
        if side == 0 or not same:
            interpolate(data, li, lf, _T_WING, x, _WING_C, want, val, grad)
        for c in range(7):
            m = _M8[c] if side == 1 else 1.0
            out[c] += m * val[c]
            if want_grad:
                jac[c, 0] += m * grad[3, c]
                jac[c, 1 + side] += m * grad[4, c]
                jac[c, 5] += m * grad[1, c]
                jac[c, 6] += sgn * m * grad[2, c]
        out[7] = max(out[7], val[7])
    x[1], x[2] = alpha, beta
    for table, s in ((_T_ELEV, 3), (_T_RUD, 4)):
        x[3] = u[s]
        interpolate(data, li, lf, table, x, 6, want, val, grad)
        for c in range(6):
            out[c] += val[c]
            if want_grad:
                jac[c, s] += grad[3, c]
                jac[c, 5] += grad[1, c]
                jac[c, 6] += grad[2, c]
    interpolate(data, li, lf, _T_FUS, x, 6, want, val, grad)
    for c in range(6):
        out[c] += val[c]
        if want_grad:
            jac[c, 5] += grad[1, c]
            jac[c, 6] += grad[2, c]


evaluate = jit(_evaluate)


def _rates(data: Array, li: Any, lf: Array, V: float, f: float, A: float, D: Array) -> None:
    """D (6, 3) = dW/d omega_B at airspeed V, frequency f, amplitude A (the rotary balance's
    table, cubic in all three)."""
    x = np.empty(3)
    x[0], x[1], x[2] = V, f, A
    val = np.empty(18)
    grad = np.zeros((3, 18))
    interpolate(data, li, lf, _T_RATES, x, 18, np.zeros(3, dtype=np.bool_), val, grad)
    for i in range(6):
        for j in range(3):
            D[i, j] = val[3 * i + j]


rates_kernel = jit(_rates)
