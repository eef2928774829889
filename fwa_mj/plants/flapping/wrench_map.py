"""The cycle-averaged aerodynamic database of the flapping aircraft (docs/aero_database.md): its
tables, their compiled interpolation, the public queries, and saving and loading them.

The map. With the body held in a steady airflow, every aerodynamic element sees only its own
motion and the air, so the beat-mean wrench is a sum of parts, each tabulated on its own grid
(body frame FLU, moments about the centre of mass, N and N m):

    W(V, alpha, beta, u) = w_L(V, alpha, beta, f, A_L) + mirror(w_L(V, alpha, -beta, f, A_R))
                           + w_e(V, alpha, beta, elevator) + w_r(V, alpha, beta, rudder)
                           + w_b(V, alpha, beta)

V is the airspeed, alpha the angle of attack and beta the sideslip of the body relative to
the air (:meth:`WrenchMap.air_data`); u = (f Hz, A_L, A_R, elevator, rudder rad). w_L is the
left wing (its table also carries the mean power of that wing's two servos, W, and the share
of the beat its flap hinge spent at the drive's torque limit); the right wing is the left
wing's mirror image at the opposite sideslip (y -> -y: F_y, M_x, M_z change sign; the model is
mirror-symmetric); w_e, w_r the elevator and rudder, w_b the fuselage. The body rates add
D(V, f, A) omega_B, their beat-mean derivatives measured in a rotary balance
(:meth:`WrenchMap.derivatives`, ``d_omega``; A the mean of the two sides).

Every table is interpolated by tensor-product Catmull-Rom cubics (:mod:`.interp`): C1, so the
derivatives that trim, inverse and allocator follow are continuous; clipped to the grid
outside it. The queries are compiled kernels on the map's packed tables (one call each, no
Python per evaluation); ``*_reference`` are the same sums in numpy, the kernels' test
oracle. The map is built in the MuJoCo plant's virtual wind tunnel
(:mod:`fwa_mj.plants.mujoco.analysis.tunnel`) and cached on disk (:mod:`.cache`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from fwa_mj.plants.flapping.evaluate import (
    _M8,
    _WING_C,
    N_VARS,
    WING_CHANNELS,
    evaluate,
    rates_kernel,
)
from fwa_mj.plants.flapping.interp import interpolate_reference, pack, uniform_grid_problem

Array = NDArray[np.float64]

__all__ = ["WrenchMap", "MapGrids", "Derivatives", "MIRROR", "MAP_VERSION", "WING_CHANNELS",
           "air_data"]

#: format of the cached file; bump when the tables change meaning (3: servo power of the
#: semi-implicit integrators booked as they apply it; 4: body-rate derivatives; 5: RK4's
#: servo damping booked along the step's path, not at the mean rate; 6: angle of attack and
#: sideslip axes, cubic in every axis, rate derivatives over frequency and amplitude)
MAP_VERSION = 6
#: the mirror image y -> -y of a body wrench (F_y, M_x, M_z change sign)
MIRROR = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


def air_data(v_air_B: Array) -> tuple[float, float, float]:
    """(V m/s, alpha rad, beta rad) of the (3,) air velocity relative to the body, body frame
    FLU. The body's velocity relative to the air is ``V (cos a cos b, sin b, -sin a cos b)``:
    alpha > 0 nose up (air from below), beta > 0 the body moving to its left (air from the
    left). Still air: (0, 0, 0)."""
    vx, vy, vz = -float(v_air_B[0]), -float(v_air_B[1]), -float(v_air_B[2])
    V = math.sqrt(vx * vx + vy * vy + vz * vz)
    if V == 0.0:
        return 0.0, 0.0, 0.0
    return V, math.atan2(-vz, vx), math.asin(max(-1.0, min(1.0, vy / V)))


@dataclass(frozen=True)
class MapGrids:
    """The map's grids, each uniform: airspeeds (m/s), angles of attack and sideslips (rad),
    frequencies (Hz), amplitudes (rad), tail deflections (rad); the rate derivatives' own
    coarser frequencies and amplitudes. The frequency, amplitude and deflection grids span the
    settings' bounds, the angle-of-attack and sideslip grids the air data the map knows."""

    airspeeds: Array
    alphas: Array
    sideslips: Array
    frequencies: Array
    amplitudes: Array
    deflections: Array
    rate_frequencies: Array
    rate_amplitudes: Array

    def __post_init__(self) -> None:
        for name in self.names():
            g = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            why = uniform_grid_problem(g)
            if why is not None:
                raise ValueError(f"map grid {name}: {why}")
            object.__setattr__(self, name, g)
        for name, why in (("sideslips", "the right wing is the left wing's mirror at the "
                           "opposite sideslip"),
                          ("deflections", "the rudder's mirror image is at the opposite "
                           "deflection")):
            s = getattr(self, name)
            if not np.allclose(s, -s[::-1], atol=1e-12):
                raise ValueError(f"map grid {name}: expected a grid symmetric about zero "
                                 f"({why})")

    @staticmethod
    def names() -> tuple[str, ...]:
        return ("airspeeds", "alphas", "sideslips", "frequencies", "amplitudes",
                "deflections", "rate_frequencies", "rate_amplitudes")

    def shape(self) -> tuple[int, ...]:
        """(nV, nalpha, nbeta, nf, nA) of the wing table."""
        return (self.airspeeds.size, self.alphas.size, self.sideslips.size,
                self.frequencies.size, self.amplitudes.size)


