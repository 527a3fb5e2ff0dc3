"""Rotations: quaternions (w, x, y, z, MuJoCo's order), z-y-x Euler angles (roll, pitch, yaw,
rad), rotation vectors and matrices.

`euler_to_quat`, `quat_to_euler`, `euler_to_matrix` and `axis_angle_quat` work on numpy
(model building, host-side tables) and on jax arrays (traced designs, rollouts): a jax array
anywhere in the arguments selects ``jax.numpy``, anything else ``numpy``. `quat_exp`,
`quat_log` and `quat_mul` are the traced kinematics of the free joint (the integrator and
the orbit's tangent coordinates); `quat_from_matrix` is MuJoCo's conversion, numpy only.
"""

from __future__ import annotations

import types
from typing import overload

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import numpy.typing as npt


def _xp(*xs: object) -> types.ModuleType:
    """``jax.numpy`` if any argument is a jax array (also a tracer), else ``numpy``."""
    return jnp if any(isinstance(x, jax.Array) for x in xs) else np


@overload
def axis_angle_quat(axis: np.ndarray, angle: float | np.ndarray) -> np.ndarray: ...


@overload
def axis_angle_quat(axis: npt.ArrayLike, angle: npt.ArrayLike) -> jax.Array | np.ndarray: ...


def axis_angle_quat(axis: npt.ArrayLike, angle: npt.ArrayLike) -> jax.Array | np.ndarray:
    """Unit axis (..., 3) and angle (...) rad -> quaternion (..., 4) (w, x, y, z)."""
    xp = _xp(axis, angle)
    h = 0.5 * xp.asarray(angle)
    return xp.concatenate([xp.cos(h)[..., None], xp.sin(h)[..., None] * xp.asarray(axis)],
                          axis=-1)


def euler_to_quat(att: jax.Array | np.ndarray) -> jax.Array | np.ndarray:
    """z-y-x Euler angles (3,) (roll, pitch, yaw) rad -> quaternion (4,) (w, x, y, z)."""
    xp = _xp(att)
    r, p, y = att[0] / 2, att[1] / 2, att[2] / 2
    cr, sr, cp, sp, cy, sy = xp.cos(r), xp.sin(r), xp.cos(p), xp.sin(p), xp.cos(y), xp.sin(y)
    return xp.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def quat_to_euler(q: jax.Array | np.ndarray) -> jax.Array | np.ndarray:
    """Quaternion (..., 4) (w, x, y, z) -> z-y-x Euler angles (..., 3) (roll, pitch, yaw) rad;
    pitch in [-pi/2, pi/2]."""
    xp = _xp(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = xp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = xp.arcsin(xp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = xp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return xp.stack([roll, pitch, yaw], axis=-1)


def euler_to_matrix(euler: jax.Array | np.ndarray) -> jax.Array | np.ndarray:
    """z-y-x Euler angles (..., 3) rad -> rotation matrices (..., 3, 3), body -> world."""
    xp = _xp(euler)
    r, p, y = euler[..., 0], euler[..., 1], euler[..., 2]
    cr, sr, cp, sp, cy, sy = xp.cos(r), xp.sin(r), xp.cos(p), xp.sin(p), xp.cos(y), xp.sin(y)
    row0 = xp.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1)
    row1 = xp.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1)
    row2 = xp.stack([-sp, cp * sr, cp * cr], -1)
    return xp.stack([row0, row1, row2], -2)


def quat_from_matrix(mat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (4,) (w, x, y, z), MuJoCo's ``mju_mat2Quat``."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat).reshape(-1))
    return q


def quat_exp(r: jax.Array) -> jax.Array:
    """Rotation vector (3,) rad -> unit quaternion (4,) (w, x, y, z); exact derivative at
    r = 0 (a series below |r| = 1e-4 rad)."""
    th2 = jnp.sum(r * r)
    small = th2 < 1e-8
    th = jnp.sqrt(jnp.where(small, 1.0, th2))
    # sin(th/2)/th and cos(th/2): Taylor series below 1e-4 rad (error < 1e-17)
    s = jnp.where(small, 0.5 - th2 / 48.0, jnp.sin(0.5 * th) / th)
    c = jnp.where(small, 1.0 - th2 / 8.0, jnp.cos(0.5 * th))
    return jnp.concatenate([c[None], s * r])


def quat_log(q: jax.Array) -> jax.Array:
    """Unit quaternion (4,) (w, x, y, z) -> rotation vector (3,) rad; smooth at the identity."""
    q = q * jnp.sign(q[0] + 1e-300)
    v = q[1:]
    s2 = jnp.sum(v * v)
    s = jnp.sqrt(s2 + 1e-300)
    small = s2 < 1e-12
    scale = jnp.where(small, 2.0 / q[0], 2.0 * jnp.arctan2(s, q[0]) / jnp.where(small, 1.0, s))
    return scale * v


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    """Hamilton product a b of quaternions (4,) (w, x, y, z): rotation b, then a."""
    w1, x1, y1, z1 = a[0], a[1], a[2], a[3]
    w2, x2, y2, z2 = b[0], b[1], b[2], b[3]
    return jnp.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
