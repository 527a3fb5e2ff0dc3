"""A stability map with the time split by stage (`map_stages`, suite ``map``): the sweep's
rollout + reduction, the identification's Hankel / QR / SVD / realisation, eigenvalues,
the orbit solve and monodromy, host transfer and store, each a separately jitted function,
next to the sweep's own `hphjax.sweep.Evaluator.evaluate` of the same cells."""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from hphjax import sweep
from hphjax.analysis import linalg, orbit, sysid, sysid_data
from hphjax.model.api import shard_batch
from hphjax.sweep.files import atomic_write_npz
from hphjax.sweep.grid import apply_values
from hphjax_bench.timing import best_of

if TYPE_CHECKING:
    from hphjax.model.rollout import Simulator


def _bmap(fused: bool) -> Callable[[Callable], Callable]:
    return jax.vmap if fused else (lambda f: lambda x: jax.lax.map(f, x))


def _lax_map(f: Callable) -> Callable:
    """f over the leading axis of its arguments with ``lax.map`` (one cell at a time)."""
    return lambda *args: jax.lax.map(lambda t: f(*t), args)


def _id_stages(i_rows: int, order: int, dt_sample: float) -> tuple[Callable, ...]:
    """The identification's stages, one cell each: ``(hankel, qr, svd, realise, eig)``."""

    def hankel(u: jax.Array, y: jax.Array
               ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        # sysid._factor, steps 1 (pre-processing and Hankel rows)
        T, m = u.shape
        l = y.shape[1]
        ok_u, ok_y = sysid_data._channel_ok(u, y, True)
        ok = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(y)) & jnp.all(ok_u) & \
            jnp.any(ok_y)
        su = jnp.where(ok_u, jnp.std(sysid_data._detrend(u, True), axis=0), 1.0)
        sy = jnp.where(ok_y, jnp.std(sysid_data._detrend(y, True), axis=0), 1.0)
        u, y = u / su, y / sy
        i = i_rows
        j = T - 2 * i + 1
        hu = sysid_data._block_hankel(u, 2 * i, j)
        hy = sysid_data._block_hankel(y, 2 * i, j)
        mi, li = m * i, l * i
        h = jnp.concatenate([hu[mi:], hu[:mi], hy[:li], hy[li:]], axis=0)
        h = sysid_data._detrend(h.T, True).T / math.sqrt(j)
        return h, su, sy, ok

    def qr(h: jax.Array) -> jax.Array:
        return jnp.linalg.qr(h.T, mode="r").T

    def svd(L: jax.Array, m: int) -> tuple[jax.Array, jax.Array]:
        i = i_rows
        l = L.shape[0] // (2 * i) - m
        mi, li = m * i, l * i
        c = 2 * mi + li
        return linalg._svd(L[c:, mi:c])  # as sysid._factor: LAPACK on the CPU, else Jacobi

    def realise(L: jax.Array, U: jax.Array, s: jax.Array, su: jax.Array, sy: jax.Array,
                ok: jax.Array) -> sysid.StateSpace:
        A, B, C, D, sv = sysid._finish(sysid._Factor(L, U, s, su, sy, ok), order, i_rows)
        return sysid.StateSpace(A, B, C, D, sv, dt=dt_sample)

    def eig(ss: sysid.StateSpace, ok: jax.Array) -> jax.Array:
        valid = sysid.is_valid(ss) & ok
        z = jnp.linalg.eigvals(jnp.where(valid, ss.A, jnp.zeros_like(ss.A)))
        z = z[jnp.argsort(-jnp.abs(z))]
        return jnp.where(valid, jnp.max(jnp.abs(z)), jnp.nan)

    return hankel, qr, svd, realise, eig


