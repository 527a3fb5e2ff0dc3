"""The batched spectral-radius gradient against the forward evaluation of the same cells
(`grad_cost`, suite ``grad``): time and XLA memory of each path."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.analysis import orbit
from hphjax.optimize import gradients
from hphjax_bench.timing import best_of

if TYPE_CHECKING:
    from hphjax.model.rollout import Simulator


def grad_cost(sim: Simulator, cells: int = 2, params: str = "dihedral_deg", newton_iters: int = 8,
              steps: int | None = None, repeat: int = 1, spread: float = 1.0,
              progress: Callable[[str], None] | None = None) -> dict:
    """Batched spectral-radius gradient vs the forward evaluation of the same cells (suite
    ``grad``).

    Forward: ``vmap(floquet_fn)`` -> max |mu| per cell; gradient: ``vmap(floquet_grad_fn)``
    -> (max |mu|, d max |mu| / d theta) per cell (forward mode + implicit function
    theorem, `hphjax.optimize.gradients`). ``cells`` designs with the parameters spread over
    +-``spread`` (user units) around the vehicle's values. Returns per path compile_s,
    first_run_s (the first call after the compile), run_s (best of ``repeat`` after it),
    XLA temp/argument/output bytes (``compiled.memory_analysis()``), and the
    ratios gradient / forward.
    """
    ps = gradients.parse_params(params, sim.vehicle)
    base = sim.default_design()
    steps = orbit.period_steps(sim, base) if steps is None else int(steps)
    th0 = jnp.asarray(gradients.get_values(base, ps))
    offs = jnp.linspace(-spread, spread, cells) if cells > 1 else jnp.zeros(1)
    thetas = th0[None, :] + offs[:, None].astype(th0.dtype)
    fwd1 = gradients.floquet_fn(sim, ps, steps, newton_iters)
    grd1 = gradients.floquet_grad_fn(sim, ps, steps, newton_iters)

    def fwd(th: jax.Array) -> jax.Array:
        return jax.vmap(lambda t: fwd1(t, base)[0]["radius"])(th)

    def grd(th: jax.Array) -> tuple[jax.Array, jax.Array]:
        def one(t: jax.Array) -> tuple[jax.Array, jax.Array]:
            out, jac, _ = grd1(t, base)
            return out["radius"], jac["radius"]
        return jax.vmap(one)(th)

    res = {"cells": cells, "params": [p.name for p in ps], "period_steps": steps,
           "newton_iters": newton_iters,
           "method": "jit(vmap(...)).lower().compile(); memory_analysis(); best of repeat "
                     "with block_until_ready"}
    for name, fn in (("forward", fwd), ("gradient", grd)):
        mem = gradients.compiled_memory(fn, thetas)
        c = mem.pop("compiled")
        if progress:
            progress(f"grad: {name} of {cells} cells compiled in {mem['compile_s']:.1f} s")
        t0 = time.perf_counter()
        jax.block_until_ready(c(thetas))
        first = time.perf_counter() - t0
        best, out = best_of(c, thetas, repeat=repeat)
        res[name] = {"run_s": best, "first_run_s": first, "cells_per_s": cells / best, **mem}
        if progress:
            progress(f"grad: {name} first call {first:.2f} s, best of {repeat} {best:.2f} s")
        if name == "gradient":
            res["gradient"]["d_radius"] = np.asarray(out[1]).tolist()
            res["radius"] = np.asarray(out[0]).tolist()
    f, g = res["forward"], res["gradient"]
    res["ratio_time"] = g["run_s"] / f["run_s"]
    t_f, t_g = f["temp_size_in_bytes"], g["temp_size_in_bytes"]
    res["ratio_temp_memory"] = t_g / t_f if t_f and t_f > 0 else None
    res["target_ratio_time"] = 4.0
    if progress:
        progress(f"grad: {cells} cells, forward {f['run_s']:.2f} s, gradient {g['run_s']:.2f} s "
                 f"({res['ratio_time']:.2f}x; temp memory {t_f / 1e6:.1f} -> {t_g / 1e6:.1f} MB)")
    return res
