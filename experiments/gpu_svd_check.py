"""The SVD of the identification's L32 on one device: XLA's default vs the one-sided Jacobi.

    python3 experiments/gpu_svd_check.py OUT.json [BATCH]
    python3 experiments/gpu_svd_check.py OUT.json --smoke     # BATCH 8: runs anywhere

Builds BATCH (default 4,096) L32 blocks of the thesis identification's shape (9 outputs,
4 inputs, 6 block rows: 54 x 78, float64) with ``sysid._factor`` from records of random
order-3 systems, 600 samples each: half noise-free (rank 3, the rest round-off, as a
deterministic simulation gives), half with 1 % output noise. Then, each jitted and vmapped
over the batch, compile time and best-of-3 run time of

- ``jnp.linalg.svd(full_matrices=False)`` (on CUDA: one gesvdj call per matrix),
- ``linalg._svd_jacobi`` (the batched one-sided Jacobi SVD),
- ``linalg._svd`` (what ``sysid._factor`` calls: LAPACK on the CPU, Jacobi elsewhere),
- ``linalg._svd_jacobi`` with each sweep's rounds unrolled (``linalg._JACOBI_UNROLL``),

and the agreement of the Jacobi result with the default: singular values (max difference
relative to the largest), the leading 3-dimensional left singular subspace (largest sine
of the principal angles), the realised order-3 model's eigenvalues (``sysid._finish``,
max |difference|, matched by sorting) and the sweeps the Jacobi iteration took. The
same timing for the designed-excitation identification's 18 x 30 blocks (5 per cell),
which stay on the default SVD (XLA batches matrices up to 32 x 32 in one gesvdj call), and
of the eigenvalues that follow (XLA's ``eigvals`` vs one numpy host callback per batch) for
BATCH matrices of 3 x 3 (the thesis map) and of 12 x 12 (the designed-excitation orders).
Every part is written to OUT.json as soon as it is measured.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from hphjax.analysis import linalg, sysid  # noqa: E402

M, L, I_ROWS, N, T = 4, 9, 6, 3, 600


def records(batch: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.normal(size=(batch, N, N)))[0]
    lam = rng.uniform(0.3, 0.99, size=(batch, N)) * rng.choice([-1.0, 1.0], size=(batch, N))
    A = Q @ (lam[:, :, None] * np.swapaxes(Q, 1, 2))
    B, C = rng.normal(size=(batch, N, M)), rng.normal(size=(batch, L, N))
    D = rng.normal(size=(batch, L, M))
    u = rng.normal(size=(batch, T, M))
    x = np.zeros((batch, N))
    y = np.empty((batch, T, L))
    for k in range(T):
        y[:, k] = np.einsum("bln,bn->bl", C, x) + np.einsum("blm,bm->bl", D, u[:, k])
        x = np.einsum("bij,bj->bi", A, x) + np.einsum("bij,bj->bi", B, u[:, k])
    noisy = np.arange(batch) >= batch // 2
    y = y + (0.01 * noisy)[:, None, None] * y.std(axis=1, keepdims=True) * rng.normal(
        size=y.shape)
    return u, y, noisy


def timed(f, *args, repeat: int = 3):
    t0 = time.perf_counter()
    c = jax.jit(f).lower(*args).compile()
    comp = time.perf_counter() - t0
    out = jax.block_until_ready(c(*args))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(c(*args))
        best = min(best, time.perf_counter() - t0)
    return comp, best, out


def sin_angle(U1, U2_perp):
    """Largest sine of the principal angles between span(U1) and span(U2), given an
    orthonormal basis U2_perp of span(U2)'s complement: ||U2_perp^T U1||_2."""
    return np.linalg.svd(np.swapaxes(U2_perp, -1, -2) @ U1, compute_uv=False)[..., 0]


