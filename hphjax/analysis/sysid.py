"""N4SID subspace identification of discrete linear state-space models, in pure JAX.

Identifies the deterministic part of

    x(k+1) = A x(k) + B u(k) (+ K e(k)),     y(k) = C x(k) + D u(k) (+ e(k))

from input/output records ``u`` (T, m) and ``y`` (T, l), following the *robust combined
deterministic-stochastic algorithm* of Van Overschee & De Moor (1996), "Subspace
Identification for Linear Systems" (VO&DM), ch. 4, Fig. 4.8 (p. 131), computed through
the R factor as in their ch. 6 (the oblique projection from R blocks, eq. 6.1, p. 166).
The steps:

1. Block Hankel matrices with ``i`` block rows and ``j = T - 2i + 1`` columns (VO&DM
   notation): past/future inputs ``Up = U_{0|i-1}``, ``Uf = U_{i|2i-1}`` (m i, j), outputs
   ``Yp``, ``Yf`` (l i, j), past data ``Wp = [Up; Yp]``.
2. LQ decomposition ``[Uf; Up; Yp; Yf] / sqrt(j) = L Q``, computed as the QR
   decomposition of the transpose; only ``L`` (2 i (m + l) square) is kept. The rows of
   ``Q`` are orthonormal, so the orthogonal projection of a block of rows onto the rows
   above it is that block of ``L`` truncated to the columns of those rows.
3. The oblique projection ``O_i = Yf /_{Uf} Wp`` (= ``Gamma_i X_i``, the ch. 4 main
   theorem) weighted on the right by ``Pi_{Uf-perp}`` (the robust algorithm's weighting,
   W1 = I, W2 = Pi_{Uf-perp}). Since ``O_i Pi_{Uf-perp} = Yf/[Uf; Wp] - Yf/Uf``, in the
   ``L`` domain it is exactly the block ``L32 = L[Yf rows, Wp columns]``
   (l i, (m + l) i). Its SVD ``U S V^T`` gives the order and ``Gamma_i = U_1 S_1^{1/2}``.
4. ``A, C`` from the least-squares problem of Fig. 4.8,
   ``[Gamma_{i-1}^+ Z_{i+1}; Y_{i|i}] = [A; C] Gamma_i^+ Z_i + K Uf + residual``, with
   ``Z_i = Yf / [Wp; Uf]`` and ``Z_{i+1} = Yf^- / [Wp^+; Uf^-]`` (both truncations of
   ``L`` in this row order).
5. ``Gamma_i`` recomputed from ``A, C`` as ``[C; C A; ...; C A^{i-1}]``, then ``B, D``
   from the linear least-squares problem ``P = K(B, D) Uf``, ``K`` linear in ``(B, D)``
   (VO&DM eq. 4.53, p. 119, and the Kronecker form of p. 125-126).

Every least-squares problem is solved by QR (``jnp.linalg.qr`` + triangular solves), so
(u, y) -> (A, B, C, D) is differentiable with ``jax.grad`` and batchable with
``jax.vmap``; shapes depend only on ``(T, m, l, i, n)``, all static. The two stages are
jitted internally (static sizes) so that the eager path, which order selection needs,
compiles once per shape instead of dispatching op by op; under an outer ``jit`` they are
simply inlined.

Pre-processing. ``detrend`` removes offsets (``True``/``"mean"``) or offsets and linear
trends (``"linear"``). It acts on every row of the block Hankel matrices (a right
projection onto the orthogonal complement of the constant, and ramp, vector), not on the
signals: a right projection keeps every linear relation between Hankel rows that the
algorithm uses exact, so unknown constant (or ramp) offsets in u and y are removed
without error. Subtracting the signal means instead leaves an O(|x_T - x_0| / T)
inconsistency, large for unstable records (cf. Bauer 2000, "On data preprocessing for
subspace methods": detrending is equivalent to a constant/trend input). The model maps
deviations; the offsets are not returned. ``scale`` divides every channel by its
(detrended) standard deviation before identification and maps the model back
(``B <- B / s_u``, ``C <- s_y C``, ``D <- s_y D / s_u``), so ``A`` and its eigenvalues are
those of the physical-units model.

Order selection (``order=None``; eager only, because the order fixes array shapes): see
``select_order``. Under ``jit``/``vmap``/``grad`` pass a static ``order``.

Degenerate data. Eagerly: a record too short, NaN/inf samples, a constant
(zero-variance) input channel or all outputs constant raise ``ValueError``. Under a
transformation the data values are unknown, so such a record returns a ``StateSpace``
whose fields are all NaN; ``is_valid(ss)`` flags it (per batch element under ``vmap``). A
record too short is a shape error and raises under transformations too. A constant
*output* channel (a symmetric motion that never starts, say) is allowed: it carries no
information, its rows of ``C`` and ``D`` come back zero and the eigenvalues are those of
the other outputs (but gradients through such data are not finite: the LQ factor then
has zero pivots).

Gradients. The QR and SVD derivative rules divide by the pivots of ``L`` and by
differences of singular values; they are well defined for noisy (full-rank) data with
distinct singular values, the case tested against finite differences. Noise-free data
from an exactly order-n model make ``L`` rank-deficient; gradients there were finite in
our checks but are not guaranteed.

Modules. This one holds the model (`StateSpace`), the sizes, steps 1-5 and the order
selection; the records' checks, detrending and block Hankel matrices are `sysid_data`'s, the
SVD of ``L32`` and the batched eigenvalues `linalg`'s, and the simulated response and the
held-out prediction error of a model `sysid_metrics`'s.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.analysis.linalg import _lstsq, _pinv, _svd
from hphjax.analysis.sysid_data import (
    Detrend,
    _as_float,
    _block_hankel,
    _channel_ok,
    _check_concrete,
    _detrend_records,
    _is_traced,
    _records,
)

__all__ = [
    "DEFAULT_MAX_ORDER",
    "StateSpace",
    "default_block_rows",
    "is_valid",
    "min_samples",
    "n4sid",
    "n4sid_orders",
    "select_order",
]

DEFAULT_MAX_ORDER = 10
"""Largest order searched by ``select_order`` when ``max_order`` is not given."""

# Singular values below this fraction of the largest are numerical zeros: clipping them
# keeps the log-gap finite (the gap to a numerical zero is then ~ -log(1e-14) = 32).
_SV_FLOOR_RTOL = 1e-14


@dataclasses.dataclass(frozen=True)
class StateSpace:
    """Discrete state-space model ``x+ = A x + B u``, ``y = C x + D u``.

    A JAX pytree: the arrays are leaves (batched under ``vmap``, differentiated under
    ``grad``), ``dt`` is static metadata.

    Attributes:
      A: (n, n) state matrix.
      B: (n, m) input matrix.
      C: (l, n) output matrix.
      D: (l, m) feed-through matrix.
      singular_values: (l i,) singular values of the weighted oblique projection, in
        descending order, the spectrum used to choose the order (in the scaled units when
        ``n4sid(scale=True)``).
      dt: sample time in seconds (a Python float).
    """

    A: jax.Array
    B: jax.Array
    C: jax.Array
    D: jax.Array
    singular_values: jax.Array
    dt: float = 1.0

    @property
    def order(self) -> int:
        """State dimension n."""
        return self.A.shape[-1]


jax.tree_util.register_dataclass(
    StateSpace, data_fields=["A", "B", "C", "D", "singular_values"], meta_fields=["dt"]
)


def is_valid(ss: StateSpace) -> jax.Array:
    """True where every field of ``ss`` is finite.

    ``n4sid`` under a transformation returns all-NaN fields for NaN/inf or constant-input
    data, so this is the flag a batched caller checks.

    Args:
      ss: a model, possibly batched (leading axes on every leaf).

    Returns:
      bool array of the batch shape (``()`` for a single model).
    """
    ok = jnp.all(jnp.isfinite(ss.singular_values), axis=-1)
    for x in (ss.A, ss.B, ss.C, ss.D):
        ok = ok & jnp.all(jnp.isfinite(x), axis=(-2, -1))
    return ok


def default_block_rows(max_order: int) -> int:
    """Block rows ``i`` used when ``block_rows`` is not given: ``max(2 * max_order, 4)``.

    The algorithm needs ``n <= l (i - 1)`` (``Gamma_{i-1}`` of rank n); VO&DM's own code
    suggests ``i = 2 max_order / l`` as typical. Taking ``2 max_order`` regardless of l
    keeps ``i > n`` even for one output and a longer horizon for the state estimates,
    at a cost of ``O(T (2 i (m + l))^2)`` for the LQ step and a longer minimum record
    (``min_samples``).
    """
    return max(2 * int(max_order), 4)


def min_samples(block_rows: int, m: int, l: int) -> int:
    """Shortest record for ``block_rows`` block rows: ``2 i (m + l) + 2 i - 1`` samples.

    The LQ step needs at least as many Hankel columns ``j = T - 2 i + 1`` as Hankel rows
    ``2 i (m + l)``. This is a hard minimum; statistically, many times more is better.
    """
    return 2 * block_rows * (m + l) + 2 * block_rows - 1


# --------------------------------------------------------------------------------------
# Checks of the static sizes (the data's checks and pre-processing: `sysid_data`).


def _resolve_shapes(
    u: jax.Array,
    y: jax.Array,
    order: int | None,
    block_rows: int | None,
    max_order: int | None,
    window: tuple[int, int] | None,
) -> tuple[jax.Array, jax.Array, int, int]:
    """Window the data and check every static size; returns (u, y, i, max_order)."""
    u = _as_float(u, "u")
    y = _as_float(y, "y")
    if u.ndim != y.ndim or u.shape[:-1] != y.shape[:-1]:
        raise ValueError(f"u and y must have the same records and length, got {u.shape[:-1]} "
                         f"and {y.shape[:-1]}")
    if window is not None:
        start, stop = (int(w) for w in window)
        if not 0 <= start < stop <= u.shape[-2]:
            raise ValueError(f"window={window} must satisfy 0 <= start < stop <= T={u.shape[-2]}")
        u, y = u[..., start:stop, :], y[..., start:stop, :]
    if order is not None:
        if not isinstance(order, int | np.integer) or order < 1:
            raise ValueError(f"order must be a positive int, got {order!r}")
        order = int(order)
    T, m = u.shape[-2:]
    R = 1 if u.ndim == 2 else u.shape[0]
    l = y.shape[-1]
    if max_order is None:
        if order is not None:
            max_order = order
        elif block_rows is not None:
            max_order = min(DEFAULT_MAX_ORDER, l * (int(block_rows) - 1))
        else:
            max_order = DEFAULT_MAX_ORDER
    max_order = int(max_order)
    if max_order < 1:
        raise ValueError(f"max_order must be >= 1, got {max_order}")
    if order is not None and order > max_order:
        raise ValueError(f"order={order} exceeds max_order={max_order}")
    i = default_block_rows(max_order) if block_rows is None else int(block_rows)
    if i < 2:
        raise ValueError(f"block_rows must be >= 2, got {i}")
    if max_order > l * (i - 1):
        raise ValueError(
            f"block_rows={i} with l={l} outputs identifies at most order l*(block_rows-1)"
            f"={l * (i - 1)}; max_order/order is {max_order}: raise block_rows"
        )
    need = min_samples(i, m, l)
    if R > 1:  # several records: their Hankel columns add up, R (T - 2 i + 1) >= 2 i (m + l)
        need = max(2 * i, 2 * i - 1 + -(-2 * i * (m + l) // R))
    if T < need:
        raise ValueError(
            f"record too short: T={T} samples{' in the window' if window else ''}, but "
            f"block_rows={i} with m={m} inputs and "
            f"l={l} outputs needs at least 2*i*(m+l)+2*i-1 = {need} samples"
            + (f" (per record of {R}: R*(T-2*i+1) >= 2*i*(m+l))" if R > 1 else "")
        )
    return u, y, i, max_order


# --------------------------------------------------------------------------------------
# The algorithm.


class _Factor(NamedTuple):
    L: jax.Array  # (2 i (m + l), 2 i (m + l)) lower triangular, rows [Uf; Up; Yp; Yf]
    U: jax.Array  # (l i, l i) left singular vectors of L32
    s: jax.Array  # (l i,) singular values of L32
    u_scale: jax.Array  # (m,)
    y_scale: jax.Array  # (l,)
    ok: jax.Array  # () bool: data finite and every channel excited


@functools.partial(jax.jit, static_argnames=("i", "detrend", "scale"))
def _factor(u: jax.Array, y: jax.Array, i: int, detrend: Detrend, scale: bool) -> _Factor:
    """Steps 1-3: pre-process, LQ of the stacked Hankel matrices, SVD of ``L32``.

    Args:
      u: (T, m) or (R, T, m) inputs (R records: their Hankel columns are stacked and
        detrended per record, VO&DM sec. 4.1 "multiple data sets").  y: (T, l) or (R, T, l)
        outputs.  i: block rows.
    """
    u, y = _records(u), _records(y)
    R, T, m = u.shape
    l = y.shape[-1]
    ok_u, ok_y = _channel_ok(u, y, detrend)
    ok = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(y)) & jnp.all(ok_u) & jnp.any(ok_y)
    if scale:
        # A constant channel keeps scale 1 (a flagged input, or an output that is allowed:
        # its rows of C and D come back zero).
        su = jnp.std(_detrend_records(u, detrend), axis=0)
        sy = jnp.std(_detrend_records(y, detrend), axis=0)
        su = jnp.where(ok_u, su, 1.0)
        sy = jnp.where(ok_y, sy, 1.0)
    else:
        su = jnp.ones((m,), u.dtype)
        sy = jnp.ones((l,), y.dtype)
    u = u / su
    y = y / sy
    j = T - 2 * i + 1
    hu = jnp.concatenate([_block_hankel(r, 2 * i, j) for r in u], axis=1)  # [Up; Uf]
    hy = jnp.concatenate([_block_hankel(r, 2 * i, j) for r in y], axis=1)  # [Yp; Yf]
    mi, li = m * i, l * i
    h = jnp.concatenate([hu[mi:], hu[:mi], hy[:li], hy[li:]], axis=0)
    # Detrending acts on the Hankel rows (a right projection, see the module docstring),
    # per record (one offset per record, projected out of that record's columns).
    h = _detrend_records(h.T.reshape(R, j, -1), detrend).T / math.sqrt(R * j)
    L = jnp.linalg.qr(h.T, mode="r").T
    c = 2 * mi + li
    L32 = L[c:, mi:c]  # = (Yf /_{Uf} Wp) Pi_{Uf-perp} in the L domain, (l i, (m + l) i)
    U, s = _svd(L32)  # LAPACK on the CPU; a batched Jacobi SVD on GPUs
    return _Factor(L, U, s, su, sy, ok)


def _observability(A: jax.Array, C: jax.Array, i: int) -> jax.Array:
    """Extended observability matrix [C; C A; ...; C A^{i-1}]: (l i, n)."""
    blocks = [C]
    for _ in range(i - 1):
        blocks.append(blocks[-1] @ A)
    return jnp.concatenate(blocks, axis=0)


def _bd_design(
    A: jax.Array, C: jax.Array, gam: jax.Array, gi: jax.Array, gmi: jax.Array, Q: jax.Array
) -> jax.Array:
    """Design matrix of the linear map [D; B] -> K(B, D) Q (row-major vec).

    VO&DM eq. 4.53 (p. 119): ``K = [[B, Gamma_{i-1}^+ H_{i-1}] - A Gamma_i^+ H_i;
    [D, 0] - C Gamma_i^+ H_i]`` with ``H_i`` the lower block-Toeplitz matrix of Markov
    parameters, block (r, c) = ``h_{r-c}``: ``h_0 = D = E_0 theta``,
    ``h_k = C A^{k-1} B = E_k theta`` for ``theta = [D; B]``, ``E_0 = [I_l, 0]``,
    ``E_k = [0, C A^{k-1}]``. For X with l-wide column blocks X_r, column block c of
    ``X H_i`` is ``sum_{r >= c} X_r E_{r-c} theta``, so ``K Q = sum_c N_c theta Q_c``
    (Q_c: block row c of Q) and the design matrix is ``sum_c kron(N_c, Q_c^T)``, the
    Kronecker form of VO&DM p. 125-126.

    Args:
      A: (n, n).  C: (l, n).  gam: Gamma_i (l i, n).  gi: Gamma_i^+ (n, l i).
      gmi: Gamma_{i-1}^+ (n, l (i-1)).  Q: Uf in the L domain (m i, m i).

    Returns:
      ((n + l) m i, (l + n) m).
    """
    n, l = A.shape[0], C.shape[0]
    i = gam.shape[0] // l
    m = Q.shape[0] // i
    eye_l, eye_n = jnp.eye(l, l + n, dtype=A.dtype), jnp.eye(n, l + n, l, dtype=A.dtype)
    E = jnp.concatenate(  # (i, l, l + n)
        [eye_l[None], jnp.pad(gam[: l * (i - 1)].reshape(i - 1, l, n), ((0, 0), (0, 0), (l, 0)))]
    )

    def w(X: jax.Array) -> jax.Array:
        """(p, l nb) -> (nb, p, l + n): block c is sum_{r >= c} X_r E_{r - c}."""
        nb = X.shape[1] // l
        lag = np.arange(nb)[:, None] - np.arange(nb)[None, :]  # (r, c)
        xr = X.reshape(X.shape[0], nb, l).transpose(1, 0, 2)  # (r, p, l)
        el = jnp.where((lag >= 0)[:, :, None, None], E[np.clip(lag, 0, None)], 0.0)
        return jnp.einsum("rpl,rclq->cpq", xr, el)

    top = -w(A @ gi)
    top = top.at[0].add(eye_n).at[1:].add(w(gmi))
    bot = -w(C @ gi)
    bot = bot.at[0].add(eye_l)
    N = jnp.concatenate([top, bot], axis=1)  # (i, n + l, l + n)
    Qc = Q.reshape(i, m, m * i)
    return jnp.einsum("cab,ckj->ajbk", N, Qc).reshape((n + l) * m * i, (l + n) * m)


def _realise(f: _Factor, n: int, i: int) -> tuple[jax.Array, ...]:
    """Steps 4-5: (A, B, C, D) of order n in scaled units from the factor."""
    m, l = f.u_scale.shape[0], f.y_scale.shape[0]
    L = f.L
    mi, li = m * i, l * i
    c = 2 * mi + li
    gam = f.U[:, :n] * jnp.sqrt(f.s[:n])[None, :]  # Gamma_i (l i, n)

    zi = L[c:, :c]  # Z_i = Yf / [Uf; Wp]                        (l i, c)
    zi1 = L[c + l :, : c + l]  # Z_{i+1} = Yf^- / [Uf; Wp; Y_{i|i}]  (l (i-1), c + l)
    yii = L[c : c + l, : c + l]  # Y_{i|i}                              (l, c + l)
    uf = L[:mi, : c + l]  # Uf                                          (m i, c + l)

    def lhs_rhs(gam: jax.Array) -> tuple[jax.Array, ...]:
        gi = _pinv(gam)  # Gamma_i^+          (n, l i)
        gmi = _pinv(gam[: l * (i - 1)])  # Gamma_{i-1}^+  (n, l (i-1))
        lhs = jnp.concatenate([gmi @ zi1, yii], axis=0)  # (n + l, c + l)
        x = jnp.pad(gi @ zi, ((0, 0), (0, l)))  # Gamma_i^+ Z_i   (n, c + l)
        return lhs, jnp.concatenate([x, uf], axis=0), gi, gmi  # rhs (n + m i, c + l)

    lhs, rhs, _, _ = lhs_rhs(gam)
    sol = _lstsq(rhs.T, lhs.T).T  # [A K1; C K2]   (n + l, n + m i)
    A, C = sol[:n, :n], sol[n:, :n]

    # Robust variant: Gamma_i from (A, C), then B, D from P = K(B, D) Uf.
    gam = _observability(A, C, i)
    lhs, rhs, gi, gmi = lhs_rhs(gam)
    P = (lhs - jnp.concatenate([A, C], axis=0) @ rhs[:n])[:, :mi]  # (n + l, m i)
    Q = L[:mi, :mi]  # Uf is zero beyond its first m i columns in the L domain
    design = _bd_design(A, C, gam, gi, gmi, Q)
    theta = _lstsq(design, P.ravel()[:, None]).reshape(n + l, m)
    D, B = theta[:l], theta[l:]
    return A, B, C, D


@functools.partial(jax.jit, static_argnames=("n", "i"))
def _finish(f: _Factor, n: int, i: int) -> tuple[jax.Array, ...]:
    """Realise order n, map back to physical units, NaN-out degenerate results.

    Returns A (n, n), B (n, m), C (l, n), D (l, m), singular values (l i,).
    """
    A, B, C, D = _realise(f, n, i)
    B = B / f.u_scale[None, :]
    C = f.y_scale[:, None] * C
    D = f.y_scale[:, None] * D / f.u_scale[None, :]
    ok = f.ok
    for x in (A, B, C, D):
        ok = ok & jnp.all(jnp.isfinite(x))
    return tuple(jnp.where(ok, x, jnp.nan) for x in (A, B, C, D, f.s))


def _model(f: _Factor, n: int, i: int, dt: float) -> StateSpace:
    """The `StateSpace` of order n (`_finish`) with sample time ``dt``."""
    A, B, C, D, s = _finish(f, n, i)
    return StateSpace(A, B, C, D, s, dt=dt)


def _choose_order(s: np.ndarray, max_order: int) -> int:
    """Largest log-gap rule on the singular values s (l i,); see ``select_order``."""
    s = np.asarray(s, dtype=np.float64)
    if not np.all(np.isfinite(s)) or s[0] <= 0:
        raise ValueError("singular values are not finite/positive: cannot select an order")
    logs = np.log(np.maximum(s / s[0], _SV_FLOOR_RTOL))
    gaps = logs[:max_order] - logs[1 : max_order + 1]  # gaps[k-1] = log(s_k / s_{k+1})
    return int(np.argmax(gaps)) + 1


def select_order(
    u: jax.Array,
    y: jax.Array,
    *,
    block_rows: int | None = None,
    max_order: int | None = None,
    detrend: Detrend = True,
    scale: bool = True,
    window: tuple[int, int] | None = None,
) -> int:
    """Choose the model order from the singular values of the weighted oblique projection.

    Rule: with ``s_1 >= s_2 >= ...`` the singular values of ``O_i Pi_{Uf-perp}``
    (``StateSpace.singular_values``), normalised by ``s_1`` and floored at 1e-14, the
    order is ``n = argmax_{1 <= k <= max_order} log(s_k / s_{k+1})``: the largest
    log-gap. (In VO&DM the order is the number of non-zero singular values for exact
    data, and is read off the spectrum by eye otherwise.) On noise-free data the gap to
    the numerical zeros is ~30 decades and the rule is exact; with noise it is a
    heuristic that can stop early when one mode dominates the spectrum (a near-unit-
    circle mode, say). No information criterion is applied. Look at
    ``singular_values`` when in doubt.

    Eager only: needs concrete data (the order fixes the shapes of the model).

    Args:
      u: (T, m) or (T,) inputs.  y: (T, l) or (T,) outputs.
      block_rows: Hankel block rows i; default ``default_block_rows(max_order)``.
      max_order: largest order considered; default ``DEFAULT_MAX_ORDER`` (10).
      detrend, scale, window: as in ``n4sid``.

    Returns:
      the order n, 1 <= n <= max_order.

    Raises:
      ValueError: traced inputs, record too short, NaN/inf, a constant input channel
        or all outputs constant.
    """
    if _is_traced(u, y):
        raise ValueError(
            "select_order needs concrete data (the order sets array shapes); call it "
            "outside jit/vmap/grad and pass the result as a static order"
        )
    u, y, i, max_order = _resolve_shapes(u, y, None, block_rows, max_order, window)
    _check_concrete(u, y, detrend)
    f = _factor(u, y, i, detrend, scale)
    return _choose_order(np.asarray(f.s), max_order)


def n4sid(
    u: jax.Array,
    y: jax.Array,
    order: int | None = None,
    *,
    block_rows: int | None = None,
    dt: float = 1.0,
    detrend: Detrend = True,
    scale: bool = True,
    max_order: int | None = None,
    window: tuple[int, int] | None = None,
) -> StateSpace:
    """Identify ``x(k+1) = A x + B u``, ``y = C x + D u`` by N4SID (robust variant).

    See the module docstring for the algorithm (VO&DM 1996, Fig. 4.8).

    Args:
      u: (T, m) inputs (or (T,) for m = 1), uniformly sampled.
      y: (T, l) outputs (or (T,) for l = 1), same samples.
      order: state dimension n (a static Python int). ``None`` selects it with
        ``select_order``, which needs concrete data: under ``jit``/``vmap``/``grad`` an
        int is required.
      block_rows: Hankel block rows i (static); default ``default_block_rows(max_order)``
        = ``max(2 * max_order, 4)``. Needs ``n <= l (i - 1)``.
      dt: sample time (s), stored in the result (static).
      detrend: ``True``/``"mean"``: remove constant offsets; ``"linear"``: offsets and
        linear trends; ``False``/``None``: none. Applied exactly, to the Hankel rows (see
        the module docstring).
      scale: normalise each channel by its standard deviation during identification;
        the returned model is in physical units (eigenvalues unaffected).
      max_order: largest order searched when ``order`` is None (default 10); with an
        ``order`` it defaults to ``order`` and only sets the default ``block_rows``.
      window: ``(start, stop)`` Python ints: identify from samples ``start:stop``.

    Returns:
      ``StateSpace`` with A (n, n), B (n, m), C (l, n), D (l, m), singular_values (l i,)
      and ``dt``. Under a transformation, degenerate data (NaN/inf, a constant input)
      give all-NaN fields: check ``is_valid``.

    Raises:
      ValueError: record shorter than ``min_samples(i, m, l)``, inconsistent sizes,
        ``order=None`` while traced; eagerly also NaN/inf data, a constant input
        channel or all outputs constant.
    """
    traced = _is_traced(u, y)
    if order is None and traced:
        raise ValueError(
            "n4sid(order=None) needs concrete data to choose the order (it sets array "
            "shapes); under jit/vmap/grad pass a static int order, e.g. from select_order "
            "called eagerly"
        )
    u, y, i, max_order = _resolve_shapes(u, y, order, block_rows, max_order, window)
    if not traced:
        _check_concrete(u, y, detrend)
    f = _factor(u, y, i, detrend, scale)
    if order is None:
        order = _choose_order(np.asarray(f.s), max_order)
    return _model(f, order, i, float(dt))


# --------------------------------------------------------------------------------------
# Several orders from one factorisation.


def n4sid_orders(
    u: jax.Array,
    y: jax.Array,
    orders: tuple[int, ...],
    *,
    block_rows: int | None = None,
    dt: float = 1.0,
    detrend: Detrend = True,
    scale: bool = True,
) -> list[StateSpace]:
    """``n4sid`` at each of the static ``orders`` from one LQ/SVD factorisation.

    Traceable (jit / vmap / grad): the orders are static, so the caller can score every
    candidate (`hphjax.analysis.sysid_metrics.prediction_error`) and select one with
    ``jnp.where``, which is how the batched identification chooses the order per cell
    (`hphjax.analysis.identification.identify_excited`).

    Args:
      u: (T, m) or (R, T, m) inputs.  y: (T, l) or (R, T, l) outputs.
      orders: candidate orders, each <= l (i - 1).
      block_rows, dt, detrend, scale: as in ``n4sid`` (block_rows default
        ``default_block_rows(max(orders))``).

    Returns:
      one ``StateSpace`` per order (NaN fields for degenerate data, see ``is_valid``).
    """
    orders = tuple(int(n) for n in orders)
    if not orders or min(orders) < 1:
        raise ValueError(f"orders must be positive ints, got {orders}")
    u, y, i, _ = _resolve_shapes(u, y, max(orders), block_rows, None, None)
    if not _is_traced(u, y):
        _check_concrete(u, y, detrend)
    f = _factor(u, y, i, detrend, scale)
    return [_model(f, n, i, float(dt)) for n in orders]
