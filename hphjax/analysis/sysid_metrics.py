"""How well an identified model (`hphjax.analysis.sysid.StateSpace`) reproduces a record: its
simulated response and the normalised prediction error on a (held-out) record, the score the
order selection of the designed-excitation identification compares."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hphjax.analysis.sysid import StateSpace
from hphjax.analysis.sysid_data import Detrend


def simulate(ss: StateSpace, u: jax.Array, x0: jax.Array | None = None) -> jax.Array:
    """Response of ``ss`` to inputs u (T, m) from x0 (n,) (default 0): y (T, l). Pure."""
    x0 = jnp.zeros(ss.A.shape[-1], ss.A.dtype) if x0 is None else x0

    def step(x: jax.Array, uk: jax.Array) -> tuple[jax.Array, jax.Array]:
        return ss.A @ x + ss.B @ uk, ss.C @ x + ss.D @ uk

    return jax.lax.scan(step, x0, u)[1]


def prediction_error(ss: StateSpace, u: jax.Array, y: jax.Array, detrend: Detrend = True,
                     weights: jax.Array | None = None) -> jax.Array:
    """Normalised simulation error of ``ss`` on a (held-out) record: () in [0, inf).

    The initial state x0 (and, with ``detrend``, one offset per output) are fitted to the
    record by least squares (they are unknown for a record the model has not seen), then

        e = ||W (y - y_hat)||_F^2 / ||W (y - mean(y))||_F^2,

    W = diag(weights) (default 1 / std of each output channel of this record: every channel
    counts alike). 0 is a perfect fit; 1 is no better than the mean (Ljung sec. 16.4, the
    "fit" criterion on validation data). Pure (jit / vmap / grad).

    Args:
      ss: model with A (n, n), B (n, m), C (l, n), D (l, m).  u: (T, m).  y: (T, l).
    """
    T, l = y.shape
    n = ss.A.shape[-1]
    yc = y - jnp.mean(y, axis=0)
    w = 1.0 / jnp.maximum(jnp.std(y, axis=0), 1e-300) if weights is None else weights
    y0 = simulate(ss, u)  # zero initial state

    def obs(P: jax.Array, _: None) -> tuple[jax.Array, jax.Array]:
        return ss.A @ P, ss.C @ P

    O = jax.lax.scan(obs, jnp.eye(n, dtype=ss.A.dtype), None, length=T)[1]  # (T, l, n)
    cols = [O]
    if detrend is not None and detrend is not False:
        cols.append(jnp.broadcast_to(jnp.eye(l, dtype=y.dtype), (T, l, l)))
    X = jnp.concatenate(cols, axis=-1) * w[None, :, None]  # (T, l, p)
    r = ((y - y0) * w).reshape(-1)
    theta = jnp.linalg.lstsq(X.reshape(T * l, -1), r)[0]
    res = r - X.reshape(T * l, -1) @ theta
    return jnp.sum(res ** 2) / jnp.sum((yc * w) ** 2)
