"""Position integration with gradients that stay right at zero angular velocity.

MJX's ``math.quat_integrate`` normalises the angular velocity with ``math.norm``, which
returns 0 *with zero gradient* whenever ``allclose(omega, 0)`` (|omega| < 1e-8). At hover the
carrier's angular velocity is ~1e-17 rad/s, so d(quaternion)/d(omega) came out 0 instead of
dt/2: the exact linearisation (Floquet) and design gradients through a rollout from rest lost
the attitude kinematics (found by the monodromy-vs-finite-difference test). Here the update
q <- q exp(omega dt / 2) uses `hphjax.model.rotations.quat_exp`, a series smooth through
omega = 0; everything else is MuJoCo's semi-implicit Euler: qpos advances with the *new* qvel.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco

from hphjax.model.rotations import quat_exp, quat_mul


def integrate_qpos(m: mujoco.MjModel, qpos: jax.Array, qvel: jax.Array,
                   dt: float | jax.Array) -> jax.Array:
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



