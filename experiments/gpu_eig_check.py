"""The eigenvalues of a batch of small matrices on one device: XLA's eig vs `linalg.eigvals`.

    python3 experiments/gpu_eig_check.py OUT.json
    python3 experiments/gpu_eig_check.py OUT.json --smoke   # small batches: runs anywhere

For batches of random real n x n matrices (n = 3: the thesis identification's A; 12: the
designed-excitation orders and the Gamera monodromy's size class; float64), each jitted and
vmapped over the batch, compile time and best-of-3 run time of

- ``jnp.linalg.eigvals`` (on CUDA: one cuSOLVER geev call per matrix; batches up to 4,096
  only, the larger ones compared with numpy on the host),
- ``linalg.eigvals`` (XLA's LAPACK call on the CPU; elsewhere one numpy host callback for
  the whole batch),
- ``linalg.eig`` (the same with eigenvectors),

their agreement (eigenvalues sorted, max |difference|), the gradient of sum |z|^2 through
both (max |difference|, relative to the largest entry), and ``linalg.eigvals`` inside a
one-device ``jax.shard_map`` (as the sweep's device program calls it). Every part is written
to OUT.json as soon as it is measured.
"""

from __future__ import annotations

import logging
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import Mesh  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402

from hphjax.analysis import linalg  # noqa: E402
from hphjax.io.results import write_json  # noqa: E402

log = logging.getLogger("gpu_eig_check")
XLA_MAX_BATCH = 4096


def timed(fn, x, repeat: int = 3) -> tuple[float, float, object]:
    t0 = time.perf_counter()
    c = jax.jit(fn).lower(x).compile()
    t1 = time.perf_counter()
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = jax.block_until_ready(c(x))
        best = min(best, time.perf_counter() - t)
    return t1 - t0, best, out


def main(out: str, sizes: list[tuple[int, int]]) -> None:
    res: dict = {"device": jax.devices()[0].device_kind, "jax": jax.__version__}

    def save(k, d):
        res[k] = d
        log.info("%s %s", k, d)
        write_json(out, res)

    rng = np.random.default_rng(0)
    for n, batch in sizes:
        x = jnp.asarray(rng.normal(size=(batch, n, n)))
        row, vals = {}, {}
        parts = [("sysid_eigvals", jax.vmap(linalg.eigvals)),
                 ("sysid_eig", jax.vmap(lambda a: linalg.eig(a)[0]))]
        if batch <= XLA_MAX_BATCH:
            parts.insert(0, ("xla_eigvals", jax.vmap(jnp.linalg.eigvals)))
        else:  # XLA's per-matrix loop is linear in the batch: timed at the smaller batches
            vals["xla_eigvals"] = np.sort_complex(np.linalg.eigvals(np.asarray(x)))
        for name, fn in parts:
            c, r, z = timed(fn, x)
            row[name] = {"compile_s": round(c, 4), "run_s": round(r, 5),
                         "per_matrix_us": round(r / batch * 1e6, 3)}
            vals[name] = np.sort_complex(np.asarray(z))
        row["reference"] = "xla_eigvals" if batch <= XLA_MAX_BATCH else "numpy on the host"
        row["max_abs_diff"] = float(max(np.abs(vals[k] - vals["xla_eigvals"]).max()
                                        for k in ("sysid_eigvals", "sysid_eig")))
        save(f"eig_{n}x{n}_x{batch}", row)

    n, b = 12, min(256, sizes[-1][1])
    x = jnp.asarray(rng.normal(size=(b, n, n)))

    def grad_of(eig):
        return jax.jit(jax.vmap(jax.grad(lambda a: jnp.sum(jnp.abs(eig(a)) ** 2))))

    g0, g1 = np.asarray(grad_of(jnp.linalg.eigvals)(x)), np.asarray(grad_of(linalg.eigvals)(x))
    save("grad_12x12", {"batch": b, "max_abs_diff_rel": float(np.abs(g1 - g0).max()
                                                              / np.abs(g0).max())})
    mesh = Mesh(np.asarray(jax.devices()[:1]), ("batch",))
    f = jax.jit(jax.shard_map(jax.vmap(linalg.eigvals), mesh=mesh, in_specs=P("batch"),
                              out_specs=P("batch"), check_vma=False))
    z = np.sort_complex(np.asarray(f(x)))
    save("shard_map_12x12", {"batch": b, "max_abs_diff": float(np.abs(
        z - np.sort_complex(np.asarray(jax.vmap(jnp.linalg.eigvals)(x)))).max())})


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if "-h" in sys.argv[1:] or "--help" in sys.argv[1:] or len(sys.argv) < 2:
        print(__doc__.split("\n", 1)[0], "\n\nusage: gpu_eig_check.py OUT.json [--smoke]")
        raise SystemExit(0)
    if sys.argv[2:3] == ["--smoke"]:
        main(sys.argv[1], [(3, 64), (12, 64)])
    else:
        main(sys.argv[1], [(3, 4096), (3, 65536), (12, 4096), (12, 65536)])