def _floquet_stages(sim: Simulator, ev: sweep.Evaluator, a: sweep.Analysis
                    ) -> tuple[Callable, Callable]:
    """The Floquet stages over a batch of cell values: ``(orbit_solve, monodromy)``."""

    fo = a.floquet
    assert fo is not None
    fl_opts = orbit.Options(settle_periods=ev.settle_periods, max_iter=fo.newton)

    def s_orbit(x: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        def one(v: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
            d0, start = ev.floquet_start(apply_values(sim, ev.base, ev.names, v))
            xs, res, k = orbit.solve(sim, d0, ev.steps_fl, orbit.start_state(sim, d0, start),
                                     fl_opts)
            return xs, res, k
        return _bmap(ev.fused)(one)(x)

    def s_monodromy(x: jax.Array, xs: jax.Array, res: jax.Array, k: jax.Array
                    ) -> tuple[jax.Array, jax.Array]:
        def one(args: tuple[jax.Array, jax.Array, jax.Array, jax.Array]
                ) -> tuple[jax.Array, jax.Array]:
            v, xs, res, k = args
            d0, _ = ev.floquet_start(apply_values(sim, ev.base, ev.names, v))
            fl = orbit.floquet_at(sim, d0, xs, ev.steps_fl, residual=res, iterations=k,
                                  orbit_tol=fo.residual_tol,
                                  neutral_tol=fo.neutral_tol)
            return fl.radius, fl.multipliers
        if ev.fused:
            return jax.vmap(lambda *z: one(z))(x, xs, res, k)
        return jax.lax.map(one, (x, xs, res, k))

    return s_orbit, s_monodromy


def _stage_timer(stages: dict[str, dict], repeat: int) -> Callable:
    """``run(name, fn, *args)``: time stage ``name`` into ``stages``, return its output."""

    def run(name: str, fn: Callable, *args: Any, reps: int = repeat) -> Any:
        """Compile once (first call), then best-of-``reps`` per device step, summed."""
        st = stages.setdefault(name, {"compile_s": 0.0, "run_s": 0.0, "calls": 0})
        if "c" not in st:
            t0 = time.perf_counter()
            st["c"] = jax.jit(fn).lower(*args).compile()
            st["compile_s"] = time.perf_counter() - t0
            jax.block_until_ready(st["c"](*args))  # warm-up
        best, out = best_of(st["c"], *args, repeat=reps)
        st["run_s"] += best
        st["calls"] += 1
        return out

    return run


def _add_wall(stages: dict[str, dict], name: str, t0: float) -> None:
    """Add the wall time since ``t0`` to stage ``name`` (one more call)."""
    st = stages.setdefault(name, {"compile_s": 0.0, "run_s": 0.0, "calls": 0})
    st["run_s"] += time.perf_counter() - t0
    st["calls"] += 1


def _end_to_end(ev: sweep.Evaluator, values: np.ndarray, tmp: Path, rho_staged: np.ndarray) -> dict:
    """Time the sweep's own `Evaluator.evaluate` (and store) of the same cells."""
    n = values.shape[0]
    t0 = time.perf_counter()
    r1 = ev.evaluate(values)
    t1 = time.perf_counter()
    r2 = ev.evaluate(values)
    t2 = time.perf_counter()
    t3 = time.perf_counter()
    atomic_write_npz(tmp / "e2e.npz", r2)
    t4 = time.perf_counter()
    del r1
    both = np.isfinite(rho_staged) & np.isfinite(r2["rho_id"])
    return {
        "first_call_s_incl_compile": t1 - t0, "run_s": t2 - t1, "store_s": t4 - t3,
        "cells_per_s": n / (t2 - t1 + t4 - t3),
        "cells_per_s_incl_compile": n / (t1 - t0 + t4 - t3),
        "rho_id_staged_vs_sweep_max_abs": float(np.abs(rho_staged - r2["rho_id"])[both]
                                                .max()) if both.any() else None}


def _report(progress: Callable[[str], None], stages: dict[str, dict], res_out: dict) -> None:
    """Report the stage times and the cell rates through ``progress``."""
    n = res_out["cells"]
    progress(f"map: {n} cells, stages " + ", ".join(
        f"{k} {v['run_s']:.3f} s" for k, v in stages.items()))
    e = res_out.get("end_to_end")
    progress(f"map: {res_out['cells_per_s_stages']:.2f} cells/s (stage sum)"
             + (f", {e['cells_per_s']:.2f} cells/s end to end (first call incl. compile "
                f"{e['first_call_s_incl_compile']:.1f} s)" if e else ""))


def map_stages(sim: Simulator, grid_specs: Sequence[str], analysis: sweep.Analysis | None = None,
               batch: int | None = None, devices: Sequence[jax.Device] | None = None,
               repeat: int = 1, id_forms: Sequence[str] | None = None,
               end_to_end: bool = True, progress: Callable[[str], None] | None = None
               ) -> dict:
    """A stability map with the time split by stage (suite ``map``).

    Each stage is its own jitted function, timed with ``block_until_ready`` over every
    device step of the map (``batch`` cells per device; the sweep's layout): ``rollout``
    (vmapped rollouts + the reduction to u/y and figures of merit, sharded as the sweep's
    stage 1), identification split into ``id_hankel`` (detrend, scale, block Hankel),
    ``id_qr`` (the LQ factor), ``id_svd`` (SVD of L32), ``id_realise`` (least squares to
    A, B, C, D), ``eig`` (eigenvalues of A, sort, radius); with ``analysis.floquet``
    ``orbit_solve`` (trim + damped Newton, `hphjax.analysis.orbit.solve`) and ``monodromy``
    (`hphjax.analysis.orbit.floquet_at`: jacfwd through one period, multipliers); ``host_transfer``
    (``jax.device_get`` of every output) and ``store`` (the sweep's atomic chunk write).
    Identification runs on one device as the sweep does, batched as ``id_forms``:
    ``map`` (``lax.map``, the CPU sweep) and/or ``vmap`` (the fused GPU sweep).
    ``end_to_end``: also the sweep's own `Evaluator.evaluate` of the same cells.

    Returns per stage compile_s and run_s (summed over device steps), cells, cells/s of
    the stage sum and of the end-to-end path, and the identified radius difference between
    the staged and the sweep's path (round-off, see README).
    """
    analysis = sweep.Analysis(thumb_samples=0) if analysis is None else analysis
    grid = sweep.make_grid(list(grid_specs))
    devices = tuple(jax.local_devices() if devices is None else devices)
    if batch is None:  # as `hphjax.sweep.run_sweep`: sized to memory, no more than the grid needs
        batch = max(sweep.MIN_BATCH, min(sweep.default_batch(sim, analysis, devices),
                                         -(-grid.n_cells // len(devices))))
    ev = sweep.make_evaluator(sim, grid, analysis, batch=batch, devices=devices)
    values = grid.cell_values()
    n = values.shape[0]
    step = ev.step_cells
    vals = ev.pad(values)
    n_pad = vals.shape[0]
    dtype = ev.base.height.dtype
    forms = tuple(id_forms) if id_forms else (("vmap",) if ev.fused else ("map",))
    order = analysis.order
    i_rows = sysid.default_block_rows(order)
    dev0 = ev.devices[0]
    def mesh_f(f: Callable, devices: Sequence[jax.Device]
               ) -> tuple[Callable, Callable]:  # the sweep's mesh: shard_map on any device count
        return shard_batch(f, devices, always=True)

    def s_rollout(x: jax.Array) -> tuple[dict[str, jax.Array], jax.Array, jax.Array]:
        designs = jax.vmap(lambda v: apply_values(sim, ev.base, ev.names, v))(x)
        trs = jax.vmap(sim.rollout)(designs)
        out, u, y = jax.vmap(ev._reduce)(trs, designs)
        return out, u, y

    hankel, qr, svd, realise, eig = _id_stages(i_rows, order, ev.dt_sample)
    a = analysis
    stages: dict[str, dict] = {}
    run = _stage_timer(stages, repeat)

    ro, put = mesh_f(s_rollout, list(ev.devices))
    if a.floquet is not None:
        s_orbit, s_monodromy = _floquet_stages(sim, ev, a)
        orb, _ = mesh_f(s_orbit, list(ev.devices))
        mono, _ = mesh_f(lambda x, xs, r, k: s_monodromy(x, xs, r, k), list(ev.devices))
    m_in = len(ev.input_rotors)
    rho_staged = []
    tmp = Path(tempfile.mkdtemp(prefix="hphjax_bench_map_"))
    for s0 in range(0, n_pad, step):
        x = put(jnp.asarray(vals[s0:s0 + step], dtype))
        out, u, y = run("rollout", ro, x)
        u1, y1, ok1 = (jax.device_put(z, dev0) for z in (u, y, out["finite"]))
        for form in forms:
            bm = jax.vmap if form == "vmap" else _lax_map
            sfx = "" if form == forms[0] else f"[{form}]"
            h, su, sy, okf = run("id_hankel" + sfx, bm(hankel), u1, y1)
            L = run("id_qr" + sfx, bm(qr), h)
            U, s = run("id_svd" + sfx, bm(lambda L: svd(L, m_in)), L)
            ss = run("id_realise" + sfx, bm(realise), L, U, s, su, sy, okf & ok1)
            rho = run("eig" + sfx, bm(eig), ss, okf & ok1)
            if form == forms[0]:
                rho_staged.append(rho)
        res = {"rho_id": rho_staged[-1], **out}
        if a.floquet is not None:
            xs, r, k = run("orbit_solve", orb, x)
            rfl, mu = run("monodromy", mono, x, xs, r, k)
            res.update(rho_fl=rfl, floquet_mu=mu)
        t0 = time.perf_counter()
        host = {k: np.asarray(v) for k, v in jax.device_get(res).items()}
        _add_wall(stages, "host_transfer", t0)
        t0 = time.perf_counter()
        atomic_write_npz(tmp / f"chunk_{s0 // step:05d}.npz", host)
        _add_wall(stages, "store", t0)
    for st in stages.values():
        st.pop("c", None)
    main_stages = [k for k in stages if "[" not in k]
    total_run = sum(stages[k]["run_s"] for k in main_stages)
    total_compile = sum(stages[k]["compile_s"] for k in main_stages)
    for k, st in stages.items():
        st["fraction_of_run"] = st["run_s"] / total_run if "[" not in k and total_run else None
    res_out = {"grid": list(grid_specs), "cells": n, "cells_padded": n_pad,
               "batch_per_device": ev.batch, "devices": len(ev.devices), "fused": ev.fused,
               "id_forms": list(forms), "floquet": a.floquet is not None,
               "floquet_steps": ev.steps_fl,
               "n_steps": sim.n_steps, "timing_method": (
                   "each stage a separately jitted function, compiled once "
                   "(jit.lower.compile), then timed per device step with "
                   "jax.block_until_ready (best of repeat), summed over the map's steps"),
               "stages": stages, "stage_run_s": total_run, "stage_compile_s": total_compile,
               "cells_per_s_stages": n / total_run if total_run else None}
    rho_staged = np.concatenate([np.asarray(r) for r in rho_staged])[:n]
    if end_to_end:
        res_out["end_to_end"] = _end_to_end(ev, values, tmp, rho_staged)
    for f in tmp.iterdir():
        f.unlink()
    tmp.rmdir()
    if progress:
        _report(progress, stages, res_out)
    return res_out
