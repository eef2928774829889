"""Attitude MPC: the article's Δu-augmented, condensed model predictive controller (§3.2).

Model (article Eqs. 18-22, docs/design.md §6). State
``x = [phi, phi', theta, theta', psi, psi']`` (rad, rad/s; Euler angles and Euler-angle rates),
input ``u = M_B`` (N m), output ``y = [phi, theta, psi]``. The article writes Euler's rotation
equations with the Euler rates in place of the body rates (Eq. 18, exact only near level
attitude) and factors each gyroscopic product into the state matrix, half on each factor
(Eq. 20), so that ``A(x0) x0`` reproduces the nonlinear term exactly at the operating point and
no affine offset is needed. ``B`` carries ``1/Ix, 1/Iy, 1/Iz`` (the article prints ``1/Ix``
three times, a typo). Discretisation: ``Ad = I + A ts``, ``Bd = B ts`` (Eq. 22) or, optionally,
the exact zero-order hold.

Controller (Eqs. 23-28). Augmented state ``xi = [x_k; u_{k-1}]`` (9,), decision variable the
input increments ``dU = [du_0 ... du_{Nc-1}]`` (3 Nc,), condensed prediction
``Y = Psi xi + Theta dU`` over Np steps (Eqs. 24-26; ``du`` is zero after Nc moves, so the input
is held at ``u_{Nc-1}``). Cost (Eq. 27): ``sum_j |y_j - r_j|^2_Q`` for j = 1..Np with S in place
of Q on the last predicted output, plus ``sum |du|^2_R``. Constraints (Eq. 28): ``|du| <= du_max``
and ``|u_{k-1} + cumulative du| <= M_max`` over the control horizon, and optionally the terminal
equality ``y(t+Nc+1) = r`` (an OSQP row with l = u; taken at ``y(t+Np)`` when Nc = Np).

The QP ``min 1/2 dU' P dU + q' dU  s.t.  l <= A dU <= u`` is set up once with a fixed sparsity;
each step updates q, l, u with one matrix-vector product ``[q; l; u] = G [xi; Yref; 1]`` and
warm-starts OSQP. P (and the terminal rows of A) are refreshed only when the Euler rates move
more than ``relinearize_radps`` away from the last linearisation point.

Failure policy (docs/design.md §6). A step is accepted when OSQP reports ``solved``, or ``solved
inaccurate`` (stopped by the iteration limit with residuals inside OSQP's relaxed tolerances)
with a finite solution: that fresh, nearly optimal move beats replaying a stale open-loop plan,
and the status is reported so a run can count it (``accept_inaccurate=False`` treats it as a
failure). Anything else (infeasible, iteration limit, non-finite solution, non-finite input)
falls back: the next move of the last accepted plan is applied, and once that plan is exhausted
the previous input is held (du = 0). ``interrupted`` (Ctrl-C inside OSQP) raises
:class:`KeyboardInterrupt`. The returned moment is always finite and within the limits.

The yaw reference is used as given: unwrap it next to the current yaw before calling (docs/design.md
§5).
"""

from __future__ import annotations

import math
import signal
import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from fwa_mj import _jit, interrupts
from fwa_mj.control.base import Array, SignalInterrupt
from fwa_mj.control.ladrc_mpc import _kernels
from fwa_mj.control.ladrc_mpc.config import MpcConfig

__all__ = ["AttitudeMpc", "MpcStats", "N_X", "N_U", "N_Y", "N_XI"]

N_X = 6  #: model state [phi, phi', theta, theta', psi, psi']
N_U = 3  #: input M_B
N_Y = 3  #: output [phi, theta, psi]
N_XI = N_X + N_U  #: augmented state [x; u_{k-1}] (article Eq. 23)

_SIGINT = {signal.SIGINT}
_BLOCKABLE = hasattr(signal, "pthread_sigmask")  # not on Windows

@dataclass
class MpcStats:
    """One attitude-QP solve: status name, iterations, wall time and whether it fell back."""

    status: str
    iterations: int
    solve_s: float
    fallback: bool


#: MpcStats.status of failures the rig detects itself (OSQP's own status strings otherwise)
STATUS_NONFINITE_INPUT = "non-finite input"
STATUS_NONFINITE_MODEL = "non-finite model"
STATUS_NONFINITE_SOLUTION = "non-finite solution"

#: OSQP settings beyond MpcConfig's tolerances and iteration limit.
OSQP_SETTINGS: dict[str, object] = {
    "polishing": False,  # polishing costs a factorisation and is not needed at these eps
    "verbose": False,
    "warm_starting": True,
    # Residual check every this many ADMM iterations: OSQP's default 25 puts a floor of 25
    # iterations under every warm-started solve; a check costs about one iteration here.
    "check_termination": 10,
    # rho adaptation after a fixed iteration count keeps runs deterministic (a time-based
    # interval, adaptive_rho_interval = 0, would make iterates depend on the machine's speed).
    # Each adaptation refactors the KKT system; at 25 the wingbeat-shaken QPs of the MuJoCo
    # plant kept refactoring: 100 (with checks every 10) cut their mean iterations from 56 to
    # 37 and the mean solve from 141 to 86 us, with the same moves at the same eps (measured
    # on paper_spiral_disturbed; the reduced plant's QPs are unchanged at ~19 iterations).
    "adaptive_rho_interval": 100,
}


