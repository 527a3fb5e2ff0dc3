"""Where the designed-excitation map's time goes on one device (the 64 x 64 ``--excite`` map).

    python3 experiments/gpu_xid_split.py OUT.json [SUBSET [N [--set ...]]]
    python3 experiments/gpu_xid_split.py OUT.json --smoke   # a 2 x 2 grid, 2 cells, 20 s records

The map of ``hphjax sweep $S --grid dihedral_deg=-5:5:64 --grid carrier_z_m=-1:1:64
--excite --thumbs 0`` (S: the thesis set-up, Gamera, no ground, 5 deg initial roll), built
as ``hphjax.sweep.run_sweep`` builds it (one device step of 4,096 cells), timed in parts:

1. ``stage1``: the sweep's fused device program (rollout, reduction, thesis identification,
   the designed-excitation records): compile (``lower().compile()``), then one run.
2. ``experiment``: the excitation records alone (``excitation.excite`` vmapped over the
   cells), compile and one run: the share of the records in stage 1.
3. ``identify_excited`` (`hphjax.analysis.identification`) on the first SUBSET cells (default 256)
   of stage 1's records, as the sweep calls it (each stage a ``lax.map`` over the cells on
   the CPU, a ``vmap`` elsewhere): first call (compiles) and second call; its factorisation
   stage alone (second call).
4. The same with each stage ``vmap``-ped over the cells on every platform
   (``identification._per_cell`` replaced for the run; off the CPU the same program as 3.):
   SUBSET cells (compared with 3.), then XID_VMAP_MORE cells.

Environment: XID_PARTS (default ``stage1,map,vmap``): the parts to run (without
``stage1`` the records come from the ``experiment`` program; without ``map`` no 3.);
XID_VMAP_MORE (default ``4096``): the further cell counts of 4.

Every part's result is written to OUT.json as soon as it is measured. N (default 64): the
grid's points per axis; further ``--set`` arguments are added to S (a quick check on a
small machine).
"""

from __future__ import annotations

import os
import sys
import time

S = ["--preset", "gamera", "--set", "ground.enabled=false", "--set", "initial.roll_deg=5"]
G64 = ["--grid", "dihedral_deg=-5:5:64", "--grid", "carrier_z_m=-1:1:64"]


