"""Frames and rotations (docs/design.md §1).

World W: z up. Body B: x forward, y left, z up (FLU). Euler angles Z-Y-X:
``R_WB = Rz(psi) Ry(theta) Rx(phi)``. Quaternions are scalar-first (w, x, y, z), as MuJoCo
stores them; :func:`quat_wxyz_to_xyzw` is the one place that converts to Rerun's order.
All functions take and return float64 numpy arrays; none allocates more than its result.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

__all__ = [
    "vector_to_body",
    "yaw_reference_unwrapped",
    "euler_to_quat",
    "quat_to_euler",
    "quat_to_rotmat",
    "rotmat_to_quat",
    "euler_to_rotmat",
    "quat_multiply",
    "quat_normalize",
    "euler_rates_matrix",
    "quat_wxyz_to_xyzw",
    "unwrap_near",
    "wrap_angle",
]


def euler_to_rotmat(phi: float, theta: float, psi: float) -> Array:
    """(3, 3) R_WB = Rz(psi) Ry(theta) Rx(phi)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
        [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
        [-st, ct * sf, ct * cf],
    ])


def euler_to_quat(phi: float, theta: float, psi: float) -> Array:
    """(4,) unit quaternion wxyz of the Z-Y-X Euler angles (rad)."""
    cf, sf = math.cos(phi / 2), math.sin(phi / 2)
    ct, st = math.cos(theta / 2), math.sin(theta / 2)
    cp, sp = math.cos(psi / 2), math.sin(psi / 2)
    return np.array([
        cp * ct * cf + sp * st * sf,
        cp * ct * sf - sp * st * cf,
        cp * st * cf + sp * ct * sf,
        sp * ct * cf - cp * st * sf,
    ])


def quat_to_rotmat(q: Array) -> Array:
    """(3, 3) rotation matrix of a unit quaternion wxyz (body to world)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def vector_to_body(q_WB: Array, v_W: Array) -> Array:
    """(3,) R_WB^T v_W: a world-frame vector in the body frame of the quaternion wxyz (any
    norm: it is normalised). Written out in Python floats, a few microseconds cheaper than
    quat_to_rotmat(q).T @ v for the one vector a control period needs."""
    w, x, y, z = (float(c) for c in q_WB)
    vx, vy, vz = (float(c) for c in v_W)
    n2 = w * w + x * x + y * y + z * z
    k = 2.0 / n2 if n2 > 0.0 else math.nan
    return np.array([
        (1 - k * (y * y + z * z)) * vx + k * (x * y + w * z) * vy + k * (x * z - w * y) * vz,
        k * (x * y - w * z) * vx + (1 - k * (x * x + z * z)) * vy + k * (y * z + w * x) * vz,
        k * (x * z + w * y) * vx + k * (y * z - w * x) * vy + (1 - k * (x * x + y * y)) * vz])


def quat_to_euler(q: Array) -> Array:
    """(3,) Z-Y-X Euler angles (roll phi, pitch theta, yaw psi) of a unit quaternion wxyz.

    Pitch is clipped to [-pi/2, pi/2]; at the singularity roll and yaw are not unique.
    """
    # Python floats: the same IEEE arithmetic as numpy's scalars, several times cheaper
    w, x, y, z = q.tolist() if isinstance(q, np.ndarray) else q
    sinp = 2.0 * (w * y - z * x)
    sinp = 1.0 if sinp > 1.0 else (-1.0 if sinp < -1.0 else sinp)
    return np.array([
        math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        math.asin(sinp),
        math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
    ])


def rotmat_to_quat(R: Array) -> Array:
    """(4,) unit quaternion wxyz with w >= 0 of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s,
                      (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s,
                      (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s,
                      (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s,
                      (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    return q if q[0] >= 0 else -q


def quat_multiply(a: Array, b: Array) -> Array:
    """(4,) Hamilton product a * b (wxyz)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_normalize(q: Array) -> Array:
    """(4,) q / |q|."""
    return q / math.sqrt(float(q @ q))


def euler_rates_matrix(phi: float, theta: float) -> Array:
    """(3, 3) W with [phi', theta', psi'] = W [p, q, r] (article Eq. 8; singular at 90° pitch)."""
    sf, cf = math.sin(phi), math.cos(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return np.array([
        [1.0, sf * tt, cf * tt],
        [0.0, cf, -sf],
        [0.0, sf / ct, cf / ct],
    ])


def quat_wxyz_to_xyzw(q: Array) -> Array:
    """Reorder quaternions (..., 4) from MuJoCo's wxyz to Rerun's xyzw: the only such helper."""
    q = np.asarray(q)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def wrap_angle(a: Array) -> Array:
    """Angles (any shape, rad) wrapped into [-pi, pi): the difference of two attitudes whose
    yaws were unwrapped on different paths (truth and an estimate) is an error, not 2 pi."""
    out: Array = (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
    return out


def unwrap_near(angle: float, near: float) -> float:
    """`angle` shifted by a multiple of 2 pi to lie within pi of `near`."""
    return angle + 2.0 * math.pi * round((near - angle) / (2.0 * math.pi))


def yaw_reference_unwrapped(yaw: NDArray[np.float64], yaw_ref: NDArray[np.float64]
                            ) -> NDArray[np.float64]:
    """The yaw reference on the branch the flown yaw is drawn on: the flown yaw is unwrapped
    (continuous through +-180 deg), a controller's yaw reference need not be, and a wrapped
    reference beside an unwrapped yaw draws a 360 deg sawtooth where the two agree. The finite
    samples are unwrapped in time and shifted by whole turns so that the first lies within half
    a turn of the flown yaw there; NaN stays NaN. Only the drawing: metrics compare wrapped
    differences (fwa_mj/metrics.py)."""
    yaw = np.asarray(yaw, dtype=float)
    out = np.array(yaw_ref, dtype=float)
    ok = np.isfinite(out)
    if not ok.any():
        return out
    idx = np.flatnonzero(ok)
    unwrapped = np.unwrap(out[idx])
    j = idx[0]
    if math.isfinite(yaw[j]):
        unwrapped += 2.0 * math.pi * round((yaw[j] - unwrapped[0]) / (2.0 * math.pi))
    out[idx] = unwrapped
    return out