class AttitudeMpc:
    """Δu-augmented condensed MPC (article Eqs. 18-28) solved with OSQP (or DAQP,
    ``cfg.solver``).

    Args:
        cfg: horizons, weights, increment limits and solver settings.
        inertia_kgm2: (Ix, Iy, Iz) principal inertia, kg m^2.
        moment_limit_Nm: |M_B| limit per body axis, N m.
        ts: control period, s.
        accept_inaccurate: accept OSQP's ``solved inaccurate`` when its solution is finite.
        fast_path: drive OSQP's compiled solver object directly on the hot path (see
            :class:`_OsqpQp`); False uses only the documented Python API. Same iterates.
        compiled: the data update before the QP and the accepted move after it as compiled
            calls (:func:`fwa_mj.control.ladrc_mpc._kernels.mpc_prepare`, ``mpc_accept``),
            bit for bit the Python reference, which False runs; None: when numba is installed.

    Attributes:
        consecutive_failures: current streak of fallbacks (0 after an accepted solve).
        fallbacks: fallbacks since the last :meth:`reset`.
        solves: calls to :meth:`solve` since the last :meth:`reset`.
        relinearizations: model refreshes (P updates) since construction.
    """

    consecutive_failures: int
    fallbacks: int
    solves: int
    relinearizations: int

    def __init__(self, cfg: MpcConfig, inertia_kgm2: tuple[float, float, float],
                 moment_limit_Nm: tuple[float, float, float], ts: float, *,
                 accept_inaccurate: bool = True, fast_path: bool = True,
                 compiled: bool | None = None) -> None:
        if cfg.Nc > cfg.Np:
            raise ValueError(f"MPC: expected Nc <= Np = {cfg.Np}, got Nc = {cfg.Nc} (the control "
                             "horizon cannot exceed the prediction horizon)")
        if cfg.discretization not in ("euler", "zoh"):
            raise ValueError(f"MPC: unknown discretization {cfg.discretization!r}")
        self.cfg = cfg
        self.ts = float(ts)
        self.inertia = np.array(inertia_kgm2, dtype=float).reshape(3)
        self.u_max = np.array(moment_limit_Nm, dtype=float).reshape(3)
        self.du_max = np.array(cfg.du_max_Nm, dtype=float).reshape(3)
        if not (self.ts > 0 and np.all(self.inertia > 0) and np.all(self.u_max > 0)
                and np.all(self.du_max > 0)):
            raise ValueError("MPC: expected ts, inertia, moment limits and du limits > 0, got "
                             f"ts={ts}, inertia={inertia_kgm2}, limits={moment_limit_Nm}, "
                             f"du_max={cfg.du_max_Nm}")
        self.accept_inaccurate = bool(accept_inaccurate)
        Np, Nc = cfg.Np, cfg.Nc
        self.Np, self.Nc = Np, Nc
        n = N_U * Nc  # decision variables
        self._n = n
        self._terminal = bool(cfg.terminal_constraint)
        # Block row of Y constrained by the terminal equality: y(t+Nc+1), or y(t+Np) if Nc = Np.
        self._term_block = min(Nc + 1, Np) - 1
        m = 2 * n + (N_Y if self._terminal else 0)
        self._m = m

        # Output weights per predicted sample, S on the last one (article Eq. 27, Table 2).
        self._q_w = np.tile(np.asarray(cfg.Q, dtype=float), Np)
        self._q_w[-N_Y:] = cfg.S
        self._r_w = np.tile(np.asarray(cfg.R, dtype=float), Nc)

        # Augmented model (article Eq. 23): A~ = [[Ad, Bd], [0, I]], B~ = [Bd; I], C~ = [C, 0].
        self._At = np.eye(N_XI)
        self._Bt = np.zeros((N_XI, N_U))
        self._Bt[N_X:] = np.eye(N_U)
        self._Ct = np.zeros((N_Y, N_XI))
        self._Ct[[0, 1, 2], [0, 2, 4]] = 1.0
        self._M = np.empty((N_Y * (Np + 1), N_XI))  # stacked C~ A~^j, j = 0..Np

        # One stacked product gives [q; l; u] = G w with w = [xi; Yref; 1].
        self._nw = N_XI + N_Y * Np + 1
        self._w = np.zeros(self._nw)
        self._w[-1] = 1.0
        self._w_x = self._w[:N_X]
        self._w_u = self._w[N_X:N_XI]  # u_{k-1}: the last moment this controller returned
        self._w_ref = self._w[N_XI:N_XI + N_Y * Np].reshape(Np, N_Y)
        self._G = np.zeros((n + 2 * m, self._nw))
        self._qlu = np.zeros(n + 2 * m)
        self._q = self._qlu[:n]
        self._l = self._qlu[n:n + m]
        self._u = self._qlu[n + m:]
        self._fill_constant_rows()

        # QP sparsity, fixed for the solver's life: P is the dense upper triangle (CSC, column by
        # column), A = [I; cumulative-sum blocks; terminal rows of Theta].
        self._P_cols, self._P_rows = np.tril_indices(n)  # (col, row<=col) in CSC order
        self._A_data, A_idx, A_ptr, self._A_term_pos, self._A_term_rc = self._a_pattern()
        self._A_idx, self._A_ptr = A_idx, A_ptr

        self._z = np.zeros(n)  # last accepted plan dU, flattened (Nc, 3)
        self._y = np.zeros(m)  # its dual
        self._plan = self._z.reshape(Nc, N_U)
        self._plan_next = Nc  # index of the move a fallback applies next (Nc: none left)
        self._ws_x = np.zeros(n)
        self._ws_y = np.zeros(m)
        self._du = np.zeros(N_U)
        self.compiled = _jit.HAVE_NUMBA if compiled is None else bool(compiled)
        self._lin_arr = np.zeros(3)  # the linearisation rates as the kernel reads them
        self._pqs = np.zeros(3)
        self._no_lin = np.zeros(3)

        self.relinearizations = 0
        lin = self._condense(np.zeros(3))
        if lin is None:  # pragma: no cover - zero rates always give a finite model
            raise RuntimeError("MPC: non-finite model at zero rates")
        self._stage(lin, np.zeros(3))
        if lin.Ax_term is not None:
            self._A_data[self._A_term_pos] = lin.Ax_term
        np.dot(self._G, self._w, out=self._qlu)
        self._qp: _OsqpQp | _DaqpQp
        if cfg.solver == "daqp":
            # dense from the start: DAQP needs neither OSQP nor scipy.sparse, whose imports
            # (some 40 ms, jinja2 among them) a DAQP run no longer pays (docs/performance.md)
            A_cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(self._A_ptr))
            self._qp = _DaqpQp(lin.Px, self._P_rows, self._P_cols, self._A_data, self._A_idx,
                               A_cols, n, m, self._A_term_rows(), max_iter=cfg.max_iter)
        else:
            import scipy.sparse as sp

            P = sp.csc_matrix((lin.Px, self._P_rows.copy(), _tri_indptr(n)), shape=(n, n))
            A = sp.csc_matrix((self._A_data, self._A_idx, self._A_ptr), shape=(m, n))
            settings = dict(OSQP_SETTINGS, eps_abs=cfg.eps_abs, eps_rel=cfg.eps_rel,
                            max_iter=cfg.max_iter)
            self._qp = _OsqpQp(P, self._q.copy(), A, self._l.copy(), self._u.copy(), settings,
                               fast=fast_path)
        self.reset()
        if isinstance(self._qp, _DaqpQp):
            # only now: the first compiled call pays numba's one-off start-up (some 0.3 s),
            # which belongs in the first control period as with every other kernel, not in
            # the construction (the command line builds the controller before simulate())
            self._qp.compiled = self.compiled

    # ------------------------------------------------------------------------------- model

    def model(self, rates: Array) -> tuple[Array, Array, Array, Array]:
        """Linear model about the Euler rates ``rates`` = (phi', theta', psi') (rad/s).

        Returns A (6, 6) and B (6, 3) of ``x' = A x + B u`` (article Eq. 20 as printed, B with
        1/Ix, 1/Iy, 1/Iz) and their discretisation Ad (6, 6), Bd (6, 3) at ts: Euler
        (article Eq. 22) or the exact zero-order hold (``cfg.discretization == 'zoh'``).
        """
        dphi, dtheta, dpsi = (float(r) for r in rates)
        Ix, Iy, Iz = self.inertia
        cx, cy, cz = (Iy - Iz) / Ix, (Iz - Ix) / Iy, (Ix - Iy) / Iz  # gyroscopic couplings
        A = np.zeros((N_X, N_X))
        A[0, 1] = A[2, 3] = A[4, 5] = 1.0
        # Article Eq. 20: each bilinear term split in half between its two rate factors, e.g.
        # phi'' = cx theta' psi' -> (psi'_0 / 2) cx theta' + (theta'_0 / 2) cx psi'.
        A[1, 3], A[1, 5] = 0.5 * dpsi * cx, 0.5 * dtheta * cx
        A[3, 1], A[3, 5] = 0.5 * dpsi * cy, 0.5 * dphi * cy
        A[5, 1], A[5, 3] = 0.5 * dtheta * cz, 0.5 * dphi * cz
        B = np.zeros((N_X, N_U))
        B[1, 0], B[3, 1], B[5, 2] = 1.0 / Ix, 1.0 / Iy, 1.0 / Iz  # article prints 1/Ix thrice
        if self.cfg.discretization == "zoh":
            blk = np.zeros((N_XI, N_XI))
            blk[:N_X, :N_X] = A
            blk[:N_X, N_X:] = B
            E = scipy.linalg.expm(blk * self.ts)
            Ad, Bd = E[:N_X, :N_X], E[:N_X, N_X:]
        else:
            Ad = np.eye(N_X) + A * self.ts  # article Eq. 22
            Bd = B * self.ts
        return A, B, Ad, Bd

    def augmented(self) -> tuple[Array, Array, Array]:
        """A~ (9, 9), B~ (9, 3), C~ (3, 9) at the current linearisation (article Eq. 23)."""
        return self._At.copy(), self._Bt.copy(), self._Ct.copy()

    def condensed(self) -> tuple[Array, Array, Array]:
        """Psi (3 Np, 9), Theta (3 Np, 3 Nc) and H (3 Nc, 3 Nc) at the current linearisation.

        ``Y = Psi xi + Theta dU`` (article Eqs. 24-26); the cost (Eq. 27) is
        ``dU' H dU + 2 dU' Theta' Qbar (Psi xi - Yref) + const``, so OSQP's P is 2 H.
        """
        return self._Psi.copy(), self._Theta.copy(), self._H.copy()

    @property
    def linearization_rates(self) -> Array:
        """(3,) Euler rates (rad/s) of the current linearisation point."""
        return np.array(self._lin_rates)

    @property
    def u_prev(self) -> Array:
        """(3,) the last moment returned (N m): u_{k-1} of the next solve."""
        return self._w_u.copy()

    @property
    def plan(self) -> Array:
        """(Nc, 3) the last accepted increment plan dU (N m per step)."""
        return self._plan.copy()

    @property
    def diverged(self) -> bool:
        """True once ``cfg.max_failures`` solves in a row have fallen back (docs/design.md §6)."""
        return self.consecutive_failures >= self.cfg.max_failures

    # ------------------------------------------------------------------------------- control

    def reset(self, u_prev: Array | None = None) -> None:
        """Forget the plan and counters; u_{k-1} = ``u_prev`` (3,) N m (clipped), default 0.

        The linearisation point is kept: the next solve refreshes it if the rates moved.
        """
        if u_prev is None:
            self._w_u[:] = 0.0
        else:
            u0 = np.asarray(u_prev, dtype=float).reshape(N_U)
            if not np.all(np.isfinite(u0)):
                raise ValueError(f"MPC.reset: expected a finite u_prev, got {u0}")
            self._w_u[:] = np.clip(u0, -self.u_max, self.u_max)
        self._z[:] = 0.0
        self._y[:] = 0.0
        self._plan_next = self.Nc
        self.consecutive_failures = 0
        self.fallbacks = 0
        self.solves = 0
        self._ws_x[:] = 0.0
        self._ws_y[:] = 0.0
        self._qp.warm_start(self._ws_x, self._ws_y)  # cold start

    def solve(self, x: Array, y_ref: Array,
              lin_rates: Array | None = None) -> tuple[Array, MpcStats]:
        """One control step.

        Args:
            x: (6,) ``[phi, phi', theta, theta', psi, psi']``, rad and rad/s (Euler rates).
            y_ref: (3,) reference ``[phi, theta, psi]`` (rad) held over the horizon, or (Np, 3)
                previewed, row j-1 for the output j steps ahead.
            lin_rates: (3,) Euler rates to linearise Eq. 20 about (e.g. the reference's);
                None linearises about the measured rates in x.

        Returns:
            The (3,) body moment M_B (N m) to apply over the next period (finite, within the
            limits) and the solve's :class:`MpcStats` (``solve_s`` is the wall time of this
            whole call: model refresh, data update and QP).
        """
        t0 = time.perf_counter()
        self.solves += 1
        x = np.asarray(x, dtype=float)
        r = np.asarray(y_ref, dtype=float)
        if x.shape != (N_X,):
            raise ValueError(f"MPC.solve: expected x of shape (6,), got {x.shape}")
        if r.shape != (N_Y,) and r.shape != (self.Np, N_Y):
            raise ValueError(f"MPC.solve: expected y_ref of shape (3,) or ({self.Np}, 3), "
                             f"got {r.shape}")
        if self.compiled:
            return self._solve_compiled(x, r, lin_rates, t0)
        # Plain floats: on 6 numbers, math beats numpy's per-call overhead several times over.
        x0, p, x2, q, x4, s = x.tolist()
        if not (all(map(math.isfinite, (x0, p, x2, q, x4, s))) and np.isfinite(r).all()):
            return self._fallback(STATUS_NONFINITE_INPUT, 0, t0)

        if lin_rates is not None:
            p, q, s = (float(v) for v in lin_rates)
            if not (math.isfinite(p) and math.isfinite(q) and math.isfinite(s)):
                return self._fallback(STATUS_NONFINITE_INPUT, 0, t0)
        thr = self.cfg.relinearize_radps
        lp, lq, ls = self._lin_rates
        if thr == 0.0 or max(abs(p - lp), abs(q - lq), abs(s - ls)) > thr:
            lin = self._condense(np.array((p, q, s)))
            if lin is None:
                return self._fallback(STATUS_NONFINITE_MODEL, 0, t0)
            self._relinearize(lin, (p, q, s))

        self._w_x[:] = x
        self._w_ref[:] = r  # a (3,) reference broadcasts over the horizon
        np.dot(self._G, self._w, out=self._qlu)
        if self._terminal:  # l = u bit for bit: BLAS may round two equal rows differently
            self._u[2 * self._n:] = self._l[2 * self._n:]
        if not np.isfinite(self._qlu).all():  # overflow from absurd (finite) inputs
            return self._fallback(STATUS_NONFINITE_INPUT, 0, t0)

        accepted, status_name, iters, z, y = self._solve_qp()
        if not accepted or not np.isfinite(z).all():
            name = status_name if not accepted else STATUS_NONFINITE_SOLUTION
            return self._fallback(name, iters, t0, reseed=True)

        self._z[:] = z
        self._y[:] = y
        self._plan_next = 1
        self.consecutive_failures = 0
        M_B = self._apply(self._plan[0])
        return M_B, MpcStats(status=status_name, iterations=iters,
                             solve_s=time.perf_counter() - t0, fallback=False)

    def _solve_compiled(self, x: Array, r: Array, lin_rates: Array | None,
                        t0: float) -> tuple[Array, MpcStats]:
        """:meth:`solve` after its shape checks, with its data update and accepted move in
        compiled calls: the same steps, statuses and arithmetic."""
        x = np.ascontiguousarray(x)
        r2 = np.ascontiguousarray(r).reshape(-1, N_Y)
        lin = self._no_lin if lin_rates is None else np.ascontiguousarray(
            lin_rates, dtype=np.float64).reshape(3)
        args = (self._w, self._G, self._qlu, self._n, self._m, self._terminal, self._pqs)
        thr = float(self.cfg.relinearize_radps)
        prepare = _kernels.mpc_prepare
        code = prepare(x, r2, lin, lin_rates is not None, self._lin_arr, thr, True, *args)
        if code == _kernels.RELINEARIZE:
            p, q, s = (float(v) for v in self._pqs)
            model = self._condense(np.array((p, q, s)))
            if model is None:
                return self._fallback(STATUS_NONFINITE_MODEL, 0, t0)
            self._relinearize(model, (p, q, s))
            code = prepare(x, r2, lin, lin_rates is not None, self._lin_arr, thr, False,
                           *args)
        if code != _kernels.PREPARED:
            return self._fallback(STATUS_NONFINITE_INPUT, 0, t0)
        accepted, status_name, iters, z, y = self._solve_qp()
        if not accepted:
            return self._fallback(status_name, iters, t0, reseed=True)
        M_B = np.empty(N_U)
        acc = (z, y, self._z, self._y, self.du_max, self.u_max, self._w_u, self._du, M_B)
        if not _kernels.mpc_accept(*acc):
            return self._fallback(STATUS_NONFINITE_SOLUTION, iters, t0, reseed=True)
        self._plan_next = 1
        self.consecutive_failures = 0
        return M_B, MpcStats(status=status_name, iterations=iters,
                             solve_s=time.perf_counter() - t0, fallback=False)

    # ------------------------------------------------------------------------------- internals

    def _solve_qp(self) -> tuple[bool, str, int, Array, Array]:
        """Solve the staged QP: (accepted, status name, iterations, x (n,), y (m,)); a Ctrl-C
        OSQP caught raises :class:`SignalInterrupt` with the plan armed as the warm start."""
        qp = self._qp
        status, status_name, iters, z, y = qp.solve(self._q, self._l, self._u)
        if status == qp.interrupted:
            self._arm_warm_start_from_plan()
            raise SignalInterrupt("OSQP was interrupted (SIGINT) during the attitude QP")
        accepted = status == qp.solved or (self.accept_inaccurate
                                           and status == qp.solved_inaccurate)
        return accepted, status_name, iters, z, y

    def _apply(self, du: Array) -> Array:
        """u = clip(u_{k-1} + clip(du)) within the limits; becomes the next u_{k-1}."""
        d = self._du
        np.minimum(du, self.du_max, out=d)  # np.clip costs several times two ufuncs here
        np.maximum(d, -self.du_max, out=d)
        u = self._w_u
        u += d
        np.minimum(u, self.u_max, out=u)
        np.maximum(u, -self.u_max, out=u)
        return u.copy()

    def _fallback(self, status: str, iterations: int, t0: float,
                  reseed: bool = False) -> tuple[Array, MpcStats]:
        """Shift the last accepted plan (apply its next move), then hold (du = 0).

        ``reseed`` after a failed QP: OSQP's iterate is unusable then (an infeasible QP leaves
        a certificate direction in x), so the next solve starts from the rest of the plan.
        """
        self.fallbacks += 1
        self.consecutive_failures += 1
        if self._plan_next < self.Nc:
            du = self._plan[self._plan_next]
            self._plan_next += 1
        else:
            du = np.zeros(N_U)
        M_B = self._apply(du)
        if reseed:
            self._arm_warm_start_from_plan()
        return M_B, MpcStats(status=status, iterations=iterations,
                             solve_s=time.perf_counter() - t0, fallback=True)

    def _arm_warm_start_from_plan(self) -> None:
        """Seed OSQP with the rest of the accepted plan (shifted, zero-padded) and y = 0."""
        rest = self._z[N_U * self._plan_next:]
        self._ws_x[:] = 0.0
        self._ws_x[:rest.size] = rest
        self._ws_y[:] = 0.0
        self._qp.warm_start(self._ws_x, self._ws_y)

    def _fill_constant_rows(self) -> None:
        """Rows of G that do not depend on the linearisation: the bounds (article Eq. 28)."""
        n, m = self._n, self._m
        G, c = self._G, self._nw - 1
        for lo_hi, off in ((-1.0, n), (1.0, n + m)):
            G[off:off + n, c] = lo_hi * np.tile(self.du_max, self.Nc)  # |du| <= du_max
            rows = slice(off + n, off + 2 * n)  # |u_{k-1} + sum du| <= u_max
            G[rows, c] = lo_hi * np.tile(self.u_max, self.Nc)
            G[rows, N_X:N_XI] = -np.tile(np.eye(N_U), (self.Nc, 1))
            if self._terminal:  # y(t+Nc+1) = r: Theta_t dU = r_t - Psi_t xi (Psi part later)
                b = self._term_block
                G[off + 2 * n:off + 2 * n + N_Y, N_XI + N_Y * b:N_XI + N_Y * (b + 1)] = np.eye(N_Y)

    def _a_pattern(self) -> tuple[Array, NDArray[np.int64], NDArray[np.int64],
                                  NDArray[np.int64],
                                  tuple[NDArray[np.int64], NDArray[np.int64]]]:
        """CSC data, indices, indptr of the constraint matrix and where its Theta rows sit."""
        n, Nc = self._n, self.Nc
        data: list[float] = []
        idx: list[int] = []
        ptr = [0]
        term_pos: list[int] = []
        term_r: list[int] = []
        term_c: list[int] = []
        for col in range(n):
            kb, a = divmod(col, N_U)
            idx.append(col)  # du bound row
            data.append(1.0)
            for i in range(kb, Nc):  # u_k = u_{k-1} + du_0 + ... + du_k
                idx.append(n + N_U * i + a)
                data.append(1.0)
            if self._terminal:
                for r in range(N_Y):  # structurally dense: gyroscopic terms couple the axes
                    term_pos.append(len(data))
                    term_r.append(N_Y * self._term_block + r)
                    term_c.append(col)
                    idx.append(2 * n + r)
                    data.append(0.0)
            ptr.append(len(data))
        return (np.array(data), np.array(idx, dtype=np.int64), np.array(ptr, dtype=np.int64),
                np.array(term_pos, dtype=np.int64),
                (np.array(term_r, dtype=np.int64), np.array(term_c, dtype=np.int64)))

    def _A_term_rows(self) -> NDArray[np.int64]:
        """Indices of the terminal-equality rows of A (empty when it is off)."""
        start = 2 * self._n
        return np.arange(start, self._m if self._terminal else start, dtype=np.int64)

    def _condense(self, rates: Array) -> _Linearization | None:
        """Model, Psi, Theta and H about ``rates`` (3,) rad/s; None if anything is non-finite."""
        _, _, Ad, Bd = self.model(rates)
        At = np.eye(N_XI)
        At[:N_X, :N_X] = Ad
        At[:N_X, N_X:] = Bd
        Bt = np.zeros((N_XI, N_U))
        Bt[:N_X] = Bd
        Bt[N_X:] = np.eye(N_U)
        Np, Nc = self.Np, self.Nc
        # Stacked C~ A~^j, j = 0..Np, by doubling: rows [k, k + cnt) = rows [0, cnt) A~^k.
        M = self._M
        M[:N_Y] = self._Ct
        k, Apow = 1, At
        while k <= Np:
            cnt = min(k, Np + 1 - k)
            np.dot(M[:N_Y * cnt], Apow, out=M[N_Y * k:N_Y * (k + cnt)])
            k += cnt
            if k <= Np:
                Apow = Apow @ Apow
        Psi = M[N_Y:].copy()  # article Eq. 25: C~ A~, ..., C~ A~^Np
        Tst = M[:N_Y * Np] @ Bt  # (3 Np, 3): block d is C~ A~^d B~
        # Article Eq. 26: block column k of Theta is Tst shifted down by k blocks (Toeplitz).
        Theta = np.zeros((N_Y * Np, N_U * Nc))
        for k in range(Nc):
            Theta[N_Y * k:, N_U * k:N_U * (k + 1)] = Tst[:N_Y * (Np - k)]
        Wt = Theta.T * self._q_w  # Theta' Qbar
        H = Wt @ Theta  # article Eq. 27 in dU: dU' H dU + 2 dU' Theta' Qbar (Psi xi - Yref)
        H.reshape(-1)[::N_U * Nc + 1] += self._r_w  # + Rbar on the diagonal
        F_xi = 2.0 * (Wt @ Psi)
        if not (np.isfinite(H).all() and np.isfinite(F_xi).all()):
            return None
        Ax_term = Theta[self._A_term_rc] if self._terminal else None
        return _Linearization(At, Bt, Psi, Theta, H, F_xi, -2.0 * Wt,
                              2.0 * H[self._P_rows, self._P_cols], Ax_term)

    def _stage(self, lin: _Linearization, rates: tuple[float, float, float] | Array) -> None:
        """Write a linearisation into the q rows and terminal rows of G."""
        self._At, self._Bt, self._Psi, self._Theta, self._H = (lin.At, lin.Bt, lin.Psi,
                                                                lin.Theta, lin.H)
        n, m = self._n, self._m
        G = self._G
        G[:n, :N_XI] = lin.F_xi  # q = 2 Theta' Qbar (Psi xi - Yref)
        G[:n, N_XI:N_XI + N_Y * self.Np] = lin.F_r
        if self._terminal:
            b = self._term_block
            for off in (n, n + m):
                G[off + 2 * n:off + 2 * n + N_Y, :N_XI] = -lin.Psi[N_Y * b:N_Y * (b + 1)]
        self._lin_rates = tuple(float(v) for v in rates)
        self._lin_arr[:] = self._lin_rates

    def _relinearize(self, lin: _Linearization, rates: tuple[float, float, float]) -> None:
        """Commit a new linearisation: G, then P (and A's terminal rows) in one OSQP update."""
        self._stage(lin, rates)
        self.relinearizations += 1
        # OSQP keeps its iterate across the update; re-seeding it with the shifted plan was
        # measured to save nothing (median 20 iterations either way).
        self._qp.update_matrices(lin.Px, lin.Ax_term, self._A_term_pos)


