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
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Literal, NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

__all__ = [
    "DEFAULT_MAX_ORDER",
    "StateSpace",
    "default_block_rows",
    "is_valid",
    "min_samples",
    "n4sid",
    "n4sid_orders",
    "prediction_error",
    "select_order",
    "simulate",
]

DEFAULT_MAX_ORDER = 10
"""Largest order searched by ``select_order`` when ``max_order`` is not given."""

# A channel whose standard deviation (after detrending) is at most this fraction of its
# largest magnitude carries no excitation: for float64 data, a genuinely varying channel
# is orders of magnitude above it, and round-off of a constant one is ~1e-16.
_CONSTANT_RTOL = 1e-10

# Singular values below this fraction of the largest are numerical zeros: clipping them
# keeps the log-gap finite (the gap to a numerical zero is then ~ -log(1e-14) = 32).
_SV_FLOOR_RTOL = 1e-14

Detrend = bool | Literal["mean", "linear"] | None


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
# Checks and pre-processing.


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


# --------------------------------------------------------------------------------------
# The algorithm.


def _block_hankel(x: jax.Array, rows: int, cols: int) -> jax.Array:
    """Block Hankel matrix: x (T, k) -> (rows k, cols), block (r, c) = x[r + c]."""
    idx = np.arange(rows)[:, None] + np.arange(cols)[None, :]
    return jnp.transpose(x[idx], (0, 2, 1)).reshape(rows * x.shape[1], cols)


def _lstsq(a: jax.Array, b: jax.Array) -> jax.Array:
    """Full-column-rank least squares ``argmin ||a x - b||`` by QR. a (p, q), b (p, r)."""
    q, r = jnp.linalg.qr(a)
    return jsl.solve_triangular(r, q.T @ b, lower=False)


def _pinv(a: jax.Array) -> jax.Array:
    """Pseudo-inverse of a full-column-rank a (p, q) by QR: (q, p)."""
    q, r = jnp.linalg.qr(a)
    return jsl.solve_triangular(r, q.T, lower=False)


# --------------------------------------------------------------------------------------
# The SVD of L32: LAPACK on the CPU, a batched one-sided Jacobi SVD elsewhere.
#
# On CUDA, XLA's SVD of a matrix larger than 32 x 32 is one cuSOLVER gesvdj call per
# matrix, in a loop over the batch: about 2.6 ms for each 54 x 78 L32, so a map's 4,096
# cells spent 70 % of their time there (matrices of at most 32 x 32 go to one batched
# gesvdj call). The one-sided Jacobi SVD below is written in array operations, so a
# vmapped batch is one set of kernels per rotation round.

# Sweeps of the one-sided Jacobi SVD at most (it converges quadratically; about 6-10
# sweeps reach the tolerance for the 54 x 78 L32 in float64).
_JACOBI_MAX_SWEEPS = 30
# Rounds of a sweep unrolled in the compiled loop (``fori_loop(unroll=...)``).
_JACOBI_UNROLL = 1


