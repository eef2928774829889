"""Building the MuJoCo plant's model: the fuselage's inertial fitted so that the composite
mass and inertia about the "com" site equal the scenario's aircraft (article Table 1) at the
mid-stroke pose (:func:`_fit_fuselage`), and the composite's mass properties
(:func:`_composite`), from MuJoCo's computed quantities."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from fwa_mj.rotations import rotmat_to_quat

Array = NDArray[np.float64]

__all__ = ["MassProperties"]


@dataclass(frozen=True)
class MassProperties:
    """Composite mass properties at the mid-stroke pose, from MuJoCo's computed quantities.

    mass_kg; com_B (3,) m, centre of mass in the fuselage frame (the com site is the origin);
    inertia_B (3, 3) kg m^2 about the com site, fuselage axes; deficit_kgm2: how far Iz falls
    short of the target because MuJoCo requires A + B >= C of every body (0 when the target is
    reachable; with a dihedral stroke bias it is 2 sum(m z^2) of the model, 6.6e-5 kg m^2 or
    0.22 % of Iz at the default 5 deg; see :func:`_fit_fuselage`).
    """

    mass_kg: float
    com_B: Array
    inertia_B: Array
    deficit_kgm2: float



def _fit_fuselage(spec: mujoco.MjSpec, model: mujoco.MjModel, qpos_mid: Array,
                  mass_kg: float, inertia_kgm2: Array) -> float:
    """Set the fuselage's inertial so the composite equals (mass, diag inertia) at qpos_mid.

    Everything is taken from MuJoCo's computed quantities at the mid-stroke pose with the
    fuselage at the origin: the other bodies' masses, centres of mass (xipos) and rotated
    inertias (ximat diag(body_inertia) ximat^T), shifted to the com site (parallel axes). The
    fuselage gets the remaining mass, a centre of mass that puts the composite's at the com
    site, and the remaining inertia about its own centre of mass.

    The remainder must satisfy A + B >= C (MuJoCo checks it, exactly). Table 1 is planar
    (Iz = Ix + Iy), i.e. sum(m z^2) = 0 about the com, because Ix + Iy - Iz = 2 sum(m z^2) for
    any mass distribution: every gram above or below the com plane (the wings at a dihedral
    stroke bias) makes the exact target unreachable, whatever the distribution. Then the
    fuselage's Izz is lowered by the least amount that makes it physical
    (:func:`_planar_deficit`), so Ix, Iy and the zero products of inertia stay exact and only
    Iz falls short; the amount (kg m^2) is returned. Returns 0 when the target is met. No
    ``balanceinertia`` (which would replace all three moments by their mean).
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_mid
    mujoco.mj_kinematics(model, data)
    fus = model.body("fuselage").id
    s = data.site("com").xpos.copy()
    m_o = 0.0
    first = np.zeros(3)
    I_o = np.zeros((3, 3))
    for b in range(1, model.nbody):
        if b == fus:
            continue
        if model.body_rootid[b] != fus:
            raise ValueError(f"body {model.body(b).name!r} is not part of the aircraft")
        mb = float(model.body_mass[b])
        R = data.ximat[b].reshape(3, 3)
        d = data.xipos[b] - s
        I_o += R @ np.diag(model.body_inertia[b]) @ R.T + mb * (d @ d * np.eye(3) - np.outer(d, d))
        m_o += mb
        first += mb * d
    m_f = mass_kg - m_o
    if m_f <= 0:
        raise ValueError(f"aircraft mass {mass_kg} kg does not exceed the wings' and tail's "
                         f"{m_o:.4g} kg")
    c_f = -first / m_f
    I_f = (np.diag(inertia_kgm2) - I_o
           - m_f * (c_f @ c_f * np.eye(3) - np.outer(c_f, c_f)))
    I_f = 0.5 * (I_f + I_f.T)
    if np.linalg.eigvalsh(I_f)[0] <= 0:
        raise ValueError(f"inertia {tuple(inertia_kgm2)} kg m^2 is smaller than the wings' and "
                         f"tail's own about the centre of mass; cannot fit the fuselage")
    deficit = _planar_deficit(I_f)
    I_f[2, 2] -= deficit
    lam, V = np.linalg.eigh(I_f)
    if np.linalg.det(V) < 0:
        V[:, 0] = -V[:, 0]
    lam[2] = min(lam[2], lam[0] + lam[1])  # rounding only: MuJoCo checks A + B >= C exactly
    body = spec.body("fuselage")
    body.mass = m_f
    body.ipos = c_f + s  # in the fuselage frame (the fuselage sits at the origin here)
    body.iquat = rotmat_to_quat(V)
    body.inertia = lam
    body.fullinertia = np.full(6, np.nan)
    body.explicitinertial = True
    return deficit


def _planar_deficit(inertia: Array) -> float:
    """Smallest d >= 0 such that inertia - d e_z e_z^T is physical (A + B >= C).

    A tensor I is physical iff its second moment S = tr(I)/2 - I is positive semi-definite;
    lowering I_zz by d adds d/2 to S_zz and takes d/2 from S_xx and S_yy. Bisection on the
    smallest eigenvalue of S; keeps I_xx, I_yy and the products of inertia as they are.
    """
    def lowest(d: float) -> float:
        J = inertia.copy()
        J[2, 2] -= d
        return float(np.linalg.eigvalsh(0.5 * np.trace(J) * np.eye(3) - J)[0])

    if lowest(0.0) >= 0.0:
        return 0.0
    lo, hi = 0.0, max(1e-12, -4.0 * lowest(0.0))
    for _ in range(60):
        if lowest(hi) >= 0.0:
            break
        hi *= 2.0
    else:
        raise ValueError("cannot make the fuselage's inertia physical by lowering I_zz")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if lowest(mid) >= 0.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-15 * max(1.0, hi):
            break
    return hi


def _composite(model: mujoco.MjModel, qpos_mid: Array) -> MassProperties:
    """Mass, com and inertia about the com site at qpos_mid (fuselage at the origin)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_mid
    mujoco.mj_kinematics(model, data)
    s = data.site("com").xpos.copy()
    mass = 0.0
    first = np.zeros(3)
    inertia = np.zeros((3, 3))
    for b in range(1, model.nbody):
        mb = float(model.body_mass[b])
        R = data.ximat[b].reshape(3, 3)
        d = data.xipos[b] - s
        inertia += R @ np.diag(model.body_inertia[b]) @ R.T + mb * (
            d @ d * np.eye(3) - np.outer(d, d))
        mass += mb
        first += mb * d
    return MassProperties(mass, first / mass, inertia, 0.0)