class _Linearization(NamedTuple):
    """Everything the QP needs from one linearisation point (shapes for Np, Nc)."""

    At: Array  # (9, 9) A~
    Bt: Array  # (9, 3) B~
    Psi: Array  # (3 Np, 9)
    Theta: Array  # (3 Np, 3 Nc)
    H: Array  # (3 Nc, 3 Nc) Theta' Qbar Theta + Rbar
    F_xi: Array  # (3 Nc, 9) q's xi columns, 2 Theta' Qbar Psi
    F_r: Array  # (3 Nc, 3 Np) q's reference columns, -2 Theta' Qbar
    Px: Array  # (3 Nc (3 Nc + 1) / 2,) P = 2 H, upper triangle in CSC order
    Ax_term: Array | None  # (9 Nc,) the terminal rows' values in A's CSC order


class _OsqpQp:
    """The attitude QP in OSQP: set up once; then vector updates, warm starts and solves.

    OSQP's Python wrapper copies and clamps l and u, looks constants up through importlib and
    builds a fresh namespace of every info field on each call: about 15 µs a step, a fifth of
    a typical solve here. With ``fast`` the hot path (vector update, solve, reading the result)
    calls the compiled solver object the wrapper itself drives (``OSQP._solver``) with the
    same arguments the wrapper would pass; if that object is missing or lacks those methods
    (another OSQP version), the public API is used. Matrix updates always go through the
    public API. l and u are finite here, so skipping the wrapper's clamp changes nothing.
    """

    _FAST_METHODS = ("update_data_vec", "solve", "warm_start", "info", "solution")

    def __init__(self, P: Any, q: Array, A: Any, lo: Array, hi: Array,
                 settings: dict[str, object], fast: bool = True) -> None:
        import osqp  # here, not at the module's top: a DAQP run never imports it

        # OSQP 1.x renumbered its status codes: take them by name from its own enum
        self.solved = int(osqp.SolverStatus.OSQP_SOLVED)
        self.solved_inaccurate = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        self.interrupted = int(osqp.SolverStatus.OSQP_SIGINT)
        self.osqp = osqp.OSQP()
        self.osqp.setup(P, q, A, lo, hi, **settings)
        ext = getattr(self.osqp, "_solver", None)
        self.fast = bool(fast) and all(hasattr(ext, a) for a in self._FAST_METHODS)
        self._ext = ext if self.fast else None

    def warm_start(self, x: Array, y: Array) -> None:
        """Seed the next solve with x (n,) and y (m,) (unscaled, as OSQP reports them)."""
        self.osqp.warm_start(x=x, y=y)

    def update_matrices(self, Px: Array, Ax: Array | None, Ax_idx: NDArray[np.int64]) -> None:
        """New values for all of P (fixed pattern) and, if given, A's entries at ``Ax_idx``."""
        if Ax is None:
            self.osqp.update(Px=Px)
        else:
            self.osqp.update(Px=Px, Ax=Ax, Ax_idx=Ax_idx)

    def solve(self, q: Array, lo: Array, hi: Array) -> tuple[int, str, int, Array, Array]:
        """Set q, l = lo, u = hi and solve from the stored iterate.

        Returns (status value, status name, iterations, x (n,), y (m,)).
        """
        ext = self._ext
        # OSQP swaps in its own SIGINT handler for each solve and reports a Ctrl-C only as
        # the status "interrupted", which loses one landing after its last check; under the
        # command line SIGINT is blocked instead and waits for Python's handler
        # (fwa_mj/interrupts.py): two system calls, about 3 us
        held = _BLOCKABLE and interrupts.installed()
        if held:
            old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGINT)
        try:
            if ext is not None:
                ext.update_data_vec(q=q, l=lo, u=hi)
                ext.solve()
                info, sol = ext.info, ext.solution
                return int(info.status_val), str(info.status), int(info.iter), sol.x, sol.y
            self.osqp.update(q=q, l=lo, u=hi)
            res = self.osqp.solve(raise_error=False)
            return (int(res.info.status_val), str(res.info.status), int(res.info.iter),
                    res.x, res.y)
        finally:
            if held:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)