def _jacobi_core(a: jax.Array) -> tuple[jax.Array, ...]:
    """One-sided (Hestenes) Jacobi SVD of a (p, q), p <= q: U (p, p), s (p,), W (q, p), sweeps.

    Demmel & Veselic (1992), "Jacobi's method is more accurate than QR", SIAM J. Matrix
    Anal. Appl. 13(4), sec. 4 (one-sided Jacobi); Golub & Van Loan, "Matrix Computations"
    (4th ed.), sec. 8.6.3 (one-sided Jacobi) and 8.5.5 (the parallel ordering). Applied to
    X = a^T (q, p): plane rotations on pairs of columns of X, accumulated in J (p, p),
    until every pair of columns of X J is orthogonal to the tolerance
    ``|x_i . x_j| <= sqrt(q) eps |x_i| |x_j|`` (LAPACK dgesvj's criterion). Then
    ``a^T J = W`` with orthogonal columns, the singular values are their norms and
    ``a = J diag(s) (W / s)^T``: J holds the left singular vectors of a.

    Each rotation diagonalises the 2 x 2 Gram matrix of its column pair (Rutishauser's
    formula, G&VL Alg. 8.5.1: zeta = (beta - alpha) / (2 gamma),
    t = sign(zeta) / (|zeta| + sqrt(1 + zeta^2))). A sweep visits every pair once in the
    round-robin ("circle") ordering: p / 2 disjoint pairs per round, p - 1 rounds (an odd p
    gets a zero column, which no rotation touches); after a full sweep the columns are back
    in their places. Sweeps repeat (a ``while_loop``, batched under ``vmap``) until a sweep
    finds every pair orthogonal, at most ``_JACOBI_MAX_SWEEPS``.

    Returns U, s sorted by s descending, W = a^T U (unnormalised right vectors, V s) and
    the number of sweeps run (an int32 scalar).
    """
    p, q = a.shape
    if p > q:
        raise ValueError(f"_svd_jacobi needs rows <= columns, got {a.shape}")
    dt = a.dtype
    pe = p + (p % 2)  # even number of columns
    h = pe // 2
    X = jnp.pad(a.T, ((0, 0), (0, pe - p)))  # (q, pe)
    J = jnp.eye(pe, dtype=dt)
    tol = math.sqrt(q) * float(jnp.finfo(dt).eps)

    def ring(top: jax.Array, bot: jax.Array) -> jax.Array:
        """The next round's pairs: position 0 stays, the others move one place round."""
        if h == 1:
            return jnp.concatenate([top, bot], axis=1)
        return jnp.concatenate([top[:, :1], bot[:, :1], top[:, 1:-1], bot[:, 1:], top[:, -1:]],
                               axis=1)

    def rnd(_, c):
        X, J, off = c
        xt, xb, jt, jb = X[:, :h], X[:, h:], J[:, :h], J[:, h:]
        al = jnp.sum(xt * xt, axis=0)
        be = jnp.sum(xb * xb, axis=0)
        ga = jnp.sum(xt * xb, axis=0)
        nrm = jnp.sqrt(al) * jnp.sqrt(be)
        rel = jnp.where(nrm > 0, jnp.abs(ga) / jnp.where(nrm > 0, nrm, 1.0), 0.0)
        rot = rel > tol
        zeta = (be - al) / (2.0 * jnp.where(rot, ga, 1.0))
        t = jnp.where(zeta >= 0, 1.0, -1.0) / (jnp.abs(zeta) + jnp.hypot(1.0, zeta))
        t = jnp.where(rot, t, 0.0)
        cs = 1.0 / jnp.sqrt(1.0 + t * t)
        sn = cs * t
        xt, xb = cs * xt - sn * xb, sn * xt + cs * xb
        jt, jb = cs * jt - sn * jb, sn * jt + cs * jb
        X, J = ring(xt, xb), ring(jt, jb)
        return X, J, jnp.maximum(off, jnp.max(rel))

    def sweep(c):
        X, J, _, k = c
        X, J, off = jax.lax.fori_loop(0, pe - 1, rnd, (X, J, jnp.zeros((), dt)),
                                      unroll=min(_JACOBI_UNROLL, pe - 1))
        return X, J, off, k + 1

    def more(c):
        return (c[2] > tol) & (c[3] < _JACOBI_MAX_SWEEPS)

    X, J, _, k = jax.lax.while_loop(more, sweep, (X, J, jnp.asarray(jnp.inf, dt), 0))
    X, J = X[:, :p], J[:p, :p]
    s = jnp.sqrt(jnp.sum(X * X, axis=0))
    order = jnp.argsort(-s)
    return J[:, order], s[order], X[:, order], k


