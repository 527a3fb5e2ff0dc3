"""Tests for hphjax.analysis.sysid: N4SID on known random MIMO systems, against nfoursid, vmap,
grad.

Reference systems are built in modal form with eigenvalues placed explicitly (real ones
and complex pairs), every mode's input and output directions normalised to unit length,
and a random similarity transform of condition number <= e; inputs are white Gaussian.
Eigenvalue sets are compared after an optimal one-to-one assignment
(``scipy.optimize.linear_sum_assignment`` on |z_true - z_est|), the error being the
largest matched distance.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.stats import ortho_group

from hphjax.analysis import stability
from hphjax.analysis.sysid import StateSpace, is_valid, min_samples, n4sid, select_order

M, L = 2, 3  # inputs, outputs
T = 1500  # samples per record
BLOCK_ROWS = 10  # one Hankel size for every order 2..8 (l (i - 1) = 27 >= 8)
ORDERS = list(range(2, 9))
NOISE = 0.01  # output noise std as a fraction of each channel's std
KIND_ID = {"stable": 0, "unstable": 1, "weakly_unstable": 2}
# Strongly unstable records (|z| up to 1.05) grow by 1.05^T: identify from a short window
# of a longer record, which also starts from a non-zero state.
UNSTABLE_T, UNSTABLE_WINDOW = 400, (100, 300)

# Tolerances (max matched |z_true - z_est|). Measured with these generators on the test
# seeds (seed 0) and on a sweep of 6 seeds x 7 orders per kind before being set:
# - noise-free: exact in exact arithmetic. Measured max 3.8e-15 (stable) and 8.8e-11
#   (strongly unstable, short window) over the sweep; 1e-8 leaves room for round-off
#   amplified by eigenvalue conditioning. The order is recovered in all 84 sweep cases.
NOISE_FREE_TOL = 1e-8
# - 1% output noise, stable, T = 1500: the error is statistical (it falls roughly as
#   1/sqrt(T), checked to T = 24000) and largest for fast or closely spaced modes.
#   Measured max 1.2e-2 on the test seeds (order 7), 2.6e-2 over the sweep. nfoursid's
#   errors on the same data are of the same size.
NOISY_TOL = 5e-2
# - weakly unstable (|z| 1.0003..1.0007, growth <= 3x over the record), 1% noise: the
#   unstable mode, which decides stability, is measured to <= 8.5e-6 on the test seeds
#   and 1.2e-5 over the sweep. The other modes are not checked: the near-unit-circle
#   mode dominates the output std that the noise is scaled to, so their SNR is lower
#   (errors to 0.2 in the sweep, the same for nfoursid).
UNSTABLE_MODE_NOISY_TOL = 1e-4


def _eigenvalues(rng: np.random.Generator, n: int, kind: str, sep: float = 0.15) -> np.ndarray:
    """n eigenvalues: random real ones and pairs, |z| in 0.3..0.95, pairwise >= sep apart.

    'unstable' moves the first mode (real or pair) to |z| in 1.01..1.05,
    'weakly_unstable' to 1.0003..1.0007.
    """
    while True:
        npairs = int(rng.integers(0, n // 2 + 1))
        z = []
        for _ in range(npairs):
            r, th = rng.uniform(0.3, 0.95), rng.uniform(0.15, 2.8)
            z += [r * np.exp(1j * th), r * np.exp(-1j * th)]
        for _ in range(n - 2 * npairs):
            z.append(rng.uniform(0.3, 0.95) * (-1.0 if rng.uniform() < 0.25 else 1.0))
        z = np.array(z, complex)
        if kind != "stable":
            lo, hi = (1.01, 1.05) if kind == "unstable" else (1.0003, 1.0007)
            z[0] *= rng.uniform(lo, hi) / abs(z[0])
            if npairs:
                z[1] = np.conj(z[0])
        gaps = np.abs(z[:, None] - z[None, :]) + 10.0 * np.eye(n)
        if gaps.min() > sep:
            return z


def _random_system(n: int, kind: str, seed: int = 0):
    """(z (n,), A (n, n), B (n, M), C (L, n), D (L, M), rng) for a seeded random system."""
    rng = np.random.default_rng([n, KIND_ID[kind], seed])
    z = _eigenvalues(rng, n, kind)
    lam = np.zeros((n, n))
    bm, cm = rng.normal(size=(n, M)), rng.normal(size=(L, n))
    k = 0
    for p in z[z.imag > 1e-12]:
        lam[k : k + 2, k : k + 2] = [[p.real, -p.imag], [p.imag, p.real]]
        bm[k : k + 2] /= np.linalg.norm(bm[k : k + 2])
        cm[:, k : k + 2] /= np.linalg.norm(cm[:, k : k + 2])
        k += 2
    for r in z[np.abs(z.imag) <= 1e-12].real:
        lam[k, k] = r
        bm[k] /= np.linalg.norm(bm[k])
        cm[:, k] /= np.linalg.norm(cm[:, k])
        k += 1
    tr = ortho_group.rvs(n, random_state=rng) @ np.diag(np.exp(rng.uniform(-0.5, 0.5, n)))
    tr = tr @ ortho_group.rvs(n, random_state=rng)
    ti = np.linalg.inv(tr)
    return z, tr @ lam @ ti, tr @ bm, cm @ ti, 0.5 * rng.normal(size=(L, M)), rng


def _simulate(A, B, C, D, u: np.ndarray) -> np.ndarray:
    """y (T, L) of x+ = A x + B u, y = C x + D u from x = 0; u (T, M)."""
    x = np.zeros(A.shape[0])
    y = np.empty((u.shape[0], C.shape[0]))
    for k, uk in enumerate(u):
        y[k] = C @ x + D @ uk
        x = A @ x + B @ uk
    return y


def _record(n: int, kind: str, noise: float = 0.0, length: int = T, seed: int = 0):
    """(z, u, y, (A, B, C, D)) for a seeded system excited by white noise."""
    z, A, B, C, D, rng = _random_system(n, kind, seed)
    u = rng.normal(size=(length, M))
    y = _simulate(A, B, C, D, u)
    y = y + noise * y.std(axis=0) * rng.normal(size=y.shape)
    return z, u, y, (A, B, C, D)


def _match(z_true: np.ndarray, z_est: np.ndarray) -> tuple[np.ndarray, float]:
    """z_est reordered to z_true by optimal assignment, and the largest distance."""
    cost = np.abs(z_true[:, None] - z_est[None, :])
    rows, cols = linear_sum_assignment(cost)
    est = np.empty_like(z_true)
    est[rows] = z_est[cols]
    return est, float(cost[rows, cols].max())


def _eig(ss: StateSpace) -> np.ndarray:
    return np.linalg.eigvals(np.asarray(ss.A))


def _markov(A, B, C, D, k: int = 6) -> np.ndarray:
    """Markov parameters [D, C B, C A B, ...] (k, L, M): basis-independent."""
    out, ab = [np.asarray(D)], np.asarray(B)
    for _ in range(k - 1):
        out.append(np.asarray(C) @ ab)
        ab = np.asarray(A) @ ab
    return np.stack(out)


@pytest.fixture(scope="module")
def jit_order4():
    """n4sid(order=4) jitted once for the module (T = 1500 records)."""
    return jax.jit(functools.partial(n4sid, order=4, block_rows=BLOCK_ROWS))


# --------------------------------------------------------------------------------------
# Accuracy on known systems.


@pytest.mark.parametrize("kind", ["stable", "unstable"])
@pytest.mark.parametrize("order", ORDERS)
def test_noise_free_order_selection_and_eigenvalues(order, kind):
    """order=None: the order is chosen from the data, then the eigenvalues are exact."""
    if kind == "stable":
        z, u, y, _ = _record(order, kind)
        window = None
    else:
        z, u, y, _ = _record(order, kind, length=UNSTABLE_T)
        window = UNSTABLE_WINDOW
        assert np.abs(z).max() > 1.01
    ss = n4sid(u, y, block_rows=BLOCK_ROWS, window=window)
    assert ss.order == order, f"selected order {ss.order}, true {order}"
    _, err = _match(z, _eig(ss))
    assert err < NOISE_FREE_TOL, f"order {order}: max eigenvalue error {err:.2e}"


@pytest.mark.parametrize("order", ORDERS)
def test_noisy_stable_eigenvalues(order):
    z, u, y, _ = _record(order, "stable", noise=NOISE)
    _, err = _match(z, _eig(n4sid(u, y, order, block_rows=BLOCK_ROWS)))
    assert err < NOISY_TOL, f"order {order}: max eigenvalue error {err:.2e}"


@pytest.mark.parametrize("order", ORDERS)
def test_noisy_weakly_unstable_mode(order):
    z, u, y, _ = _record(order, "weakly_unstable", noise=NOISE)
    ss = n4sid(u, y, order, block_rows=BLOCK_ROWS)
    est, _ = _match(z, _eig(ss))
    unstable = np.abs(z) > 1.0
    err = np.abs(est[unstable] - z[unstable]).max()
    assert err < UNSTABLE_MODE_NOISY_TOL, f"order {order}: unstable-mode error {err:.2e}"
    assert not bool(stability.is_stable(ss.A))


def test_select_order_is_the_rule_n4sid_uses():
    _, u, y, _ = _record(5, "stable", noise=NOISE)
    n = select_order(u, y, block_rows=BLOCK_ROWS)
    ss = n4sid(u, y, block_rows=BLOCK_ROWS)
    assert n == ss.order == 5
    s = np.asarray(ss.singular_values)
    assert s.shape == (L * BLOCK_ROWS,) and np.all(np.diff(s) <= 0)
    assert np.argmax(np.log(s[:10]) - np.log(s[1:11])) + 1 == n  # the largest log-gap


# Markov parameters C A^k B, D of a noise-free fit, relative to each entry's largest
# magnitude: measured 2e-15 (scale=True) and 1.5e-13 (scale=False, 1e9 spread of channel
# magnitudes); 1e-8 as for the eigenvalues.
MARKOV_RTOL = 1e-8


def test_physical_units_and_scaling():
    """Channels of very different magnitude: the model comes back in physical units."""
    z, u, y, true = _record(4, "stable")
    su, sy = np.array([1e3, 1e-2]), np.array([1e-3, 1.0, 1e4])
    u, y = u * su, y * sy
    A, B, C, D = true
    want = _markov(A, B / su[None, :], sy[:, None] * C, sy[:, None] * D / su[None, :])
    for scale in (True, False):
        ss = n4sid(u, y, 4, block_rows=BLOCK_ROWS, scale=scale)
        got = _markov(ss.A, ss.B, ss.C, ss.D)
        # relative to each (output, input) entry's own magnitude
        rel = np.abs(got - want) / (np.abs(want).max(axis=0, keepdims=True))
        assert rel.max() < MARKOV_RTOL, f"scale={scale}: Markov parameters off by {rel.max():.2e}"
        assert _match(z, _eig(ss))[1] < NOISE_FREE_TOL


def test_detrend_removes_offsets_and_ramps_exactly():
    """Offsets and ramps are projected out of the Hankel rows, so the fit stays exact."""
    z, u, y, _ = _record(4, "stable")
    offset = np.array([5.0, -3.0, 100.0])
    ss = n4sid(u + 2.0, y + offset, 4, block_rows=BLOCK_ROWS)
    assert _match(z, _eig(ss))[1] < NOISE_FREE_TOL
    ramp = np.linspace(0.0, 1.0, T)[:, None] * np.array([[4.0, -2.0, 7.0]])
    ss = n4sid(u, y + offset + ramp, 4, block_rows=BLOCK_ROWS, detrend="linear")
    assert _match(z, _eig(ss))[1] < NOISE_FREE_TOL
    # Without detrending, the offset is one more (constant) state: z = 1.
    assert select_order(u, y + offset, block_rows=BLOCK_ROWS, detrend=False) == 5


# --------------------------------------------------------------------------------------
# Against the independent nfoursid package (PO-MOESP, Verhaegen & Verdult 2007).

# nfoursid's state-sequence least squares and ours differ in how noise enters, so with
# noise they agree only within both errors: NOISY_TOL each, hence 2 * NOISY_TOL apart.
# Measured (order 6, seed 1): noise-free both ~1e-15 from the truth and from each other;
# 1% noise: 5.7e-4 (ours), 5.7e-4 (nfoursid), 1.1e-3 between them.
NFOURSID_NOISY_AGREEMENT = 2 * NOISY_TOL


def _nfoursid_eigenvalues(u: np.ndarray, y: np.ndarray, order: int) -> np.ndarray:
    import pandas as pd  # nfoursid's own dependency
    from nfoursid import nfoursid  # test-only dependency (pyproject [test])

    ucols, ycols = [f"u{k}" for k in range(M)], [f"y{k}" for k in range(L)]
    frame = pd.DataFrame(np.hstack([u, y]), columns=ucols + ycols)
    model = nfoursid.NFourSID(frame, output_columns=ycols, input_columns=ucols,
                              num_block_rows=BLOCK_ROWS)
    model.subspace_identification()
    ss, _ = model.system_identification(rank=order)
    return np.linalg.eigvals(ss.a)


@pytest.mark.parametrize("noise", [0.0, NOISE])
def test_agrees_with_nfoursid(noise):
    order = 6
    z, u, y, _ = _record(order, "stable", noise=noise, seed=1)
    ours = _eig(n4sid(u, y, order, block_rows=BLOCK_ROWS))
    theirs = _nfoursid_eigenvalues(u, y, order)
    tol = NOISE_FREE_TOL if noise == 0 else NOISY_TOL
    agree = NOISE_FREE_TOL if noise == 0 else NFOURSID_NOISY_AGREEMENT
    assert _match(z, ours)[1] < tol
    assert _match(z, theirs)[1] < tol
    assert _match(ours, theirs)[1] < agree


# --------------------------------------------------------------------------------------
# Transformations: vmap, jit, grad.

VMAP_BATCH, VMAP_ORDER, VMAP_T, VMAP_BLOCK_ROWS = 256, 3, 300, 6
# Batched and single LAPACK calls run the same algorithm; only summation order may differ.
VMAP_TOL = 1e-9


def test_statespace_is_a_pytree_with_static_dt():
    ss = StateSpace(*(jnp.zeros((2, 2)),) * 4, jnp.ones(3), dt=0.05)
    leaves, treedef = jax.tree_util.tree_flatten(ss)
    assert len(leaves) == 5
    back = jax.jit(lambda s: jax.tree_util.tree_map(lambda x: x + 1, s))(ss)
    assert back.dt == 0.05 and float(back.A[0, 0]) == 1.0
    assert jax.tree_util.tree_structure(back) == treedef


def _batch_records(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """VMAP_BATCH random stable order-3 systems with 1% noise: u (B, T, M), y (B, T, L)."""
    systems = [_random_system(VMAP_ORDER, "stable", seed * 10_000 + b) for b in range(VMAP_BATCH)]
    A = np.stack([s[1] for s in systems])
    B = np.stack([s[2] for s in systems])
    C = np.stack([s[3] for s in systems])
    D = np.stack([s[4] for s in systems])
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(VMAP_BATCH, VMAP_T, M))
    x = np.zeros((VMAP_BATCH, VMAP_ORDER))
    y = np.empty((VMAP_BATCH, VMAP_T, L))
    for k in range(VMAP_T):
        y[:, k] = np.einsum("bln,bn->bl", C, x) + np.einsum("blm,bm->bl", D, u[:, k])
        x = np.einsum("bij,bj->bi", A, x) + np.einsum("bnm,bm->bn", B, u[:, k])
    y = y + NOISE * y.std(axis=1, keepdims=True) * rng.normal(size=y.shape)
    return u, y


def test_vmap_compiles_once_matches_single_and_isolates_bad_records():
    ident = functools.partial(n4sid, order=VMAP_ORDER, block_rows=VMAP_BLOCK_ROWS)
    batched, single = jax.jit(jax.vmap(ident)), jax.jit(ident)
    u, y = _batch_records(0)
    out = batched(u, y)
    assert batched._cache_size() == 1
    assert out.A.shape == (VMAP_BATCH, VMAP_ORDER, VMAP_ORDER) and out.dt == 1.0
    assert bool(jnp.all(is_valid(out)))
    for b in range(0, VMAP_BATCH, 32):  # a subset through the single-record function
        one = single(u[b], y[b])
        _, err = _match(_eig(one), np.linalg.eigvals(np.asarray(out.A[b])))
        assert err < VMAP_TOL
        got = _markov(out.A[b], out.B[b], out.C[b], out.D[b])
        want = _markov(one.A, one.B, one.C, one.D)
        assert np.abs(got - want).max() < VMAP_TOL * np.abs(want).max()
    assert single._cache_size() == 1

    # A second batch of the same shape, with two degenerate records: no recompile, the
    # two are flagged, and the others are untouched.
    y[7, 50, 1] = np.nan
    u[9, :, 0] = 1.5  # constant input channel
    bad = batched(u, y)
    assert batched._cache_size() == 1, "second batch of the same shape recompiled"
    ok = np.asarray(is_valid(bad))
    assert ok.shape == (VMAP_BATCH,)
    assert not ok[7] and not ok[9] and ok.sum() == VMAP_BATCH - 2
    np.testing.assert_allclose(np.asarray(bad.A)[ok], np.asarray(out.A)[ok], rtol=VMAP_TOL)


GRAD_ORDER, GRAD_T, GRAD_BLOCK_ROWS = 4, 500, 6
# Central differences with h = 1e-5 on a smooth function: truncation ~h^2, round-off
# ~1e-16 / h. Measured: rho = 0.90005, d rho/dp = 0.9992205643 (grad) vs 0.9992205643
# (FD), relative error 4.2e-11; the required bar is 1e-3.
GRAD_RTOL = 1e-3
GRAD_FD_STEP = 1e-5


def _identified_radius():
    """f(p): spectral radius of the model identified from data y(p).

    p is the radius of the dominant complex pair p exp(+-0.6j) of a 4th-order system
    (the other modes are 0.6 and -0.4); the data are simulated in JAX with fixed inputs
    and fixed 1% output noise (full-rank Hankel data, so the QR/SVD derivatives exist).
    """
    rng = np.random.default_rng(42)
    q = ortho_group.rvs(GRAD_ORDER, random_state=rng)
    B = jnp.asarray(rng.normal(size=(GRAD_ORDER, M)))
    C = jnp.asarray(rng.normal(size=(L, GRAD_ORDER)))
    D = jnp.asarray(0.5 * rng.normal(size=(L, M)))
    u = jnp.asarray(rng.normal(size=(GRAD_T, M)))
    noise = jnp.asarray(0.01 * rng.normal(size=(GRAD_T, L)))
    c, s = np.cos(0.6), np.sin(0.6)

    def f(p: jax.Array) -> jax.Array:
        rot = jnp.array([[c, -s], [s, c]])
        lam = jax.scipy.linalg.block_diag(p * rot, jnp.diag(jnp.array([0.6, -0.4])))
        A = q @ lam @ q.T

        def step(x, uk):
            return A @ x + B @ uk, C @ x + D @ uk

        _, y = jax.lax.scan(step, jnp.zeros(GRAD_ORDER), u)
        ss = n4sid(u, y + noise, GRAD_ORDER, block_rows=GRAD_BLOCK_ROWS)
        return stability.spectral_radius(ss.A)

    return f


def test_grad_of_identified_spectral_radius_matches_fd():
    value_and_grad = jax.jit(jax.value_and_grad(_identified_radius()))
    p = 0.9
    rho, g = (float(x) for x in value_and_grad(p))
    hi, lo = (float(value_and_grad(p + d)[0]) for d in (GRAD_FD_STEP, -GRAD_FD_STEP))
    fd = (hi - lo) / (2 * GRAD_FD_STEP)
    assert abs(rho - p) < 1e-2  # the identified radius is close to the true one
    assert np.isfinite(g) and abs(g - 1.0) < 1e-1  # d rho / d p is ~1 for the true model
    rel = abs(g - fd) / abs(fd)
    assert rel < GRAD_RTOL, f"grad {g} vs FD {fd}: rel {rel:.1e}"


# --------------------------------------------------------------------------------------
# Degenerate inputs.


def test_too_short_record_raises_with_minimum():
    _, u, y, _ = _record(4, "stable")
    need = min_samples(BLOCK_ROWS, M, L)
    assert need == 2 * BLOCK_ROWS * (M + L) + 2 * BLOCK_ROWS - 1
    with pytest.raises(ValueError, match=rf"too short.*block_rows={BLOCK_ROWS}.*{need}"):
        n4sid(u[: need - 1], y[: need - 1], 4, block_rows=BLOCK_ROWS)
    with pytest.raises(ValueError, match="too short"):  # a shape error: raises under jit
        jax.jit(functools.partial(n4sid, order=4, block_rows=BLOCK_ROWS))(u[:50], y[:50])
    n4sid(u[:need], y[:need], 4, block_rows=BLOCK_ROWS)  # the minimum itself is accepted


def test_order_beyond_block_rows_raises():
    _, u, y, _ = _record(4, "stable")
    with pytest.raises(ValueError, match="block_rows"):
        n4sid(u, y, 7, block_rows=3)  # l (i - 1) = 6 < 7


def test_constant_input_raises_eagerly_and_flags_under_jit(jit_order4):
    _, u, y, _ = _record(4, "stable")
    u[:, 1] = 0.7
    with pytest.raises(ValueError, match=r"input channel 1 \(u\[:, 1\]\) is constant"):
        n4sid(u, y, 4, block_rows=BLOCK_ROWS)
    ss = jit_order4(u, y)
    assert not bool(is_valid(ss))
    assert np.all(np.isnan(np.asarray(ss.A)))


def test_constant_output_is_allowed_and_all_constant_raises(jit_order4):
    """A constant output carries nothing: its C and D rows come back zero."""
    z, u, y, _ = _record(4, "stable")
    y[:, 2] = 0.7
    for ss in (n4sid(u, y, 4, block_rows=BLOCK_ROWS), jit_order4(u, y)):
        assert bool(is_valid(ss))
        assert _match(z, _eig(ss))[1] < NOISE_FREE_TOL
        assert np.abs(np.asarray(ss.C)[2]).max() < MARKOV_RTOL
        assert np.abs(np.asarray(ss.D)[2]).max() < MARKOV_RTOL
    y[:] = 1.0
    with pytest.raises(ValueError, match="every output channel is constant"):
        n4sid(u, y, 4, block_rows=BLOCK_ROWS)
    assert not bool(is_valid(jit_order4(u, y)))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nonfinite_data_raises_eagerly_and_gives_nan_under_jit(bad, jit_order4):
    _, u, y, _ = _record(4, "stable")
    y[123, 0] = bad
    with pytest.raises(ValueError, match=r"y contains NaN/inf.*y\[123, 0\]"):
        n4sid(u, y, 4, block_rows=BLOCK_ROWS)
    with pytest.raises(ValueError, match="NaN/inf"):
        select_order(u, y, block_rows=BLOCK_ROWS)
    ss = jit_order4(u, y)
    assert not bool(is_valid(ss))
    for leaf in jax.tree_util.tree_leaves(ss):
        assert np.all(np.isnan(np.asarray(leaf)))
    assert bool(is_valid(jit_order4(*_record(4, "stable")[1:3])))


def test_order_none_under_transformations_raises():
    _, u, y, _ = _record(3, "stable")
    with pytest.raises(ValueError, match="static int order"):
        jax.jit(n4sid)(u, y)
    with pytest.raises(ValueError, match="concrete data"):
        jax.jit(select_order)(u, y)


def test_window_selects_samples_and_checks_bounds():
    z, u, y, _ = _record(3, "stable")
    ss = n4sid(u, y, 3, block_rows=BLOCK_ROWS, window=(500, 1200))
    assert _match(z, _eig(ss))[1] < NOISE_FREE_TOL
    with pytest.raises(ValueError, match="window"):
        n4sid(u, y, 3, block_rows=BLOCK_ROWS, window=(1200, 500))
