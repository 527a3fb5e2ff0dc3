"""Row-wise 3-vector algebra on stacks (n, 3) / (n, 3, 3), written out for XLA's CPU backend.

One home for the small kernels of the per-step loads (`hphjax.model.aero.forces`,
`hphjax.model.ground_contact`). Measured on the 2-core CPU, side by side (README, Performance):
``jnp.sum(a * b, -1)`` over the 3-axis became a library reduction that took 12 % of the
step (written out: `dot`), and ``jnp.cross`` moves the vector axis to the front and back,
transposes XLA fused with the force tail into the step's largest kernel (9 % of it; written
out, `cross`, the step is 5-10 % faster). The matrix-vector products stay einsums: written
out they were slower (0.88x).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def dot(a: jax.Array, b: jax.Array) -> jax.Array:
    """Row-wise dot product of (n, 3) arrays -> (n,)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def cross(a: jax.Array, b: jax.Array) -> jax.Array:
    """Row-wise cross product of (n, 3) arrays -> (n, 3) (``jnp.cross(a, b)``)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return jnp.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def matvec(A: jax.Array, x: jax.Array) -> jax.Array:
    """A x for stacks A (n, 3, 3), x (n, 3) -> (n, 3)."""
    return jnp.einsum("nij,nj->ni", A, x)


def tmatvec(A: jax.Array, x: jax.Array) -> jax.Array:
    """A^T x for stacks A (n, 3, 3), x (n, 3) -> (n, 3)."""
    return jnp.einsum("nji,nj->ni", A, x)
