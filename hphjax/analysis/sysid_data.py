"""The data side of N4SID (`hphjax.analysis.sysid`): input/output records checked,
detrended and stacked into block Hankel matrices.

Records are ``(T, k)`` or ``(R, T, k)`` arrays (R records of T samples of k channels).
``Detrend`` names the offset removal the identification applies (see `hphjax.analysis.sysid`,
"Pre-processing"): ``True``/``"mean"`` the per-channel mean, ``"linear"`` the mean and the
least-squares line, ``False``/``None`` nothing. The eager checks (`_check_concrete`) raise
``ValueError`` for NaN/inf samples, a constant input channel or all outputs constant; under a
transformation `_channel_ok` gives the same flags as arrays.
"""

from __future__ import annotations

import functools
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

# A channel whose standard deviation (after detrending) is at most this fraction of its
# largest magnitude carries no excitation: for float64 data, a genuinely varying channel
# is orders of magnitude above it, and round-off of a constant one is ~1e-16.
_CONSTANT_RTOL = 1e-10

Detrend = bool | Literal["mean", "linear"] | None


def _is_traced(*xs: jax.Array) -> bool:
    return any(isinstance(x, jax.core.Tracer) for x in xs)


def _as_float(x: jax.Array, name: str) -> jax.Array:
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim not in (2, 3):
        raise ValueError(f"{name} must have shape (T,), (T, channels) or (records, T, "
                         f"channels), got {x.shape}")
    return x



def _check_concrete(u: jax.Array, y: jax.Array, detrend: Detrend) -> None:
    """Eager checks: NaN/inf, a constant input or all outputs constant raise ``ValueError``."""
    for name, x in (("u", u), ("y", y)):
        bad = ~np.isfinite(np.asarray(x))
        if bad.any():
            first = ", ".join(str(int(k)) for k in np.argwhere(bad)[0])
            raise ValueError(
                f"{name} contains NaN/inf ({int(bad.sum())} samples; first at {name}[{first}])"
            )
    ok_u, ok_y = (np.asarray(f) for f in _channel_ok(u, y, detrend))
    if not ok_u.all():
        c = int(np.flatnonzero(~ok_u)[0])
        raise ValueError(
            f"input channel {c} (u[:, {c}]) is constant (zero variance after detrending): "
            f"it carries no excitation, so its B column is not identifiable; drop it or "
            f"excite it"
        )
    if not ok_y.any():
        raise ValueError("every output channel is constant (zero variance after detrending)")


def _records(x: jax.Array) -> jax.Array:
    """(T, k) -> (1, T, k); (R, T, k) unchanged."""
    return x[None] if x.ndim == 2 else x


def _detrend_records(x: jax.Array, detrend: Detrend) -> jax.Array:
    """Per-record `_detrend` of (R, T, k), stacked to (R T, k)."""
    x = _records(x)
    return jax.vmap(lambda r: _detrend(r, detrend))(x).reshape(-1, x.shape[-1])


def _detrend(x: jax.Array, detrend: Detrend) -> jax.Array:
    """Remove the per-channel mean or least-squares line. x: (T, k) -> (T, k)."""
    if detrend is None or detrend is False:
        return x
    if detrend is True or detrend == "mean":
        return x - jnp.mean(x, axis=0)
    if detrend == "linear":
        t = jnp.linspace(-1.0, 1.0, x.shape[0], dtype=x.dtype)
        xc = x - jnp.mean(x, axis=0)
        slope = (t @ xc) / (t @ t)  # t has zero mean, so the fit decouples
        return xc - t[:, None] * slope[None, :]
    raise ValueError(f"detrend must be True/False/None, 'mean' or 'linear', got {detrend!r}")


@functools.partial(jax.jit, static_argnames=("detrend",))
def _channel_ok(u: jax.Array, y: jax.Array, detrend: Detrend) -> tuple[jax.Array, jax.Array]:
    """Per-channel 'has variance' flags: (m,), (l,) bool. u, y: (T, k) or (R, T, k)."""

    def ok(x: jax.Array) -> jax.Array:
        xd = _detrend_records(x, True if detrend in (None, False) else detrend)
        xa = _records(x).reshape(-1, x.shape[-1])
        return jnp.std(xd, axis=0) > _CONSTANT_RTOL * jnp.max(jnp.abs(xa), axis=0)

    return ok(u), ok(y)



def _block_hankel(x: jax.Array, rows: int, cols: int) -> jax.Array:
    """Block Hankel matrix: x (T, k) -> (rows k, cols), block (r, c) = x[r + c]."""
    idx = np.arange(rows)[:, None] + np.arange(cols)[None, :]
    return jnp.transpose(x[idx], (0, 2, 1)).reshape(rows * x.shape[1], cols)

