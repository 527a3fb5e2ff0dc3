"""Linear stability of discrete state-space models: eigenvalues, spectral radius, modes.

A discrete model ``x(k+1) = A x(k)`` is exponentially stable iff every eigenvalue of ``A``
lies strictly inside the unit circle, ``|z| < 1`` (thesis eq. 2.59-2.60). A discrete
eigenvalue ``z`` of a model sampled every ``dt`` seconds maps to the continuous one
``s = log(z) / dt`` (``z = exp(s dt)``, principal branch), from which the natural
frequency ``omega_n = |s|``, the damping ratio ``zeta = -Re(s) / |s|`` and the time to
double (``Re s > 0``) or to half (``Re s < 0``) amplitude ``ln 2 / |Re s|`` follow
(the standard z-plane relations, e.g. Franklin, Powell & Workman, "Digital Control
of Dynamic Systems").

Differentiability. ``eigenvalues``, ``spectral_radius`` and ``smooth_spectral_radius``
are pure JAX with first derivatives (``jnp.linalg.eigvals``; its derivative is
ill-conditioned near repeated eigenvalues and it has no second derivative, so never take
Hessians through it). ``|z|`` is ``jnp.abs`` of the complex eigenvalue, whose JAX
derivative is already guarded at ``z = 0`` (the rule divides by |z| with zeros replaced,
giving 0 instead of NaN; a hand-written ``sqrt(re^2 + im^2)`` would give NaN), and the
tests pin that behaviour. ``mode_table`` is an eager reporting function (numpy).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.analysis.sysid import StateSpace

__all__ = [
    "discrete_to_continuous",
    "eigenvalues",
    "is_stable",
    "match_exponents",
    "mode_table",
    "modes_matched",
    "smooth_spectral_radius",
    "spectral_radius",
]

# Two eigenvalues closer than this (relative to max(1, |z|)) are one conjugate pair in
# ``mode_table``: numpy's eig returns exact conjugates for real A, so this only absorbs
# round-off.
_PAIR_RTOL = 1e-9


def eigenvalues(A: jax.Array) -> jax.Array:
    """Eigenvalues of A: (..., n, n) real -> (..., n) complex, differentiable."""
    return jnp.linalg.eigvals(A)


def spectral_radius(A: jax.Array) -> jax.Array:
    """max |z| over the eigenvalues of A: (..., n, n) -> (...,).

    The gradient of a max is that of the largest |z|; for a complex pair both members
    share it (they have the same |z| and, for real A, the same derivative).
    """
    return jnp.max(jnp.abs(eigenvalues(A)), axis=-1)


def smooth_spectral_radius(A: jax.Array, temperature: float | jax.Array = 0.01) -> jax.Array:
    """Smooth upper bound of the spectral radius: ``t log sum_k exp(|z_k| / t)``.

    ``spectral_radius(A) <= result <= spectral_radius(A) + t log(n)``; as ``t -> 0`` it
    tends to the spectral radius. Unlike the max it has a gradient that moves every
    eigenvalue near the top, which suits optimisation. A complex pair counts twice.

    Args:
      A: (..., n, n) real matrix.
      temperature: t > 0, in units of |z|.

    Returns:
      (...,) real.
    """
    r = jnp.abs(eigenvalues(A))
    return temperature * jax.nn.logsumexp(r / temperature, axis=-1)


def is_stable(A: jax.Array) -> jax.Array:
    """True iff every eigenvalue of A has |z| < 1. (..., n, n) -> (...,) bool."""
    return spectral_radius(A) < 1.0


def discrete_to_continuous(z: jax.Array, dt: float | jax.Array) -> jax.Array:
    """s = log(z) / dt, principal branch (|Im s| <= pi / dt). (...,) complex -> same.

    ``z = 0`` gives ``-inf``; a negative real ``z`` maps to ``Im s = pi / dt`` (a mode at
    the Nyquist frequency).
    """
    z = jnp.asarray(z)
    return jnp.log(z.astype(jnp.result_type(z.dtype, jnp.complex64))) / dt


def mode_table(
    model: StateSpace | Any,
    dt: float | None = None,
    output_names: Sequence[str] | None = None,
) -> list[dict[str, Any]]:
    """One row per mode, largest |z| first: the one mode table of every report. Eager (numpy).

    ``model``: a single (unbatched) identified model with fields A (n, n) and C (l, n) (its
    eigenvalues z per sample ``dt``, default ``model.dt``), or an array of discrete
    eigenvalues with the time ``dt`` they advance (Floquet multipliers mu with ``dt`` the
    period T: a multiplier is the eigenvalue of the one-period map, the same z-plane
    relations apply). A complex-conjugate pair is reported once (the member with
    ``Im z > 0``) with ``pair=True``.

    Conventions (the z-plane relations of the module docstring): ``s = log(z) / dt``,
    ``omega_n = |s|``, ``damping_ratio = -Re(s) / |s|``: -1 or 1 for a real mode
    (z > 1 or 0 < z < 1; 1 for z = 0, a deadbeat mode); NaN where it is undefined (s = 0,
    z = 1: a neutral mode, 0/0, so that it is never read as undamped motion). ``stable``:
    |z| < 1. ``time_to_double_or_half``: ln 2 / |Re s| (inf on the unit circle).

    Args:
      model: StateSpace-like (A, C) or (n,) eigenvalues.
      dt: seconds per sample (model: default ``model.dt``; eigenvalues: required).
      output_names: l names for the outputs of a model; default ``"y0"``, ``"y1"``, ...

    Returns:
      list of dicts with keys ``z`` (complex), ``abs_z``, ``s`` (complex, 1/s),
      ``omega_n`` (rad/s), ``f_n_hz`` (omega_n / 2 pi), ``damping_ratio``, ``stable``,
      ``time_to_double_or_half`` (s), ``pair`` (bool), ``dominant_output`` (name) and
      ``dominant_output_index``: for a model, the output with the largest ``|C v|`` for the
      unit eigenvector v (in the outputs' own units, so meaningful when they are comparably
      scaled); None for eigenvalues.
    """
    if hasattr(model, "A"):
        dt = float(model.dt if dt is None else dt)
        A = np.asarray(model.A, dtype=np.float64)
        C = np.asarray(model.C, dtype=np.float64)
        if A.ndim != 2:
            raise ValueError(f"mode_table needs a single model, got A of shape {A.shape}")
        l = C.shape[0]
        names = [f"y{k}" for k in range(l)] if output_names is None else list(output_names)
        if len(names) != l:
            raise ValueError(f"{len(names)} output_names for {l} outputs")
        zs, vecs = np.linalg.eig(A)
    else:
        zs = np.asarray(model, dtype=complex)
        if zs.ndim != 1:
            raise ValueError(f"mode_table needs one model's eigenvalues, got shape {zs.shape}")
        if dt is None:
            raise ValueError("mode_table of eigenvalues needs dt (the time one z advances)")
        dt, C, vecs = float(dt), None, None
    rows: list[dict[str, Any]] = []
    for k in np.argsort(-np.abs(zs), kind="stable"):
        z = complex(zs[k])
        tol = _PAIR_RTOL * max(1.0, abs(z))
        pair = abs(z.imag) > tol
        if pair and z.imag < 0:
            continue  # reported with its conjugate
        with np.errstate(divide="ignore", invalid="ignore"):
            s = complex(np.log(z) / dt) if z != 0 else complex(-np.inf, 0.0)
        omega = abs(s)
        if z == 0:
            damping = 1.0  # a deadbeat mode
        else:
            damping = -s.real / omega if 0 < omega < math.inf else math.nan  # z = 1: 0/0
        t2 = math.log(2.0) / abs(s.real) if s.real != 0 else math.inf
        j = (int(np.argmax(np.abs(C @ vecs[:, k]))) if C is not None and vecs is not None
             else None)
        rows.append(
            {
                "z": z,
                "abs_z": abs(z),
                "s": s,
                "omega_n": omega,
                "f_n_hz": omega / (2.0 * math.pi),
                "damping_ratio": float(damping),
                "stable": abs(z) < 1.0,
                "time_to_double_or_half": t2,
                "pair": bool(pair),
                "dominant_output": None if j is None else names[j],
                "dominant_output_index": j,
            }
        )
    return rows


def match_exponents(s_id: np.ndarray, s_exact: np.ndarray) -> tuple[np.ndarray, ...]:
    """Nearest exact exponent to each identified one (numpy; NaN entries ignored).

    Args:
      s_id: (..., K) identified continuous-time exponents ln z / dt (1/s), NaN-padded.
      s_exact: (..., N) exact ones, e.g. Floquet ln mu / T (1/s), same leading axes.

    Returns:
      (matched (..., K) complex, distance (..., K) |s_exact - s_id| 1/s, index (..., K)
      int into the last axis of s_exact; NaN / -1 where s_id is NaN or no exact exponent
      is finite).
    """
    s_id = np.asarray(s_id, complex)
    s_ex = np.asarray(s_exact, complex)
    d = np.abs(s_ex[..., None, :] - s_id[..., :, None])  # (..., K, N)
    d = np.where(np.isfinite(d), d, np.inf)
    j = np.argmin(d, axis=-1)
    dist = np.take_along_axis(d, j[..., None], axis=-1)[..., 0]
    ok = np.isfinite(dist)
    matched = np.take_along_axis(np.broadcast_to(s_ex[..., None, :], d.shape), j[..., None],
                                 axis=-1)[..., 0]
    return (np.where(ok, matched, np.nan + 0j), np.where(ok, dist, np.nan),
            np.where(ok, j, -1))


def modes_matched(s_id: np.ndarray, s_exact: np.ndarray | None = None,
                  dominant: np.ndarray | None = None,
                  output_names: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One row per identified mode (least stable first): exponent, frequency, damping,
    dominant output and, with ``s_exact``, the nearest exact exponent. Eager (numpy).

    Args:
      s_id: (K,) identified exponents (1/s; NaN-padded; a conjugate pair listed once, the
        member with Im s >= 0). s_exact: (N,) exact exponents or None. dominant: (K,) output
        index per mode (-1: none). output_names: names for those indices.
    """
    s_id = np.asarray(s_id, complex)
    keep = np.isfinite(s_id) & ~((s_id.imag < -1e-12) &
                                 np.isin(np.round(np.conj(s_id), 9), np.round(s_id, 9)))
    m = match_exponents(s_id, s_exact) if s_exact is not None else None
    rows = []
    for k in np.argsort(-np.where(keep, s_id.real, -np.inf), kind="stable"):
        if not keep[k]:
            continue
        s = complex(s_id[k])
        wn = abs(s)
        row: dict[str, Any] = {
            "s_per_s": s, "growth_per_s": s.real, "freq_hz": abs(s.imag) / (2 * math.pi),
            "omega_n": wn, "damping_ratio": -s.real / wn if wn > 0 else math.nan,
            "stable": s.real < 0}
        if dominant is not None:
            j = int(np.asarray(dominant)[k])
            row["dominant_output"] = (output_names[j] if output_names is not None and j >= 0
                                      else j)
        if m is not None:
            e = complex(m[0][k])
            row.update(exact_s_per_s=e, exact_growth_per_s=e.real,
                       exact_freq_hz=abs(e.imag) / (2 * math.pi),
                       distance_per_s=float(m[1][k]))
        rows.append(row)
    return rows


