"""Position integration with gradients that stay right at zero angular velocity.

MJX's ``math.quat_integrate`` normalises the angular velocity with ``math.norm``, which
returns 0 *with zero gradient* whenever ``allclose(omega, 0)`` (|omega| < 1e-8). At hover the
carrier's angular velocity is ~1e-17 rad/s, so d(quaternion)/d(omega) came out 0 instead of
dt/2: the exact linearisation (Floquet) and design gradients through a rollout from rest lost
the attitude kinematics (found by the monodromy-vs-finite-difference test). Here the update
q <- q exp(omega dt / 2) uses a series that is smooth through omega = 0; everything else is
MuJoCo's semi-implicit Euler: qpos advances with the *new* qvel.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco


def quat_exp(r: jax.Array) -> jax.Array:
    """Rotation vector (3,) -> unit quaternion (w, x, y, z); exact derivative at r = 0."""
    th2 = jnp.sum(r * r)
    small = th2 < 1e-8
    th = jnp.sqrt(jnp.where(small, 1.0, th2))
    # sin(th/2)/th and cos(th/2): Taylor series below 1e-4 rad (error < 1e-17)
    s = jnp.where(small, 0.5 - th2 / 48.0, jnp.sin(0.5 * th) / th)
    c = jnp.where(small, 1.0 - th2 / 8.0, jnp.cos(0.5 * th))
    return jnp.concatenate([c[None], s * r])


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    w1, x1, y1, z1 = a[0], a[1], a[2], a[3]
    w2, x2, y2, z2 = b[0], b[1], b[2], b[3]
    return jnp.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                      w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def integrate_qpos(m: mujoco.MjModel, qpos: jax.Array, qvel: jax.Array, dt) -> jax.Array:
    """qpos (nq,) advanced by qvel (nv,) over dt, joint by joint (free, ball, hinge, slide)."""
    out = []
    for j in range(m.njnt):
        qa, va, typ = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j]), int(m.jnt_type[j])
        if typ == mujoco.mjtJoint.mjJNT_FREE:
            q = quat_mul(qpos[qa + 3:qa + 7], quat_exp(qvel[va + 3:va + 6] * dt))
            out += [qpos[qa:qa + 3] + dt * qvel[va:va + 3], q / jnp.linalg.norm(q)]
        elif typ == mujoco.mjtJoint.mjJNT_BALL:
            q = quat_mul(qpos[qa:qa + 4], quat_exp(qvel[va:va + 3] * dt))
            out.append(q / jnp.linalg.norm(q))
        else:
            out.append(qpos[qa:qa + 1] + dt * qvel[va:va + 1])
    return jnp.concatenate(out) if out else qpos



