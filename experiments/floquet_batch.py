"""Floquet analysis and its gradient for a batch of designs through the public API.

``jax.vmap`` over N designs (dihedral spread over a range, the rest of the Gamera baseline,
no ground) of (a) `hphjax.floquet` and (b) ``jax.grad`` of its spectral radius (reverse mode
through the implicit-function-theorem orbit). Reports the compile and run times of each,
the number of traces (one per program: one compile for the batch), and the radius and its
dihedral derivative per design; with ``--check K`` the first K gradients against central
differences of the batched forward function.

    python experiments/floquet_batch.py --n 64 --out runs/floquet_batch [--smoke]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=64, help="designs in the batch")
    p.add_argument("--lo", type=float, default=-3.0, help="dihedral range, deg")
    p.add_argument("--hi", type=float, default=5.0)
    p.add_argument("--check", type=int, default=2, help="designs checked by central FD")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    p.add_argument("--out", default="runs/floquet_batch")
    p.add_argument("--smoke", action="store_true", help="dt 10 ms, 2 designs (CI)")
    a = p.parse_args(argv)
    sets = ["ground.enabled=false", *a.set]
    if a.smoke:
        sets.append("sim.dt=0.01")
        a.n, a.check = 2, 1

    import jax
    import jax.numpy as jnp
    import numpy as np

    import hphjax

    hphjax.configure()  # float64 (the orbit solver) and the compilation cache, as the CLI
    sim = hphjax.simulator("gamera", set=sets)
    base = sim.default_design()
    dih = np.linspace(a.lo, a.hi, a.n)
    designs = jax.vmap(lambda x: base.replace(dihedral=base.dihedral * 0 + jnp.deg2rad(x)))(
        jnp.asarray(dih))
    traces = {"value": 0, "grad": 0}

    def radius(d):
        traces["grad"] += 1
        return hphjax.floquet(sim, d).radius

    def value(d):
        traces["value"] += 1
        return hphjax.floquet(sim, d).radius

    out: dict = {"n": a.n, "sets": sets, "device": jax.devices()[0].device_kind,
                 "dihedral_deg": dih.tolist()}
    for name, fn in (("value", jax.jit(jax.vmap(value))),
                     ("grad", jax.jit(jax.vmap(jax.grad(radius))))):
        t0 = time.perf_counter()
        compiled = fn.lower(designs).compile()
        t1 = time.perf_counter()
        res = jax.block_until_ready(compiled(designs))
        t2 = time.perf_counter()
        out[name] = {"compile_s": t1 - t0, "run_s": t2 - t1, "traces": traces[name],
                     "per_design_s": (t2 - t1) / a.n}
        if name == "value":
            rad = np.asarray(res)
            out["radius"] = rad.tolist()
            fwd = compiled
        else:
            g = np.asarray(jnp.sum(res.dihedral, axis=1)) * np.pi / 180  # per deg, all rotors
            out["d_radius_d_dihedral_per_deg"] = g.tolist()
        print(f"[floquet_batch] {name}: compile {t1 - t0:.1f} s, run {t2 - t1:.2f} s "
              f"for {a.n} designs", file=sys.stderr)
    # central differences of the batched forward program (no new compile: same shapes)
    h = 1e-3
    up = np.asarray(fwd(jax.vmap(lambda d: d.replace(dihedral=d.dihedral + jnp.deg2rad(h)))(
        designs)))
    dn = np.asarray(fwd(jax.vmap(lambda d: d.replace(dihedral=d.dihedral - jnp.deg2rad(h)))(
        designs)))
    fd = (up - dn) / (2 * h)
    k = max(0, min(a.check, a.n))
    ad = np.asarray(out["d_radius_d_dihedral_per_deg"])
    out["fd_check"] = {"h_deg": h, "fd": fd[:k].tolist(), "ad": ad[:k].tolist(),
                       "rel_err": (np.abs(ad[:k] - fd[:k]) / np.abs(fd[:k])).tolist()}
    from hphjax.io.results import write_json

    write_json(Path(a.out) / "floquet_batch.json", out, indent=2)
    print(json.dumps({k: out[k] for k in ("n", "device", "value", "grad", "fd_check")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