CLUSTER_RTOL = 1e-6
"""|z| within this relative distance are one cluster (see `magnitudes`)."""


def magnitudes(z: jax.Array, temperature: float = 0.01) -> dict[str, jax.Array]:
    """Sorted |z| (n,) descending with cluster-averaged derivatives, max and smooth max.

    A repeated eigenvalue (the quadrotor's roll and pitch modes, equal by symmetry) has no
    unique eigenvector basis; the derivative rule of ``eigvals``, diag(V^-1 dA V), then
    splits the cluster's derivative between its members in a basis-dependent way, while
    their sum (the trace of the compressed perturbation) is exact. Each member of a
    cluster of |z| within `CLUSTER_RTOL` therefore gets the cluster's mean derivative
    (its value is unchanged): exact while the perturbation keeps the cluster together (the
    symmetric "every rotor" parameters), the mean of the split branches otherwise.
    Returns ``abs`` (n,), ``radius`` () and ``smooth`` () = T logsumexp(|z| / T).
    """
    a = jnp.sort(jnp.abs(z))[::-1]
    s = jax.lax.stop_gradient(a)
    same = jnp.abs(s[:, None] - s[None, :]) <= CLUSTER_RTOL * jnp.maximum(s[:, None], 1e-300)
    w = same / jnp.sum(same, axis=1, keepdims=True)
    a = s + (w @ a - jax.lax.stop_gradient(w @ a))
    return dict(abs=a, radius=a[0], smooth=temperature * jax.nn.logsumexp(a / temperature))
