"""Tests for the one-sided Jacobi SVD that ``hphjax.analysis.sysid`` uses for L32 off the CPU.

On the CPU ``linalg._svd`` is LAPACK's; these tests call the Jacobi function directly and
compare it with LAPACK (numpy) on random matrices and on the L32 blocks of the thesis
identification's shape (9 outputs, 4 inputs, 6 block rows: 54 x 78), from noise-free data
of an order-3 system (rank-deficient: three singular values, the rest round-off) and from
noisy data. Singular vectors are compared as subspaces (the signs are arbitrary).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hphjax.analysis import linalg, sysid

M, L, I_ROWS, N = 4, 9, 6, 3  # inputs, outputs, block rows, order: L32 is 54 x 78


def _sin_angle(U1: np.ndarray, U2_perp: np.ndarray) -> float:
    """Largest sine of the principal angles between span(U1) and span(U2), given an
    orthonormal basis U2_perp of span(U2)'s complement: ||U2_perp^T U1||_2."""
    return float(np.linalg.svd(U2_perp.T @ U1, compute_uv=False)[0])


def _system(seed: int):
    """A stable random order-N system with M inputs and L outputs."""
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.normal(size=(N, N)))[0]
    A = Q @ np.diag([0.95, 0.8, -0.6]) @ Q.T
    return A, rng.normal(size=(N, M)), rng.normal(size=(L, N)), rng.normal(size=(L, M)), rng


def _factor(noise: float, seed: int = 0) -> sysid._Factor:
    """The LAPACK factorisation of a 600-sample record of `_system` (float64)."""
    A, B, C, D, rng = _system(seed)
    u = rng.normal(size=(600, M))
    x = np.zeros(N)
    y = np.empty((600, L))
    for k in range(600):
        y[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    y = y + noise * y.std(axis=0) * rng.normal(size=y.shape)
    return sysid._factor(jnp.asarray(u), jnp.asarray(y), I_ROWS, True, True)


def _l32(f: sysid._Factor) -> np.ndarray:
    mi, li = M * I_ROWS, L * I_ROWS
    c = 2 * mi + li
    return np.asarray(f.L)[c:, mi:c]


@pytest.fixture(scope="module")
def jacobi():
    return jax.jit(jax.vmap(linalg._jacobi_core))


@pytest.mark.parametrize("shape", [(54, 78), (7, 12), (1, 3)])
def test_random_matrices_match_lapack(jacobi, shape):
    a = np.random.default_rng(list(shape)).normal(size=(3, *shape))
    U, s, W, sweeps = (np.asarray(x) for x in jacobi(jnp.asarray(a)))
    Ul, sl, _ = np.linalg.svd(a, full_matrices=False)
    assert np.all(sweeps < linalg._JACOBI_MAX_SWEEPS)  # converged
    assert np.abs(s - sl).max() <= 1e-13 * sl.max()
    assert np.all(np.diff(s, axis=-1) <= 0)
    p = shape[0]
    assert np.abs(np.swapaxes(U, 1, 2) @ U - np.eye(p)).max() < 1e-13
    # a = U diag(s) V^T with V = W / s
    assert np.abs(U @ np.swapaxes(W, 1, 2) - a).max() < 1e-13 * sl.max()
    for k in range(3):  # each singular vector (distinct values): the same line as LAPACK's
        assert np.abs(np.abs(np.sum(U[k] * Ul[k], axis=0)) - 1).max() < 1e-10


def test_rank_deficient_l32_singular_values_and_subspace(jacobi):
    a = _l32(_factor(noise=0.0))
    U, s, _, sweeps = (np.asarray(x)[0] for x in jacobi(jnp.asarray(a[None])))
    Ul, sl, _ = np.linalg.svd(a, full_matrices=False)
    assert sl[N] < 1e-12 * sl[0]  # rank N: the rest is round-off
    assert sweeps < linalg._JACOBI_MAX_SWEEPS
    assert np.abs(s[:N] - sl[:N]).max() <= 1e-13 * sl[0]
    assert np.abs(s[N:] - sl[N:]).max() <= 1e-13 * sl[0]  # the round-off part: absolute
    assert _sin_angle(U[:, :N], Ul[:, N:]) < 1e-12
    # the order rule sees the same gap
    assert sysid._choose_order(s, 10) == sysid._choose_order(sl, 10) == N


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_identification_through_jacobi_matches_lapack(noise):
    """The realised model's eigenvalues from the Jacobi U, s equal LAPACK's."""
    f = _factor(noise)
    U, s = jax.jit(linalg._svd_jacobi)(jnp.asarray(_l32(f)))
    ref = np.sort_complex(np.linalg.eigvals(np.asarray(sysid._finish(f, N, I_ROWS)[0])))
    fj = f._replace(U=U, s=s)
    got = np.sort_complex(np.linalg.eigvals(np.asarray(sysid._finish(fj, N, I_ROWS)[0])))
    assert np.abs(got - ref).max() < 1e-10


def test_gradient_matches_lapack_svd():
    """The custom JVP equals JAX's SVD derivative (sign-invariant functions of U, s)."""
    a = jnp.asarray(np.random.default_rng(1).normal(size=(5, 8)))
    w = jnp.asarray(np.random.default_rng(2).normal(size=(5, 5)))

    def fn(svd):
        def f(x):
            U, s = svd(x)
            P = U[:, :3] @ U[:, :3].T  # projector onto the leading subspace
            return jnp.sum(s ** 1.5) + jnp.sum(w * P)
        return f

    lap = fn(lambda x: tuple(jnp.linalg.svd(x, full_matrices=False)[:2]))
    jac = fn(linalg._svd_jacobi)
    (v_lap, g_lap), (v_jac, g_jac) = (jax.jit(jax.value_and_grad(f))(a) for f in (lap, jac))
    assert abs(float(v_jac) - float(v_lap)) < 1e-12
    assert float(jnp.abs(g_jac - g_lap).max()) < 1e-10 * float(jnp.abs(g_lap).max())


def test_cpu_dispatch_is_lapack():
    """On the CPU, ``linalg._svd`` is LAPACK's SVD, bit for bit (jit and vmap)."""
    a = jnp.asarray(np.random.default_rng(3).normal(size=(4, 54, 78)))
    U, s = jax.jit(jax.vmap(linalg._svd))(a)
    Ul, sl, _ = jax.jit(jax.vmap(lambda x: jnp.linalg.svd(x, full_matrices=False)))(a)
    assert np.array_equal(np.asarray(U), np.asarray(Ul))
    assert np.array_equal(np.asarray(s), np.asarray(sl))
