"""The cycle-averaged wrench map of the flapping aircraft (docs/design.md §12): its tables,
their interpolation, and saving and loading them.

The map. With the body held, every aerodynamic element sees only its own motion and the air,
so the map is a sum of parts, each tabulated on its own grid (body frame, moments about the
centre of mass, N and N m):

    W(V, u) = w_L(V, f, A_L) + mirror(w_L(V, f, A_R)) + w_e(V, elevator) + w_r(V, rudder) + w_b(V)

w_L is the left wing's wrench, the right wing its mirror image (y -> -y: F_y, M_x, M_z change
sign; the model is mirror-symmetric and the map's airflow is along body x), w_e / w_r the
elevator's and rudder's, w_b the fuselage's. V is the forward airspeed, ``-v_air_B[0]``, clipped
to the grid: the map knows no sideslip and no vertical airflow (a limitation: in a climb or a
sideslip the real wrench differs from the map, and the difference is the controller's
disturbance). Between grid points the wing table is interpolated by Catmull-Rom cubics in
frequency and amplitude (the wrench grows about as (A f)^2, which a multilinear interpolant
misses by several per cent of the weight on the default grid) and linearly in airspeed; the
tail tables linearly.

Body rates. The map also carries D(V) = dW/d omega_B (:meth:`WrenchMap.rate_derivatives`), the
whole aircraft's beat-mean wrench per body rate, measured in the wind tunnel as a rotary balance
(the body held level, its free joint turning at +-RATE_STEP_RADPS about each axis,
:mod:`fwa_mj.plants.mujoco.analysis.tunnel`) at the nominal drive settings. With
``allocation.body_rates`` the allocator meets ``demand - D(V) omega_B`` with the settings and
counts D omega_B as achievable; off by default, because cancelling the airframe's own rate
damping destabilises the shipped flights (docs/design.md §12, "Body-rate derivatives").

The map is built in the MuJoCo plant's virtual wind tunnel
(:mod:`fwa_mj.plants.mujoco.analysis.tunnel`) and cached on disk (:mod:`.cache`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj._jit import jit

Array = NDArray[np.float64]

__all__ = ["WrenchMap", "MIRROR", "MAP_VERSION"]

#: format of the cached file; bump when the tables change meaning (3: servo power of the
#: semi-implicit integrators booked as they apply it; 4: body-rate derivatives; 5: RK4's
#: servo damping booked along the step's path, not at the mean rate)
MAP_VERSION = 5
#: the mirror image y -> -y of a body wrench (F_y, M_x, M_z change sign)
MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
_MIRROR_T = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0)  # the same, as a constant the compiled code reads
#: central-difference steps of the effectiveness matrix, per setting (Hz, rad x 4)
_FD_STEP = np.array([0.02, math.radians(0.25), math.radians(0.25), math.radians(0.25),
                     math.radians(0.25)])


def _bracket(grid: Array, x: float) -> tuple[int, float]:
    """(i, w): x clipped to the grid lies between grid[i] and grid[i + 1] at weight w."""
    x = min(max(x, float(grid[0])), float(grid[-1]))
    i = int(np.searchsorted(grid, x, side="right")) - 1
    i = min(max(i, 0), grid.shape[0] - 2)
    return i, (x - float(grid[i])) / (float(grid[i + 1]) - float(grid[i]))


def _cubic(grid: Array, x: float) -> tuple[NDArray[np.int64], Array]:
    """(idx (4,), w (4,)): Catmull-Rom weights of x (clipped to the uniform grid) on the four
    nearest nodes; at an end the missing node is the linear extrapolation 2 p0 - p1, folded
    into the weights, so a linear function is reproduced everywhere and a smooth one to
    O(h^3) inside the grid."""
    n = grid.shape[0]
    i, t = _bracket(grid, x)
    w = np.array([(-t + 2 * t * t - t ** 3) / 2, (2 - 5 * t * t + 3 * t ** 3) / 2,
                  (t + 4 * t * t - 3 * t ** 3) / 2, (-t * t + t ** 3) / 2])
    idx = np.array([i - 1, i, i + 1, i + 2])
    if idx[0] < 0:  # ghost p_-1 = 2 p_0 - p_1
        w[1] += 2 * w[0]
        w[2] -= w[0]
        w[0] = 0.0
        idx[0] = 0
    if idx[3] > n - 1:  # ghost p_n = 2 p_(n-1) - p_(n-2)
        w[2] += 2 * w[3]
        w[1] -= w[3]
        w[3] = 0.0
        idx[3] = n - 1
    return idx, w


def _cell(grid: Array, x: float) -> tuple[int, float]:
    """:func:`_bracket` written out for numba: (i, w), x clipped to the grid lies between
    grid[i] and grid[i + 1] at weight w."""
    n = grid.shape[0]
    x = min(max(x, grid[0]), grid[n - 1])
    i = 0
    while i < n - 2 and x >= grid[i + 1]:
        i += 1
    return i, (x - grid[i]) / (grid[i + 1] - grid[i])


_cell_nb = jit(_cell)


def _catmull_rom(grid: Array, x: float) -> tuple[tuple[int, int, int, int],
                                                  tuple[float, float, float, float]]:
    """:func:`_cubic` written out for numba, as scalars (no array per call: the allocator
    interpolates the wing table some 30 times a period): the four node indices and weights."""
    n = grid.shape[0]
    i, t = _cell_nb(grid, x)
    w0 = (-t + 2 * t * t - t ** 3) / 2
    w1 = (2 - 5 * t * t + 3 * t ** 3) / 2
    w2 = (t + 4 * t * t - 3 * t ** 3) / 2
    w3 = (-t * t + t ** 3) / 2
    i0, i3 = i - 1, i + 2
    if i0 < 0:  # ghost p_-1 = 2 p_0 - p_1
        w1 += 2 * w0
        w2 -= w0
        w0 = 0.0
        i0 = 0
    if i3 > n - 1:  # ghost p_n = 2 p_(n-1) - p_(n-2)
        w2 += 2 * w3
        w1 -= w3
        w3 = 0.0
        i3 = n - 1
    return (i0, i, i + 1, i3), (w0, w1, w2, w3)


_catmull_rom_nb = jit(_catmull_rom)


def _interp_wing(Vg: Array, fg: Array, Ag: Array, table: Array, V: float, f: float, A: float,
                 out: Array) -> None:
    """out (6,) = the wing table at (V, f, A): linear in V, Catmull-Rom in f and A (as
    :func:`_bracket` and :func:`_cubic`, written out for numba: this runs ~30 times a
    period)."""
    iv, wv = _cell_nb(Vg, V)
    idx_f, w_f = _catmull_rom_nb(fg, f)
    idx_a, w_a = _catmull_rom_nb(Ag, A)
    for c in range(6):
        out[c] = 0.0
    for a in range(4):
        for b in range(4):
            wab = w_f[a] * w_a[b]
            if wab == 0.0:
                continue
            jf, ka = idx_f[a], idx_a[b]
            for c in range(6):
                out[c] += wab * ((1 - wv) * table[iv, jf, ka, c] + wv * table[iv + 1, jf, ka, c])


_interp_wing_nb = jit(_interp_wing)


# ---- the map's wrench and its derivative written out for numba, for the compiled allocation
# (:mod:`.allocator`, docs/design.md §12). Map tables are passed as a tuple-free argument list.


def _surface_nb(Vg: Array, dg: Array, table: Array, V: float, delta: float, out: Array,
                sign: float) -> None:
    """out (6,) += sign * the surface table at (V, delta), bilinear (as WrenchMap._surface)."""
    iv, wv = _cell_nb(Vg, V)
    jd, wd = _cell_nb(dg, delta)
    for c in range(6):
        t0 = table[iv, jd, c] * (1 - wv) + table[iv + 1, jd, c] * wv
        t1 = table[iv, jd + 1, c] * (1 - wv) + table[iv + 1, jd + 1, c] * wv
        out[c] += sign * (t0 * (1 - wd) + t1 * wd)


def _wrench_map(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                rud: Array, fus: Array, V: float, u: Array, out: Array, tmp: Array) -> None:
    """out (6,) = W(V, u), the sum of parts of :meth:`WrenchMap.parts` (tmp (6,) scratch)."""
    iv, wv = _cell_nb(Vg, V)
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[1], out)
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[2], tmp)
    for c in range(6):
        out[c] += _MIRROR_T[c] * tmp[c] + fus[iv, c] * (1 - wv) + fus[iv + 1, c] * wv
    _surface_nb(Vg, dg, elev, V, u[3], out, 1.0)
    _surface_nb(Vg, dg, rud, V, u[4], out, 1.0)


def _wrench_sum(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                rud: Array, fus: Array, V: float, u: Array, out: Array, tmp: Array) -> None:
    """out (6,) = W(V, u) summed part by part in the order of :meth:`WrenchMap.parts`
    (wing_left, wing_right, elevator, rudder, fuselage), so that it equals the numpy sum of
    the parts bit for bit (:func:`_wrench_map` associates the sum differently and is the
    allocator's own: changing it would move every flapping flight's last digits); tmp (6,)
    scratch. What the plant reports as delivered each period (:meth:`WrenchMap.wrench`)."""
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[1], out)
    _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], u[2], tmp)
    for c in range(6):
        out[c] = (0.0 + out[c]) + _MIRROR_T[c] * tmp[c]
    for table, delta in ((elev, u[3]), (rud, u[4])):
        for c in range(6):
            tmp[c] = 0.0
        _surface_nb(Vg, dg, table, V, delta, tmp, 1.0)
        for c in range(6):
            out[c] += tmp[c]
    iv, wv = _cell_nb(Vg, V)
    for c in range(6):
        out[c] += fus[iv, c] * (1 - wv) + fus[iv + 1, c] * wv


def _jacobian_map(Vg: Array, fg: Array, Ag: Array, dg: Array, wing: Array, elev: Array,
                  rud: Array, V: float, u: Array, lower: Array, upper: Array, fd: Array,
                  J: Array, t1: Array, t2: Array) -> None:
    """J (6, 5) = dW/du as :meth:`WrenchMap.jacobian` (central differences, one-sided at a
    bound, part by part); t1, t2 (6,) scratch."""
    for i in range(6):
        for j in range(5):
            J[i, j] = 0.0
    lo = np.empty(5)
    hi = np.empty(5)
    for j in range(5):
        lo[j] = max(u[j] - fd[j], lower[j])
        hi[j] = min(u[j] + fd[j], upper[j])
    h0 = hi[0] - lo[0]
    if h0 > 0:
        for a_j in (1, 2):
            _interp_wing_nb(Vg, fg, Ag, wing, V, hi[0], u[a_j], t1)
            _interp_wing_nb(Vg, fg, Ag, wing, V, lo[0], u[a_j], t2)
            for c in range(6):
                m = 1.0 if a_j == 1 else _MIRROR_T[c]
                J[c, 0] += m * (t1[c] - t2[c]) / h0
    for a_j in (1, 2):
        h = hi[a_j] - lo[a_j]
        if h > 0:
            _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], hi[a_j], t1)
            _interp_wing_nb(Vg, fg, Ag, wing, V, u[0], lo[a_j], t2)
            for c in range(6):
                m = 1.0 if a_j == 1 else _MIRROR_T[c]
                J[c, a_j] = m * (t1[c] - t2[c]) / h
    for j in (3, 4):
        h = hi[j] - lo[j]
        if h > 0:
            for c in range(6):
                t1[c] = 0.0
            _surface_nb(Vg, dg, elev if j == 3 else rud, V, hi[j], t1, 1.0)
            _surface_nb(Vg, dg, elev if j == 3 else rud, V, lo[j], t1, -1.0)
            for c in range(6):
                J[c, j] = t1[c] / h


_surface_nb = jit(_surface_nb)
_wrench_map = jit(_wrench_map)
_wrench_sum = jit(_wrench_sum)
_jacobian_map = jit(_jacobian_map)


def _map_kernel(name: str, fallback: Any, args: tuple[Any, ...]) -> Any:
    """The ahead-of-time build of a per-period map kernel (fwa_mj/_aot.py: a flapping flight
    then never starts numba's compiler), or numba's kernel: chosen once a process from the
    first call's arguments, whose types are the same at every call (the map's tables are
    C-ordered float64, :class:`WrenchMap`; the rest made by the caller)."""
    from fwa_mj import _aot

    return _aot.chosen(name, fallback, args)


@dataclass(frozen=True)
class WrenchMap:
    """The cycle-averaged wrench map (module doc). Grids: airspeeds (nV,) m/s, frequencies
    (nf,) Hz, amplitudes (nA,) rad, deflections (nd,) rad. Tables (body frame, about the com,
    N and N m): wing_left (nV, nf, nA, 6), elevator (nV, nd, 6), rudder (nV, nd, 6), fuselage
    (nV, 6); power (nV, nf, nA) W: mean mechanical power of one wing's servos (flap and
    pitch) over the measured beat. key: the cache key it was built under; build_s: how long the
    build took."""

    airspeeds: Array
    frequencies: Array
    amplitudes: Array
    deflections: Array
    wing_left: Array
    elevator: Array
    rudder: Array
    fuselage: Array
    power: Array
    key: str = ""
    build_s: float = 0.0
    rates: Array | None = None

    def __post_init__(self) -> None:
        # C-ordered float64 tables (the same numbers): what the compiled allocation's
        # ahead-of-time build is declared for (fwa_mj/_aot.py, _map_kernel)
        for name in ("airspeeds", "frequencies", "amplitudes", "deflections", "wing_left",
                     "elevator", "rudder", "fuselage"):
            object.__setattr__(self, name,
                               np.ascontiguousarray(getattr(self, name), dtype=np.float64))

    def airspeed(self, v_air_B: Array) -> float:
        """The map's airspeed of a body-frame air velocity: its forward component -v_x."""
        return max(0.0, -float(v_air_B[0]))

    def wing(self, V: float, f: float, A: float) -> Array:
        """(6,) the left wing's mean wrench at airspeed V, frequency f, amplitude A."""
        out = np.empty(6)
        _interp_wing_nb(self.airspeeds, self.frequencies, self.amplitudes, self.wing_left,
                        float(V), float(f), float(A), out)
        return out

    def rate_derivatives(self, V: float) -> Array:
        """(6, 3) dW/d omega_B at airspeed V (linear in V, as the fuselage table): the mean
        wrench per body rate p, q, r of the whole aircraft at the nominal drive settings
        (zeros for a map without them)."""
        if self.rates is None:
            return np.zeros((6, 3))
        iv, wv = _bracket(self.airspeeds, V)
        return np.asarray(self.rates[iv] * (1 - wv) + self.rates[iv + 1] * wv)

    def rate_wrench(self, V: float, omega_B: Array) -> Array:
        """(6,) the mean aerodynamic wrench of body rotation at the (3,) body rate omega_B,
        rad/s (:meth:`rate_derivatives` times omega_B): what W(V, u) leaves out when the body
        turns."""
        return np.asarray(self.rate_derivatives(V) @ np.asarray(omega_B, dtype=float))

    def wing_power(self, V: float, f: float, A: float) -> float:
        """Mean servo power of one wing at (V, f, A), W (interpolated as :meth:`wing`)."""
        iv, wv = _bracket(self.airspeeds, V)
        jf, wf = _cubic(self.frequencies, f)
        ka, wa = _cubic(self.amplitudes, A)
        P = self.power[iv] * (1 - wv) + self.power[iv + 1] * wv
        return float(wf @ P[np.ix_(jf, ka)] @ wa)

    def power_W(self, V: float, u: Array) -> float:
        """Mean mechanical power of both wings' servos at settings u, W."""
        return self.wing_power(V, u[0], u[1]) + self.wing_power(V, u[0], u[2])

    def wing_reference(self, V: float, f: float, A: float) -> Array:
        """:meth:`wing` in plain numpy (the compiled interpolation's reference)."""
        iv, wv = _bracket(self.airspeeds, V)
        jf, wf = _cubic(self.frequencies, f)
        ka, wa = _cubic(self.amplitudes, A)
        T = self.wing_left[iv] * (1 - wv) + self.wing_left[iv + 1] * wv   # (nf, nA, 6)
        T = np.tensordot(wf, T[jf], axes=(0, 0))                          # (nA, 6)
        return np.asarray(wa @ T[ka])

    def _surface(self, table: Array, V: float, delta: float) -> Array:
        iv, wv = _bracket(self.airspeeds, V)
        jd, wd = _bracket(self.deflections, delta)
        T = table[iv:iv + 2, jd:jd + 2]
        T = T[0] * (1 - wv) + T[1] * wv
        return np.asarray(T[0] * (1 - wd) + T[1] * wd)

    def parts(self, V: float, u: Array) -> dict[str, Array]:
        """Each part's (6,) wrench at airspeed V and settings u (f, A_L, A_R, elevator,
        rudder)."""
        iv, wv = _bracket(self.airspeeds, V)
        fus = self.fuselage[iv] * (1 - wv) + self.fuselage[iv + 1] * wv
        return {"wing_left": self.wing(V, u[0], u[1]),
                "wing_right": MIRROR * self.wing(V, u[0], u[2]),
                "elevator": self._surface(self.elevator, V, u[3]),
                "rudder": self._surface(self.rudder, V, u[4]), "fuselage": np.asarray(fus)}

    def wrench(self, V: float, u: Array) -> Array:
        """(6,) W(V, u): the whole aircraft's mean wrench (F_B N, M_B N m); compiled, equal
        bit for bit to :meth:`wrench_reference` (the sum of :meth:`parts`)."""
        out = np.empty(6)
        args = (self.airspeeds, self.frequencies, self.amplitudes, self.deflections,
                self.wing_left, self.elevator, self.rudder, self.fuselage, float(V),
                np.ascontiguousarray(u, dtype=float), out, np.empty(6))
        _map_kernel("mujoco_wrench_sum", _wrench_sum, args)(*args)
        return out

    def wrench_reference(self, V: float, u: Array) -> Array:
        """:meth:`wrench` as the numpy sum of :meth:`parts` (its reference)."""
        return np.asarray(sum(self.parts(V, u).values()))

    def jacobian(self, V: float, u: Array, lower: Array, upper: Array) -> Array:
        """(6, 5) dW/du by central differences of the interpolant (one-sided at a bound), part
        by part: each setting moves only the parts it drives (module doc)."""
        J = np.zeros((6, 5))
        lo = np.maximum(u - _FD_STEP, lower)
        hi = np.minimum(u + _FD_STEP, upper)
        h = hi - lo
        f, a_l, a_r = u[0], u[1], u[2]
        if h[0] > 0:
            J[:, 0] = (self.wing(V, hi[0], a_l) - self.wing(V, lo[0], a_l)
                       + MIRROR * (self.wing(V, hi[0], a_r) - self.wing(V, lo[0], a_r))) / h[0]
        if h[1] > 0:
            J[:, 1] = (self.wing(V, f, hi[1]) - self.wing(V, f, lo[1])) / h[1]
        if h[2] > 0:
            J[:, 2] = MIRROR * (self.wing(V, f, hi[2]) - self.wing(V, f, lo[2])) / h[2]
        for j, table in ((3, self.elevator), (4, self.rudder)):
            if h[j] > 0:
                J[:, j] = (self._surface(table, V, hi[j]) - self._surface(table, V, lo[j])) / h[j]
        return J

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")  # one per writer
        np.savez(tmp, airspeeds=self.airspeeds, frequencies=self.frequencies,
                 amplitudes=self.amplitudes, deflections=self.deflections,
                 wing_left=self.wing_left, elevator=self.elevator, rudder=self.rudder,
                 fuselage=self.fuselage, power=self.power, key=np.array(self.key),
                 rates=self.rates if self.rates is not None else np.zeros((0, 6, 3)),
                 build_s=np.array(self.build_s), version=np.array(MAP_VERSION))
        os.replace(tmp, path)  # atomic: parallel sweep workers never read half a file

    @staticmethod
    def load(path: Path) -> WrenchMap | None:
        """The map in `path`, or None when it is missing, unreadable or of another version."""
        try:
            with np.load(path) as z:
                if int(z["version"]) != MAP_VERSION:
                    return None
                return WrenchMap(z["airspeeds"], z["frequencies"], z["amplitudes"],
                                 z["deflections"], z["wing_left"], z["elevator"], z["rudder"],
                                 z["fuselage"], z["power"], str(z["key"]),
                                 float(z["build_s"]), z["rates"] if z["rates"].size else None)
        except (OSError, KeyError, ValueError):
            return None
