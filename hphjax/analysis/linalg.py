"""Linear algebra of small matrices in batches, fast on every backend: the thin SVD (LAPACK on
the CPU, a batched one-sided Jacobi SVD elsewhere), eigenvalues and eigenvectors (XLA on the
CPU, one numpy host callback for the whole batch elsewhere) and QR least squares. Used by
N4SID (`hphjax.analysis.sysid`), the identification and the Floquet multipliers.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
import numpy.typing as npt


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

    def rnd(_: jax.Array, c: tuple[jax.Array, jax.Array, jax.Array],
            ) -> tuple[jax.Array, jax.Array, jax.Array]:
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

    def sweep(c: tuple[jax.Array, jax.Array, jax.Array, jax.Array],
              ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        X, J, _, k = c
        X, J, off = jax.lax.fori_loop(0, pe - 1, rnd, (X, J, jnp.zeros((), dt)),
                                      unroll=min(_JACOBI_UNROLL, pe - 1))
        return X, J, off, k + 1

    def more(c: tuple[jax.Array, jax.Array, jax.Array, jax.Array]) -> jax.Array:
        return (c[2] > tol) & (c[3] < _JACOBI_MAX_SWEEPS)

    X, J, _, k = jax.lax.while_loop(more, sweep, (X, J, jnp.asarray(jnp.inf, dt),
                                                  jnp.asarray(0)))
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
def _svd_jacobi_jvp(primals: tuple[jax.Array], tangents: tuple[jax.Array],
                    ) -> tuple[tuple[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]:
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
    def lapack(x: jax.Array) -> tuple[jax.Array, jax.Array]:
        u, s, _ = jnp.linalg.svd(x, full_matrices=False)
        return u, s

    if max(a.shape[-2:]) <= 32:
        return lapack(a)
    return jax.lax.platform_dependent(a, cpu=lapack, default=_svd_jacobi)


# --------------------------------------------------------------------------------------
# Eigenvalues of small real matrices, batched. On CUDA, XLA's eig is one cuSOLVER geev call
# per matrix in a loop over the batch (about 0.3 ms for a 3 x 3); one host call to numpy's
# batched LAPACK geev for the whole batch is about 100 times faster. The CPU keeps XLA's
# LAPACK call, so CPU results are those of ``jnp.linalg.eigvals`` / ``jnp.linalg.eig``.


def _host_eig(a: np.ndarray, vectors: bool) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """numpy's eig of a (..., n, n) real batch: w (..., n) complex (and V (..., n, n)).
    A matrix with a non-finite entry, or whose iteration does not converge, gives NaN."""
    a = np.asarray(a)
    n = a.shape[-1]
    flat = a.reshape(-1, n, n)
    cdt = np.result_type(a.dtype, np.complex64)
    w = np.full(flat.shape[:-1], np.nan, cdt)
    V = np.full(flat.shape, np.nan, cdt)
    good = np.flatnonzero(np.all(np.isfinite(flat), axis=(-2, -1)))

    def solve(x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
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


def _complex(dtype: npt.DTypeLike) -> np.dtype:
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
def _eigvals_host_jvp(primals: tuple[jax.Array], tangents: tuple[jax.Array],
                      ) -> tuple[jax.Array, jax.Array]:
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