def main(out: str, subset: int = 256, npt: int = 64, extra: list[str] | None = None) -> None:
    from hphjax.cli import build_parser, load_vehicle, setup_jax
    from hphjax.cli.sweep import analysis_from_args, make_grid

    g = [a.replace(":64", f":{npt}") for a in G64]
    args = build_parser().parse_args(["sweep", *S, *(extra or []), *g, "--excite",
                                      "--thumbs", "0", "--out", "/tmp/xid_split_unused"])
    v = load_vehicle(args)
    grid = make_grid(args.grid)
    analysis = analysis_from_args(args)
    setup_jax(True)
    import jax
    import jax.numpy as jnp
    import numpy as np

    from hphjax import sweep
    from hphjax.analysis import excitation, identification
    from hphjax.io.results import write_json
    from hphjax.model import rollout
    from hphjax.sweep.grid import apply_values

    res: dict = {"device": jax.devices()[0].device_kind, "jax": jax.__version__,
                 "command": "hphjax sweep " + " ".join(S + (extra or []) + g)
                 + " --excite --thumbs 0"}

    def save():
        write_json(out, res)

    def log(k, d):
        res[k] = d
        print(k, d, flush=True)
        save()

    parts = os.environ.get("XID_PARTS", "stage1,map,vmap").split(",")
    more = [int(x) for x in os.environ.get("XID_VMAP_MORE", "4096").split(",") if x]
    res["parts"], res["vmap_more"] = parts, more
    t0 = time.perf_counter()
    sim = rollout.make_simulator(v)
    devs = tuple(jax.local_devices())
    batch = max(sweep.MIN_BATCH, min(sweep.default_batch(sim, analysis, devs), grid.n_cells))
    ev = sweep.make_evaluator(sim, grid, analysis, batch=batch, devices=devs)
    vals = ev.pad(grid.cell_values())
    step = ev.step_cells
    res["build_s"] = time.perf_counter() - t0
    res["cells_per_step"] = step
    if "stage1" in parts:
        f1 = ev.stage1()
        x = ev._compiled["put"](np.asarray(vals[:step], ev.base.height.dtype))
        t0 = time.perf_counter()
        c1 = f1.lower(x).compile()
        t1 = time.perf_counter()
        o1 = jax.block_until_ready(c1(x))
        t2 = time.perf_counter()
        log("stage1", {"compile_s": t1 - t0, "run_s": t2 - t1})
        xu, xy = np.asarray(o1["exc_u"]), np.asarray(o1["exc_y"])
        del o1

    exc = analysis.excitation

    def records(values):
        d = jax.vmap(lambda v_: apply_values(sim, ev.base, ev.names, v_))(values)
        return jax.vmap(lambda d_: excitation.excite(sim, d_, exc, ev.steps_exc))(d)

    xe = jax.device_put(np.asarray(vals[:step], ev.base.height.dtype), devs[0])
    t0 = time.perf_counter()
    ce = jax.jit(records).lower(xe).compile()
    t1 = time.perf_counter()
    xr = jax.block_until_ready(ce(xe))
    t2 = time.perf_counter()
    log("experiment", {"compile_s": t1 - t0, "run_s": t2 - t1, "steps_per_period":
                       ev.steps_exc, "records": exc.records,
                       "periods": exc.periods})
    if "stage1" not in parts:  # the same records, from the experiment program
        xu, xy = (np.asarray(a) for a in xr)
    del xr
    res["exc_shapes"] = [list(xu.shape), list(xy.shape)]

    opts = analysis.identify_options()
    dt = ev.dt_exc

    def ident(n, tag):
        u, y = jnp.asarray(xu[:n]), jnp.asarray(xy[:n])
        t0 = time.perf_counter()
        r = jax.block_until_ready(identification.identify_excited(u, y, dt, opts))
        t1 = time.perf_counter()
        r = jax.block_until_ready(identification.identify_excited(u, y, dt, opts))
        t2 = time.perf_counter()
        up, yp, _, _, _ = identification._prepare(u, y, dt, opts)
        fac = identification._stage_factor(opts.rows(yp.shape[-1]), opts.detrend, True)
        jax.block_until_ready(fac(up, yp))
        t3 = time.perf_counter()
        jax.block_until_ready(fac(up, yp))
        t4 = time.perf_counter()
        log(tag, {"cells": n, "first_call_s": t1 - t0, "second_call_s": t2 - t1,
                  "factor_stage_s": t4 - t3, "per_cell_ms": (t2 - t1) / n * 1e3,
                  "projected_4096_s": (t2 - t1) / n * 4096})
        return {k: np.asarray(a) for k, a in r.items()}

    n = min(subset, xu.shape[0])
    r_map = ident(n, "identify_lax_map") if "map" in parts else None
    if "vmap" not in parts:
        return
    per_cell0 = identification._per_cell

    def per_cell_vmap(f, batched):
        return jax.jit(jax.vmap(f)) if batched else jax.jit(f)

    identification._per_cell = per_cell_vmap
    identification._stage_factor.cache_clear()
    identification._stage_order.cache_clear()
    try:
        r_vm = ident(n, "identify_vmap")
        if r_map is not None:
            both = np.isfinite(r_map["rho_id"]) & np.isfinite(r_vm["rho_id"])
            log("vmap_vs_lax_map", {
                "rho_max_abs_diff": float(np.abs(r_map["rho_id"] - r_vm["rho_id"])[both]
                                          .max()) if both.any() else None,
                "orders_equal": bool(np.array_equal(r_map["order_id"], r_vm["order_id"])),
                "verdicts_equal": bool(np.array_equal(r_map["verdict_id"],
                                                      r_vm["verdict_id"]))})
        for nv in more:
            ident(min(nv, xu.shape[0]), f"identify_vmap_{nv}")
    finally:
        identification._per_cell = per_cell0
        identification._stage_factor.cache_clear()
        identification._stage_order.cache_clear()


if __name__ == "__main__":
    if "-h" in sys.argv[1:] or "--help" in sys.argv[1:]:
        print(__doc__.split("\n", 1)[0], "\n\nusage: gpu_xid_split.py OUT.json "
              "[SUBSET [N [--set ...]]] | OUT.json --smoke")
        raise SystemExit(0)
    if sys.argv[2:3] == ["--smoke"]:
        main(sys.argv[1], 2, 2, extra=["--set", "sim.duration=20"])
    else:
        main(sys.argv[1], *(int(x) for x in sys.argv[2:4]), extra=sys.argv[4:])