@jax.custom_jvp
def _svd_jacobi(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``U, s`` of a (p, q), p <= q, by the one-sided Jacobi SVD (`_jacobi_core`): the
    first two outputs of ``jnp.linalg.svd(a, full_matrices=False)`` up to the signs of
    U's columns (and rotations within a repeated singular value). Differentiable: the
    derivative is the SVD's (the rule of ``jax.lax.linalg.svd``, real case)."""
    U, s, _, _ = _jacobi_core(a)
    return U, s


@_svd_jacobi.defjvp
def _svd_jacobi_jvp(primals, tangents):
    (a,), (da,) = primals, tangents
    U, s, W, _ = _jacobi_core(a)
    V = W / jnp.where(s > 0, s, 1.0)[None, :]  # right singular vectors (q, p)
    dS = U.T @ da @ V
    ds = jnp.diagonal(dS)
    sr = s[None, :]
    diff = (sr + sr.T) * (sr - sr.T)  # s_j^2 - s_i^2
    eye = jnp.eye(s.shape[0], dtype=s.dtype)
    F = 1.0 / (diff + eye) - eye
    dSS = sr * dS
    dU = U @ (F * (dSS + dSS.T))
    return (U, s), (dU, ds)


def _svd(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``U, s`` of a (p, q), p <= q (thin): ``jnp.linalg.svd`` (LAPACK) on the CPU, and on
    other platforms for matrices of at most 32 x 32 (XLA's CUDA lowering batches those in
    one gesvdj call); the batched one-sided Jacobi SVD (`_svd_jacobi`) for larger ones off
    the CPU."""
    def lapack(x):
        return tuple(jnp.linalg.svd(x, full_matrices=False)[:2])

    if max(a.shape[-2:]) <= 32:
        return lapack(a)
    return jax.lax.platform_dependent(a, cpu=lapack, default=_svd_jacobi)


# --------------------------------------------------------------------------------------
# Eigenvalues of small real matrices, batched. On CUDA, XLA's eig is one cuSOLVER geev call
# per matrix in a loop over the batch (about 0.3 ms for a 3 x 3); one host call to numpy's
# batched LAPACK geev for the whole batch is about 100 times faster. The CPU keeps XLA's
# LAPACK call, so CPU results are those of ``jnp.linalg.eigvals`` / ``jnp.linalg.eig``.


def _host_eig(a: np.ndarray, vectors: bool):
    """numpy's eig of a (..., n, n) real batch: w (..., n) complex (and V (..., n, n)).
    A matrix with a non-finite entry, or whose iteration does not converge, gives NaN."""
    a = np.asarray(a)
    n = a.shape[-1]
    flat = a.reshape(-1, n, n)
    cdt = np.result_type(a.dtype, np.complex64)
    w = np.full(flat.shape[:-1], np.nan, cdt)
    V = np.full(flat.shape, np.nan, cdt)
    good = np.flatnonzero(np.all(np.isfinite(flat), axis=(-2, -1)))

    def solve(x):
        return np.linalg.eig(x) if vectors else (np.linalg.eigvals(x), None)

    try:
        wg, Vg = solve(flat[good])
        w[good] = wg
        if vectors:
            V[good] = Vg
    except np.linalg.LinAlgError:  # one matrix did not converge: the others one by one
        for k in good:
            try:
                wk, Vk = solve(flat[k])
            except np.linalg.LinAlgError:
                continue
            w[k] = wk
            if vectors:
                V[k] = Vk
    w = w.reshape(a.shape[:-1])
    return (w, V.reshape(a.shape).astype(cdt)) if vectors else w


def _complex(dtype) -> np.dtype:
    return np.result_type(dtype, np.complex64)


def _eig_host(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(w, V) of a (..., n, n) by one host callback for the whole batch (not
    differentiable)."""
    c = _complex(a.dtype)
    shapes = (jax.ShapeDtypeStruct(a.shape[:-1], c), jax.ShapeDtypeStruct(a.shape, c))
    return jax.pure_callback(functools.partial(_host_eig, vectors=True), shapes, a,
                             vmap_method="expand_dims")


@jax.custom_jvp
def _eigvals_host(a: jax.Array) -> jax.Array:
    """Eigenvalues of a (..., n, n) by one host callback for the whole batch."""
    shape = jax.ShapeDtypeStruct(a.shape[:-1], _complex(a.dtype))
    return jax.pure_callback(functools.partial(_host_eig, vectors=False), shape, a,
                             vmap_method="expand_dims")


@_eigvals_host.defjvp
def _eigvals_host_jvp(primals, tangents):
    """dw = diag(V^-1 dA V), the derivative rule of ``jnp.linalg.eigvals``."""
    (a,), (da,) = primals, tangents
    w, V = _eig_host(a)
    dw = jnp.diagonal(jnp.linalg.solve(V, da.astype(V.dtype) @ V), axis1=-2, axis2=-1)
    return w, dw


def eigvals(a: jax.Array) -> jax.Array:
    """Eigenvalues of real a (..., n, n) -> (..., n) complex, as ``jnp.linalg.eigvals``:
    XLA's LAPACK call on the CPU, one numpy host callback for the whole batch elsewhere
    (same derivative rule; a non-finite matrix gives NaN there). jit / vmap / grad."""
    return jax.lax.platform_dependent(a, cpu=jnp.linalg.eigvals, default=_eigvals_host)


def eig(a: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(w, V) of real a (..., n, n), as ``jnp.linalg.eig``: XLA's LAPACK call on the CPU,
    one numpy host callback for the whole batch elsewhere (not differentiable there)."""
    return jax.lax.platform_dependent(a, cpu=lambda x: tuple(jnp.linalg.eig(x)),
                                      default=_eig_host)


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
    return StateSpace(*_finish(f, order, i), dt=float(dt))


# --------------------------------------------------------------------------------------
# Several orders from one factorisation, simulation and held-out prediction error.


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
    candidate (`prediction_error`) and select one with ``jnp.where``, which is how the
    batched identification chooses the order per cell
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
    return [StateSpace(*_finish(f, n, i), dt=float(dt)) for n in orders]


def simulate(ss: StateSpace, u: jax.Array, x0: jax.Array | None = None) -> jax.Array:
    """Response of ``ss`` to inputs u (T, m) from x0 (n,) (default 0): y (T, l). Pure."""
    x0 = jnp.zeros(ss.A.shape[-1], ss.A.dtype) if x0 is None else x0

    def step(x, uk):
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

    def obs(P, _):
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