class Derivatives(NamedTuple):
    """The map's derivatives at one point (body frame, about the com): d_u (6, 5) per
    setting (N, N m per Hz and per rad); d_alpha, d_beta (6,) per rad; d_omega (6, 3) per
    body rate p, q, r (N s/rad, N m s/rad)."""

    d_u: Array
    d_alpha: Array
    d_beta: Array
    d_omega: Array




@dataclass(frozen=True, eq=False)
class WrenchMap:
    """The cycle-averaged aerodynamic database (module doc).

    grids: :class:`MapGrids`. Tables (body frame, about the com, N and N m):
    wing_left (nV, nalpha, nbeta, nf, nA, 8) with :data:`WING_CHANNELS`; elevator, rudder
    (nV, nalpha, nbeta, nd, 6); fuselage (nV, nalpha, nbeta, 6); rates (nV, nfr, nAr, 6, 3)
    dW/d omega_B. mass_kg, gravity_mps2: the aircraft the map was built for (its weight is
    what :meth:`trim` holds up). key: the cache key it was built under; build_s: how long the
    build took, s."""

    grids: MapGrids
    wing_left: Array
    elevator: Array
    rudder: Array
    fuselage: Array
    rates: Array
    mass_kg: float
    gravity_mps2: float
    key: str = ""
    build_s: float = 0.0
    _packed: tuple[Array, Any, Array] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        g = self.grids
        shape = g.shape()
        nV, na, nb = shape[:3]
        nd = g.deflections.size
        want = {"wing_left": (*shape, _WING_C), "elevator": (nV, na, nb, nd, 6),
                "rudder": (nV, na, nb, nd, 6), "fuselage": (nV, na, nb, 6),
                "rates": (nV, g.rate_frequencies.size, g.rate_amplitudes.size, 6, 3)}
        for name, sh in want.items():
            arr = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            if arr.shape != sh:
                raise ValueError(f"wrench map table {name}: expected shape {sh}, got "
                                 f"{arr.shape}")
            object.__setattr__(self, name, arr)
        air = [g.airspeeds, g.alphas, g.sideslips]
        data, layout = pack([
            (self.wing_left, [*air, g.frequencies, g.amplitudes]),
            (self.elevator, [*air, g.deflections]),
            (self.rudder, [*air, g.deflections]),
            (self.fuselage, air),
            (self.rates.reshape(nV, g.rate_frequencies.size, g.rate_amplitudes.size, 18),
             [g.airspeeds, g.rate_frequencies, g.rate_amplitudes])])
        object.__setattr__(self, "_packed", (data, layout.ints, layout.floats))

    # ---- what the map covers

    @property
    def weight_N(self) -> float:
        return self.mass_kg * self.gravity_mps2

    @property
    def airspeeds(self) -> Array:
        return self.grids.airspeeds

    def bounds(self) -> tuple[Array, Array]:
        """(5,) lower and upper bounds of the settings the map spans (f Hz, A_L, A_R,
        elevator, rudder rad): its frequency, amplitude and deflection grids."""
        g = self.grids
        lo = np.array([g.frequencies[0], g.amplitudes[0], g.amplitudes[0], g.deflections[0],
                       g.deflections[0]])
        hi = np.array([g.frequencies[-1], g.amplitudes[-1], g.amplitudes[-1],
                       g.deflections[-1], g.deflections[-1]])
        return lo, hi

    def alpha_range_rad(self) -> tuple[float, float]:
        """(lowest, highest) angle of attack the map's grid spans, rad (the trim's bounds;
        beyond it the map holds the edge's value)."""
        return float(self.grids.alphas[0]), float(self.grids.alphas[-1])

    def sideslip_range_rad(self) -> tuple[float, float]:
        """(lowest, highest) sideslip the map's grid spans, rad (symmetric about zero)."""
        return float(self.grids.sideslips[0]), float(self.grids.sideslips[-1])

    # ---- queries (compiled)

    air_data = staticmethod(air_data)

    def packed(self) -> tuple[Array, Any, Array]:
        """(data, layout ints, layout floats): the packed tables the compiled kernels read
        (:mod:`.interp`; table order wing, elevator, rudder, fuselage, rates)."""
        return self._packed

    def evaluate(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0
                 ) -> tuple[Array, float, float]:
        """(wrench (6,), both wings' servo power W, the larger torque-limited share of the
        beat) at air data (V, alpha, beta) and settings u (5,): one compiled call."""
        out = np.empty(8)
        jac = np.empty((7, N_VARS))
        d, li, lf = self._packed
        evaluate(d, li, lf, float(V), float(alpha), float(beta), _settings(u), False, out, jac)
        return out[:6], float(out[6]), float(out[7])

    def wrench(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0) -> Array:
        """(6,) the beat-mean wrench W: F_B N, M_B N m about the com, body frame, at air data
        (V m/s, alpha, beta rad) and settings u (5,), the body not rotating (add
        ``derivatives(...).d_omega @ omega_B`` for a turning body)."""
        return self.evaluate(V, u, alpha, beta)[0]

    def power_W(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0) -> float:
        """Mean mechanical power of both wings' servos (flap and feathering), W."""
        return self.evaluate(V, u, alpha, beta)[1]

    def derivatives(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0
                    ) -> Derivatives:
        """The analytic derivatives of the interpolant at (V, alpha, beta, u) (one compiled
        call) and the body-rate derivatives at (V, f, mean amplitude)."""
        out = np.empty(8)
        jac = np.empty((7, N_VARS))
        d, li, lf = self._packed
        uu = _settings(u)
        evaluate(d, li, lf, float(V), float(alpha), float(beta), uu, True, out, jac)
        D = np.empty((6, 3))
        rates_kernel(d, li, lf, float(V), uu[0], 0.5 * (uu[1] + uu[2]), D)
        return Derivatives(jac[:6, :5].copy(), jac[:6, 5].copy(), jac[:6, 6].copy(), D)

    def power_derivatives(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0
                          ) -> Array:
        """(7,) d power / d (f, A_L, A_R, elevator, rudder, alpha, beta), W per Hz and rad."""
        out = np.empty(8)
        jac = np.empty((7, N_VARS))
        d, li, lf = self._packed
        evaluate(d, li, lf, float(V), float(alpha), float(beta), _settings(u), True, out, jac)
        return jac[6].copy()

    def rate_derivatives(self, V: float, u: Array | None = None) -> Array:
        """(6, 3) dW/d omega_B at airspeed V and the drive settings of u (default: the map's
        middle frequency and amplitude)."""
        g = self.grids
        uu = _settings(u) if u is not None else np.array(
            [float(np.mean(g.frequencies[[0, -1]])), float(np.mean(g.amplitudes[[0, -1]])),
             float(np.mean(g.amplitudes[[0, -1]])), 0.0, 0.0])
        D = np.empty((6, 3))
        d, li, lf = self._packed
        rates_kernel(d, li, lf, float(V), uu[0], 0.5 * (uu[1] + uu[2]), D)
        return D

    def rate_wrench(self, V: float, omega_B: Array, u: Array | None = None) -> Array:
        """(6,) the beat-mean wrench of body rotation at the (3,) body rate omega_B rad/s
        (:meth:`rate_derivatives` times omega_B): what :meth:`wrench` leaves out."""
        return np.asarray(self.rate_derivatives(V, u) @ np.asarray(omega_B, dtype=float))

    # ---- trim and inverse (compiled solvers, :mod:`.solve`)

    def trim(self, V: float, *, gamma_rad: float = 0.0, load_factor: float = 1.0,
             accel_mps2: float = 0.0, amplitude_rad: float | None = None,
             weight_N: float | None = None) -> Any:
        """The least-power steady symmetric flight at airspeed V with the body pitch free
        (:func:`fwa_mj.plants.flapping.solve.trim`): flight path angle gamma_rad, load factor
        (lift over the weight's share across the path; a coordinated level turn's 1/cos
        bank, whose pitch rate is counted), along-path acceleration accel_mps2; amplitude_rad
        fixes the amplitude (else it is chosen for least power). Returns a
        :class:`fwa_mj.plants.flapping.solve.Trim`."""
        from fwa_mj.plants.flapping.solve import trim

        return trim(self, V, gamma_rad=gamma_rad, load_factor=load_factor,
                    accel_mps2=accel_mps2, amplitude_rad=amplitude_rad, weight_N=weight_N)

    def inverse(self, V: float, X_w: float, Z_w: float, M_y: float, *, amplitude_rad: float,
                guess: Array | None = None) -> tuple[float, float, float]:
        """(alpha rad, f Hz, elevator rad) giving the wind-axis force X_w along the flight
        path (thrust minus drag, N), Z_w across it in the symmetry plane (lift, N) and the
        body pitching moment M_y (N m, > 0 nose down) at airspeed V and the symmetric
        amplitude amplitude_rad, no sideslip, no rotation; guess (3,) the start (e.g. last
        period's answer). Bounded by the map's angle-of-attack range and the settings'
        bounds: :meth:`solve_inverse` also says how close it came."""
        s = self.solve_inverse(V, X_w, Z_w, M_y, amplitude_rad=amplitude_rad, guess=guess)
        return s.alpha_rad, s.frequency_hz, s.elevator_rad

    def solve_inverse(self, V: float, X_w: float, Z_w: float, M_y: float, *,
                      amplitude_rad: float, guess: Array | None = None) -> Any:
        """:meth:`inverse` with its residual: a
        :class:`fwa_mj.plants.flapping.solve.InverseSolution`."""
        from fwa_mj.plants.flapping.solve import inverse

        return inverse(self, V, X_w, Z_w, M_y, amplitude_rad=amplitude_rad, guess=guess)

    # ---- the numpy reference (the compiled queries' test oracle)

    def parts_reference(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0
                        ) -> dict[str, tuple[Array, Array]]:
        """Each part's (value (C,), gradient (k, C)) at (V, alpha, beta, u), in numpy
        (:func:`fwa_mj.plants.flapping.interp.interpolate_reference`); the right wing already
        mirrored: its gradient's rows are (V, alpha, beta, f, A_R) of the right wing."""
        g = self.grids
        u = _settings(u)
        air = [g.airspeeds, g.alphas, g.sideslips]
        wl = interpolate_reference(self.wing_left, [*air, g.frequencies, g.amplitudes],
                                   [V, alpha, beta, u[0], u[1]])
        wr_v, wr_g = interpolate_reference(self.wing_left, [*air, g.frequencies, g.amplitudes],
                                           [V, alpha, -beta, u[0], u[2]])
        m8 = np.asarray(_M8)
        wr_g = wr_g * m8
        wr_g[2] *= -1.0
        return {"wing_left": wl, "wing_right": (m8 * wr_v, wr_g),
                "elevator": interpolate_reference(self.elevator, [*air, g.deflections],
                                                  [V, alpha, beta, u[3]]),
                "rudder": interpolate_reference(self.rudder, [*air, g.deflections],
                                                [V, alpha, beta, u[4]]),
                "fuselage": interpolate_reference(self.fuselage, air, [V, alpha, beta])}

    def wrench_reference(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0
                         ) -> Array:
        """:meth:`wrench` in numpy: the sum of :meth:`parts_reference`."""
        p = self.parts_reference(V, u, alpha, beta)
        return np.asarray(sum(v[:6] for v, _ in p.values()))

    def power_reference(self, V: float, u: Array, alpha: float = 0.0, beta: float = 0.0
                        ) -> float:
        """:meth:`power_W` in numpy."""
        p = self.parts_reference(V, u, alpha, beta)
        return float(p["wing_left"][0][6] + p["wing_right"][0][6])

    def derivatives_reference(self, V: float, u: Array, alpha: float = 0.0,
                              beta: float = 0.0) -> Derivatives:
        """:meth:`derivatives` in numpy (the rate table interpolated by
        :func:`interpolate_reference` as well)."""
        p = self.parts_reference(V, u, alpha, beta)
        d_u = np.zeros((6, 5))
        d_alpha = np.zeros(6)
        d_beta = np.zeros(6)
        for name, (_, grad) in p.items():
            d_alpha += grad[1, :6]
            d_beta += grad[2, :6]
            if name == "wing_left":
                d_u[:, 0] += grad[3, :6]
                d_u[:, 1] += grad[4, :6]
            elif name == "wing_right":
                d_u[:, 0] += grad[3, :6]
                d_u[:, 2] += grad[4, :6]
            elif name in ("elevator", "rudder"):
                d_u[:, 3 if name == "elevator" else 4] += grad[3, :6]
        g = self.grids
        uu = _settings(u)
        nV = g.airspeeds.size
        rv, _ = interpolate_reference(
            self.rates.reshape(nV, g.rate_frequencies.size, g.rate_amplitudes.size, 18),
            [g.airspeeds, g.rate_frequencies, g.rate_amplitudes],
            [V, uu[0], 0.5 * (uu[1] + uu[2])])
        return Derivatives(d_u, d_alpha, d_beta, rv.reshape(6, 3))

    # ---- files

    def save(self, path: Path) -> None:
        """Write the map to `path` (.npz) atomically: a temporary file in the same folder,
        then os.replace (parallel sweep workers never read half a file)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")  # one per writer
        g = self.grids
        np.savez(tmp, **{f"grid_{n}": getattr(g, n) for n in MapGrids.names()},
                 wing_left=self.wing_left, elevator=self.elevator, rudder=self.rudder,
                 fuselage=self.fuselage, rates=self.rates, mass_kg=np.array(self.mass_kg),
                 gravity_mps2=np.array(self.gravity_mps2), key=np.array(self.key),
                 build_s=np.array(self.build_s), version=np.array(MAP_VERSION))
        os.replace(tmp, path)

    @staticmethod
    def load(path: Path) -> WrenchMap | None:
        """The map in `path`, or None when it is missing, unreadable or of another version."""
        try:
            with np.load(path) as z:
                if int(z["version"]) != MAP_VERSION:
                    return None
                grids = MapGrids(*(z[f"grid_{n}"] for n in MapGrids.names()))
                return WrenchMap(grids, z["wing_left"], z["elevator"], z["rudder"],
                                 z["fuselage"], z["rates"], float(z["mass_kg"]),
                                 float(z["gravity_mps2"]), str(z["key"]), float(z["build_s"]))
        except (OSError, KeyError, ValueError):
            return None


def _settings(u: Any) -> Array:
    """`u` as a contiguous (5,) float64 array (itself when it is one: no copy)."""
    if type(u) is np.ndarray and u.dtype == np.float64 and u.shape == (5,) \
            and u.flags.c_contiguous:
        return u
    return np.ascontiguousarray(u, dtype=np.float64).reshape(5)
