"""Tests for hphjax.analysis.stability: eigenvalue derivatives against finite differences, the
smooth spectral radius, the z -> s map, and the mode table of a known continuous system."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from hphjax.analysis import stability
from hphjax.analysis.sysid import StateSpace

# Central differences, step 1e-6, on analytic functions of the matrix entries (distinct
# eigenvalues): truncation ~h^2 |f'''| ~ 1e-12, round-off ~1e-16 / h = 1e-10. Measured
# relative error 5.9e-10 (eigenvalue Jacobian) and 9e-10 (radius gradients); 1e-6 leaves a
# margin without hiding a wrong derivative.
FD_STEP = 1e-6
FD_RTOL = 1e-6

# A 3x3 matrix with a complex pair 0.6 +- 0.5j and a real eigenvalue -0.3, in a
# non-normal basis.
_T = np.array([[1.0, 0.4, -0.2], [0.3, 1.2, 0.5], [-0.6, 0.1, 0.9]])
A3 = _T @ np.array([[0.6, -0.5, 0.0], [0.5, 0.6, 0.0], [0.0, 0.0, -0.3]]) @ np.linalg.inv(_T)


def _fd_jacobian(f, x: np.ndarray, h: float = FD_STEP) -> np.ndarray:
    """Central-difference Jacobian of f: (n, n) -> (k,) real; returns (k, n, n)."""
    cols = []
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1).reshape(-1, *x.shape)


def _sorted_eig_parts(A: jax.Array) -> jax.Array:
    """[Re, Im] of the eigenvalues sorted by imaginary part: (2 n,), a smooth labelling
    while the eigenvalues stay distinct."""
    z = stability.eigenvalues(A)
    z = z[jnp.argsort(jnp.imag(z))]
    return jnp.concatenate([jnp.real(z), jnp.imag(z)])


def test_eigenvalues_of_known_matrix():
    z = np.sort_complex(np.asarray(stability.eigenvalues(jnp.asarray(A3))))
    np.testing.assert_allclose(z, np.sort_complex(np.array([-0.3, 0.6 - 0.5j, 0.6 + 0.5j])),
                               atol=1e-12)


def test_eigenvalue_jacobian_matches_fd():
    jac = np.asarray(jax.jit(jax.jacfwd(_sorted_eig_parts))(jnp.asarray(A3)))
    fd = _fd_jacobian(jax.jit(_sorted_eig_parts), A3)
    err = np.abs(jac - fd).max() / np.abs(fd).max()
    assert err < FD_RTOL, f"eigenvalue Jacobian vs FD: rel {err:.1e}"


@pytest.mark.parametrize(
    "fn",
    [stability.spectral_radius, lambda a: stability.smooth_spectral_radius(a, 0.05)],
    ids=["spectral_radius", "smooth_spectral_radius"],
)
def test_radius_gradients_match_fd(fn):
    g = np.asarray(jax.jit(jax.grad(fn))(jnp.asarray(A3)))
    f = jax.jit(fn)
    fd = _fd_jacobian(lambda a: f(a)[None], A3)[0]
    err = np.abs(g - fd).max() / np.abs(fd).max()
    assert err < FD_RTOL, f"gradient vs FD: rel {err:.1e}"


def test_radius_values_and_smooth_bound():
    r = float(stability.spectral_radius(jnp.asarray(A3)))
    assert abs(r - math.hypot(0.6, 0.5)) < 1e-12
    for t in (0.1, 0.01, 0.001):
        smooth = float(stability.smooth_spectral_radius(jnp.asarray(A3), t))
        assert r <= smooth <= r + t * math.log(3) + 1e-12


def test_abs_gradient_is_guarded_at_zero():
    """|z| has no derivative at z = 0; the radius functions must still give finite ones."""
    A = jnp.array([[0.0, 0.3], [0.0, 0.5]])  # eigenvalues exactly 0 and 0.5
    for t in (0.1, 10.0):  # at t = 10 the zero eigenvalue carries about half the weight
        g = jax.jit(jax.grad(lambda a, t=t: stability.smooth_spectral_radius(a, t)))(A)
        assert bool(jnp.all(jnp.isfinite(g))), g
    z0 = jax.jit(jax.grad(lambda x: jnp.abs(jax.lax.complex(x, x))))(0.0)
    assert float(z0) == 0.0  # JAX's abs rule returns 0 at the origin (the guard relied on)


def test_is_stable_and_batching():
    mats = jnp.stack([jnp.asarray(A3), jnp.diag(jnp.array([0.5, 1.01, 0.2])),
                      jnp.diag(jnp.array([-0.99, 0.0, 0.3]))])
    np.testing.assert_array_equal(np.asarray(jax.jit(stability.is_stable)(mats)),
                                  [True, False, True])
    assert stability.spectral_radius(mats).shape == (3,)


def test_discrete_to_continuous_inverts_exp():
    dt = 0.05
    s = np.array([-0.2 + 1.99j, -0.5, 0.3, -1.0 - 30.0j])  # |Im s| dt < pi: principal branch
    z = np.exp(s * dt)
    np.testing.assert_allclose(np.asarray(stability.discrete_to_continuous(z, dt)), s,
                               rtol=1e-12)
    # a negative real z sits at the Nyquist frequency
    s_neg = complex(stability.discrete_to_continuous(-0.5, dt))
    assert abs(s_neg.imag - math.pi / dt) < 1e-9


# Known continuous system: an oscillator (omega_n = 2 rad/s, zeta = 0.1), a decaying real
# mode (s = -0.5) and a divergent one (s = +0.3), in modal coordinates mapped to the
# outputs so that each mode has one dominant output; then a random similarity transform.
MODE_DT = 0.05
MODE_TOL = 1e-9  # log(expm) round trip of well-separated eigenvalues, measured ~5e-15
_WN, _ZETA = 2.0, 0.1


def _known_model() -> StateSpace:
    wd = _WN * math.sqrt(1 - _ZETA**2)
    ac = scipy.linalg.block_diag(np.array([[-_ZETA * _WN, wd], [-wd, -_ZETA * _WN]]),
                                 np.array([[-0.5]]), np.array([[0.3]]))
    c = np.array([[1.0, 0.2, 0.1, 0.1], [0.1, 0.1, 1.0, 0.1], [0.1, 0.1, 0.1, 1.0]])
    t = np.array([[1.0, 0.3, 0.0, 0.2], [0.0, 1.0, 0.4, 0.0], [0.1, 0.0, 1.0, 0.3],
                  [0.0, 0.2, 0.0, 1.0]])
    ad = t @ scipy.linalg.expm(ac * MODE_DT) @ np.linalg.inv(t)
    ti = np.linalg.inv(t)
    return StateSpace(jnp.asarray(ad), jnp.zeros((4, 1)), jnp.asarray(c @ ti),
                      jnp.zeros((3, 1)), jnp.ones(4), dt=MODE_DT)


def test_mode_table_of_discretised_continuous_system():
    rows = stability.mode_table(_known_model(), output_names=["heave", "roll", "drift"])
    assert len(rows) == 3  # the oscillator pair is reported once
    diverge, osc, decay = rows  # sorted by |z|, largest first
    # divergent real mode
    assert not diverge["pair"] and not diverge["stable"]
    assert abs(diverge["s"] - 0.3) < MODE_TOL
    assert abs(diverge["time_to_double_or_half"] - math.log(2) / 0.3) < MODE_TOL
    assert diverge["dominant_output"] == "drift" and diverge["dominant_output_index"] == 2
    assert abs(diverge["damping_ratio"] + 1.0) < MODE_TOL  # real s > 0: zeta = -1
    # oscillator
    assert osc["pair"] and osc["stable"] and osc["z"].imag > 0
    assert abs(osc["omega_n"] - _WN) < MODE_TOL
    assert abs(osc["f_n_hz"] - _WN / (2 * math.pi)) < MODE_TOL
    assert abs(osc["damping_ratio"] - _ZETA) < MODE_TOL
    assert abs(osc["time_to_double_or_half"] - math.log(2) / (_ZETA * _WN)) < MODE_TOL
    assert osc["dominant_output"] == "heave"
    assert abs(osc["abs_z"] - math.exp(-_ZETA * _WN * MODE_DT)) < MODE_TOL
    # decaying real mode
    assert abs(decay["s"] + 0.5) < MODE_TOL and abs(decay["damping_ratio"] - 1.0) < MODE_TOL
    assert abs(decay["time_to_double_or_half"] - math.log(2) / 0.5) < MODE_TOL
    assert decay["dominant_output"] == "roll"


def test_mode_table_defaults_and_errors():
    ss = _known_model()
    rows = stability.mode_table(ss, dt=2 * MODE_DT)  # dt overrides ss.dt
    assert abs(rows[0]["s"] - 0.15) < MODE_TOL
    assert rows[0]["dominant_output"] == "y2"
    with pytest.raises(ValueError, match="output_names"):
        stability.mode_table(ss, output_names=["a"])
    batched = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), ss)
    with pytest.raises(ValueError, match="single model"):
        stability.mode_table(batched)
    zero = StateSpace(jnp.zeros((1, 1)), jnp.zeros((1, 1)), jnp.ones((1, 1)),
                      jnp.zeros((1, 1)), jnp.ones(1), dt=0.1)
    (row,) = stability.mode_table(zero)
    assert row["abs_z"] == 0.0 and row["damping_ratio"] == 1.0 and row["stable"]


def test_mode_table_of_multipliers_is_the_model_table_without_outputs():
    """Eigenvalues with the time they advance (Floquet multipliers per period T) give the
    same rows as the model with those eigenvalues, less the dominant output: z = exp(s T)
    of known exponents (an oscillator, a decay, a divergence) recovered, the pair once; a
    neutral multiplier 1 has damping NaN (0/0, undefined), a zero one 1 (deadbeat)."""
    T = 1.5
    wd = _WN * math.sqrt(1 - _ZETA**2)
    s_known = np.array([-_ZETA * _WN + 1j * wd, -_ZETA * _WN - 1j * wd, -0.5, 0.3])
    rows = stability.mode_table(np.exp(s_known * T), T)
    assert [r["pair"] for r in rows] == [False, True, False]
    div, osc, dec = rows
    assert abs(div["s"] - 0.3) < MODE_TOL and div["damping_ratio"] == pytest.approx(-1.0)
    assert abs(osc["s"] - s_known[0]) < MODE_TOL and abs(osc["omega_n"] - _WN) < MODE_TOL
    assert abs(osc["damping_ratio"] - _ZETA) < MODE_TOL
    assert abs(dec["time_to_double_or_half"] - math.log(2) / 0.5) < MODE_TOL
    assert all(r["dominant_output"] is None and r["dominant_output_index"] is None
               for r in rows)
    model = stability.mode_table(_known_model())  # the same keys for a model
    assert [set(r) for r in model] == [set(rows[0])] * len(model)
    one, zero = stability.mode_table(np.array([1.0 + 0j, 0.0]), T)
    assert math.isnan(one["damping_ratio"]) and one["time_to_double_or_half"] == math.inf
    assert zero["damping_ratio"] == 1.0 and zero["stable"]
    with pytest.raises(ValueError, match="needs dt"):
        stability.mode_table(np.array([0.5]))