def main(out: str, batch: int = 4096) -> None:
    dev = jax.devices()[0]
    res = {"device": dev.device_kind, "platform": dev.platform, "jax": jax.__version__,
           "batch": batch, "shape": [L * I_ROWS, (M + L) * I_ROWS]}
    t0 = time.perf_counter()
    u, y, noisy = records(batch)
    res["records_s"] = time.perf_counter() - t0
    fac = jax.jit(jax.vmap(lambda u, y: sysid._factor(u, y, I_ROWS, True, True)))
    f = jax.block_until_ready(fac(jnp.asarray(u), jnp.asarray(y)))
    mi, li = M * I_ROWS, L * I_ROWS
    c = 2 * mi + li
    L32 = f.L[:, c:, mi:c]

    def lapack(a):
        return tuple(jnp.linalg.svd(a, full_matrices=False)[:2])

    rows = {}
    unroll0 = linalg._JACOBI_UNROLL
    for name, fn, unroll in [("default_svd", lapack, None), ("jacobi", linalg._svd_jacobi, None),
                             ("sysid_svd", linalg._svd, None),
                             ("jacobi_unroll_full", linalg._svd_jacobi, 64)]:
        linalg._JACOBI_UNROLL = unroll0 if unroll is None else unroll
        comp, run, (U, s) = timed(jax.vmap(fn), L32)
        linalg._JACOBI_UNROLL = unroll0
        rows[name] = {"compile_s": comp, "run_s": run, "per_matrix_us": run / batch * 1e6}
        rows[name]["out"] = (np.asarray(U), np.asarray(s))
        print(f"{name}: compile {comp:.2f} s, run {run:.4f} s "
              f"({run / batch * 1e6:.1f} us per matrix)", flush=True)
    Ud, sd = rows["default_svd"].pop("out")
    Uj, sj = rows["jacobi"].pop("out")
    Us, ss = rows["sysid_svd"].pop("out")
    Uu, su = rows["jacobi_unroll_full"].pop("out")
    res["unrolled_equals_jacobi"] = bool(np.array_equal(Uu, Uj) and np.array_equal(su, sj))
    res["timing"] = rows
    save(out, res)
    res["speedup_default_over_jacobi"] = rows["default_svd"]["run_s"] / rows["jacobi"]["run_s"]
    sweeps = np.asarray(jax.jit(jax.vmap(lambda a: linalg._jacobi_core(a)[3]))(L32))
    ds = np.abs(sj - sd).max(axis=1) / sd[:, 0]
    ang = sin_angle(Uj[:, :, :N], Ud[:, :, N:])
    eig = {}
    for tag, UU, sv in [("default_svd", Ud, sd), ("jacobi", Uj, sj)]:
        A = jax.jit(jax.vmap(lambda f, U, s: sysid._finish(f._replace(U=U, s=s), N, I_ROWS)[0]))(
            f, jnp.asarray(UU), jnp.asarray(sv))
        z = np.linalg.eigvals(np.asarray(A))
        eig[tag] = np.sort_complex(z)
    dz = np.abs(eig["jacobi"] - eig["default_svd"]).max(axis=1)
    rho_d = np.abs(eig["default_svd"]).max(axis=1)
    rho_j = np.abs(eig["jacobi"]).max(axis=1)
    res["sysid_svd_equals_jacobi"] = bool(np.array_equal(Us, Uj) and np.array_equal(ss, sj))
    for tag, sel in [("noise_free", ~noisy), ("noisy_1pct", noisy)]:
        res[tag] = {
            "cells": int(sel.sum()),
            "sv_max_diff_rel_to_s1": float(ds[sel].max()),
            "sv_rank_gap_s4_over_s1_max": float((sd[sel, N] / sd[sel, 0]).max()),
            "leading3_subspace_sin_max": float(ang[sel].max()),
            "order3_eig_max_abs_diff": float(dz[sel].max()),
            "order3_radius_max_abs_diff": float(np.abs(rho_j - rho_d)[sel].max()),
            "sweeps_max": int(sweeps[sel].max()), "sweeps_mean": float(sweeps[sel].mean())}
        print(tag, res[tag], flush=True)
    save(out, res)
    # the designed-excitation identification's blocks: 6 outputs, 4 inputs, 3 block rows
    a = jnp.asarray(np.random.default_rng(1).normal(size=(5 * batch, 18, 30)))
    small = {}
    for name, fn in [("default_svd", lapack), ("jacobi", linalg._svd_jacobi)]:
        comp, run, _ = timed(jax.vmap(fn), a)
        small[name] = {"compile_s": comp, "run_s": run}
        print(f"18 x 30 x {5 * batch}: {name} compile {comp:.2f} s, run {run:.4f} s", flush=True)
    res["xid_blocks_18x30"] = {"batch": 5 * batch, **small}
    save(out, res)
    # the eigenvalues after the identification: XLA's eigvals (cuSOLVER geev per matrix on
    # CUDA) vs one host callback to numpy for the whole batch, for the thesis map's 3 x 3
    # A matrices and the designed-excitation orders' up-to-12 x 12 ones
    def host_eigvals(A):
        shape = jax.ShapeDtypeStruct(A.shape[:-1], jnp.complex128)
        return jax.pure_callback(lambda a: np.linalg.eigvals(a).astype(np.complex128), shape,
                                 A, vmap_method="expand_dims")

    eigs = {}
    for n, nb in [(3, batch), (12, batch)]:
        A = jnp.asarray(np.random.default_rng(n).normal(size=(nb, n, n)) / np.sqrt(n))
        row = {"batch": nb}
        for name, fn in [("xla_eigvals", jnp.linalg.eigvals), ("host_numpy", host_eigvals)]:
            comp, run, z = timed(jax.vmap(fn), A)
            row[name] = {"compile_s": comp, "run_s": run}
            row.setdefault("z", []).append(np.sort_complex(np.asarray(z)))
            print(f"eigvals {n} x {n} x {nb}: {name} compile {comp:.2f} s, run {run:.4f} s",
                  flush=True)
        z0, z1 = row.pop("z")
        row["max_abs_diff"] = float(np.abs(z0 - z1).max())
        eigs[f"{n}x{n}"] = row
        res["eigvals"] = eigs
        save(out, res)


def save(out: str, res: dict) -> None:
    from hphjax.io.results import write_json

    write_json(out, res)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("out", help="the results JSON (written part by part)")
    ap.add_argument("batch", nargs="?", type=int, default=4096, help="L32 blocks (4,096)")
    ap.add_argument("--smoke", action="store_true", help="8 blocks: a quick check anywhere")
    a = ap.parse_args()
    main(a.out, 8 if a.smoke else a.batch)