#: DAQP's exit flags (its documentation): 1 optimal, 2 optimal with soft constraints violated
_DAQP_EXIT = {1: "solved", 2: "solved (soft)", -1: "primal infeasible", -2: "cycling",
              -3: "unbounded", -4: "iteration limit reached", -5: "non-convex",
              -6: "overdetermined initial active set"}


class _DaqpQp:
    """The attitude QP in DAQP (dense dual active-set; ``mpc.solver: daqp``, docs/design.md
    §11: about 11 µs against OSQP's 48 µs for this QP, to the same answer).

    Same interface as :class:`_OsqpQp`. The first n constraints (the Δu bounds, an identity)
    are passed as DAQP's simple bounds, the rest (the cumulative input bounds and the optional
    terminal equality) as general rows of a dense A. DAQP is exact up to its pivoting
    tolerances, so there is no eps to choose.

    One DAQP workspace (``daqp.Model``) lives as long as the MPC: it is set up (H factored,
    the constraints transformed) at the first solve, refreshed by :meth:`update_matrices`,
    and otherwise only handed the new q and bounds. Each solve starts from the working set
    the last one ended with, kept in the workspace with its factors; an explicit
    :meth:`warm_start` (a reset, or the MPC's re-seed after a failed solve) replaces it with
    the rows its multipliers mark (DAQP's ``sense``). ``daqp.solve``, which set every QP up
    afresh and rebuilt the working set from ``sense``, cost about twice as much a solve
    (docs/performance.md, "The reduced loop"); the answers differ by rounding (some 1e-14
    N m on a recorded flight).

    P: the upper triangle's values ``Px`` at (``P_rows``, ``P_cols``); A: ``A_data`` at
    (``A_rows``, ``A_cols``), (m, n) with the n Δu rows first.
    """

    #: status values (OSQP's are all positive; DAQP is never interrupted nor inaccurate)
    solved = 1
    solved_inaccurate = -101
    interrupted = -102
    failed = -100

    def __init__(self, Px: Array, P_rows: NDArray[np.int64], P_cols: NDArray[np.int64],
                 A_data: Array, A_rows: NDArray[np.int64], A_cols: NDArray[np.int64],
                 n: int, m: int, equality_rows: NDArray[np.int64], *,
                 max_iter: int, compiled: bool = False) -> None:
        import daqp  # the optional dependency (fwa-mj[fast]); the loader checks it is there

        self.n = n
        self._P_at = (P_rows, P_cols)
        self._Px = np.array(Px, dtype=np.float64)
        self._A_at = (A_rows, A_cols)
        self._A_data = np.array(A_data, dtype=np.float64)
        self._H = np.empty((n, n))
        self._Ag = np.empty((m - n, n))
        self._dense()
        self._sense0 = np.zeros(m, dtype=np.intc)
        self._sense0[np.asarray(equality_rows, dtype=np.int64)] = 5  # DAQP: equality
        self._sense = self._sense0.copy()
        self.max_iter = int(max_iter)
        self.compiled = compiled  # warm starts by _kernels.active_set
        self._y = np.zeros(m)
        # the workspace's own inputs, kept alive and filled in place each solve
        self._f = np.zeros(n)
        self._bu = np.zeros(m)
        self._bl = np.zeros(m)
        self._model = daqp.Model()
        self._model_set_up = False  # H and A set up in the workspace
        self._new_matrices = True  # H and A changed since the workspace last saw them
        self._seeded = True  # an explicit warm start (_sense) waits for the next solve

    def _dense(self) -> None:
        upper = np.zeros((self.n, self.n))
        upper[self._P_at] = self._Px
        self._H[:] = upper + np.triu(upper, 1).T  # P is stored as its upper triangle
        full = np.zeros((self._Ag.shape[0] + self.n, self.n))
        full[self._A_at] = self._A_data
        self._Ag[:] = full[self.n:]

    def warm_start(self, x: Array, y: Array) -> None:
        """Seed the active set from a dual y (m,): nonzero multipliers mark active rows."""
        if self.compiled and type(y) is np.ndarray and y.dtype == np.float64 \
                and y.shape == self._sense.shape:
            _kernels.active_set(self._sense, self._sense0, y)  # the same, in one call
        else:
            self._sense[:] = self._sense0
            self._sense[(np.asarray(y) != 0) & (self._sense0 == 0)] = 1
        self._seeded = True  # the next solve starts from this, not the workspace's own

    def update_matrices(self, Px: Array, Ax: Array | None, Ax_idx: NDArray[np.int64]) -> None:
        """New values for all of P (fixed pattern) and, if given, A's entries at ``Ax_idx``."""
        self._Px[:] = Px
        if Ax is not None:
            self._A_data[Ax_idx] = Ax
        self._dense()
        self._new_matrices = True

    def solve(self, q: Array, lo: Array, hi: Array) -> tuple[int, str, int, Array, Array]:
        """Returns (status value, status name, iterations, x (n,), y (m,))."""
        f, bu, bl, model = self._f, self._bu, self._bl, self._model
        f[:] = q
        bu[:] = hi
        bl[:] = lo
        if self._seeded or self._new_matrices:
            self._refresh()
        else:  # the common case: new q and bounds, the last solve's working set kept
            model.update(f=f, bupper=bu, blower=bl)
        x, _, flag, info = model.solve()
        lam = np.asarray(info.get("lam", self._y), dtype=float)
        ok = flag in (1, 2)
        if not ok:  # never start from a failed solve's working set, whoever calls next
            self._sense[:] = self._sense0
            self._seeded = True
        name = _DAQP_EXIT.get(int(flag), f"daqp exit flag {int(flag)}")
        return (self.solved if ok else self.failed, name, int(info.get("iterations", 0)),
                np.asarray(x, dtype=float), lam)

    def _refresh(self) -> None:
        """Hand the workspace what changed besides q and the bounds (already in place): the
        set-up at the first solve, new H and A, an explicit warm start."""
        f, bu, bl, model = self._f, self._bu, self._bl, self._model
        if self._model_set_up is False:  # factor H, transform the constraints
            model.setup(self._H, f, self._Ag, bu, bl, self._sense)
            model.settings = {"iter_limit": self.max_iter}
            self._model_set_up = True
        elif self._new_matrices and self._seeded:
            model.update(H=self._H, f=f, A=self._Ag, bupper=bu, blower=bl, sense=self._sense)
        elif self._new_matrices:  # the working set kept, refactored for the new matrices
            model.update(H=self._H, f=f, A=self._Ag, bupper=bu, blower=bl)
        else:
            model.update(f=f, bupper=bu, blower=bl, sense=self._sense)
        self._new_matrices = self._seeded = False


def _tri_indptr(n: int) -> Array:
    """indptr of a dense upper-triangular n x n CSC matrix (column j holds rows 0..j)."""
    return np.concatenate(([0], np.cumsum(np.arange(1, n + 1)))).astype(np.int64)
