"""The benchmark suite behind ``hphjax bench``: each benchmark a function
returning a JSON-able dict; `plot_suite` draws the figures.

* `rollout_throughput`: the forward MJX rollout (BEMT every step) vs batch: steps/s and
  simulated vehicle-seconds per wall second; compile time apart from run time.
* `peers`: the MJX rollout against the plain-MuJoCo-C peers of `hphjax.bench_peers` (a
  Python loop with a numpy BEMT; B ``MjData`` in lockstep with one vectorised numpy call per
  step; with numba installed, the same lockstep compiled by numba, parallel over vehicles
  and elements; ``mujoco.rollout`` without aero as the ceiling of C stepping), side by side
  in one run, same vehicle, same loads; the C peer's trajectory is checked against the MJX
  rollout, and the host's load average is recorded before and after (the peers share it).
* `map_stages`: a stability map with the time split by stage: every stage a separately
  jitted function timed with ``block_until_ready`` (rollout + reduction, identification:
  Hankel / QR / SVD / realisation, eigenvalues, orbit solve, monodromy + multipliers, host
  transfer, store), next to the sweep's own `hphjax.sweep.Evaluator.evaluate`.
* `grad_cost`: the vmapped spectral-radius gradient (`hphjax.optimize.gradients.floquet_grad_fn`)
  against the forward evaluation of the same cells: time and XLA temp memory
  (``compiled.memory_analysis()``).
* `scaling`: cost vs batch, elements per blade (the simulator rebuilt), simulated time and
  devices.
* `step_profile`: where one rollout step's time goes, op by op: the compiled rollout run
  under ``jax.profiler``, each XLA op's (fusion's) time per vehicle-step with the hphjax /
  MJX functions whose code it holds (from the compiled module's stack frames), and the
  shares by source file.

Timings: ``compile_s`` is ``jit(...).lower(...).compile()`` (with JAX's persistent cache a
second run may read it from disk); ``run_s`` is the best of ``repeat`` calls after a
warm-up call, each ended by ``jax.block_until_ready``.
"""

from __future__ import annotations

import importlib.util
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

SUITES = ("rollout", "peers", "map", "grad", "scaling", "profile")


# --------------------------------------------------------------------------- helpers


def device_info(devices=None) -> dict:
    """Platform, ``device_kind`` and count of the devices a benchmark runs on."""
    import jax

    devs = list(jax.local_devices() if devices is None else devices)
    d = devs[0]
    return {"platform": d.platform, "device_kind": getattr(d, "device_kind", "") or "",
            "device_count": len(devs), "device": f"{d.platform}:{d.device_kind}".rstrip(":"),
            "jax": jax.__version__, "x64": bool(jax.config.jax_enable_x64)}


def _best_of(c: Callable, *args, repeat: int = 2) -> tuple[float, object]:
    """(best wall s, output) of ``repeat`` calls of a compiled ``c(*args)``, each to
    ``block_until_ready`` (no warm-up: the caller's)."""
    import jax

    best, out = math.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = jax.block_until_ready(c(*args))
        best = min(best, time.perf_counter() - t0)
    return best, out


def _timed(fn: Callable, *args, repeat: int = 2) -> tuple[float, float, object]:
    """(compile_s, best run_s, output) of ``jit(fn)(*args)``; one warm-up call."""
    import jax

    t0 = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    t1 = time.perf_counter()
    jax.block_until_ready(c(*args))
    best, out = _best_of(c, *args, repeat=repeat)
    return t1 - t0, best, out


def batch_designs(sim, batch: int, spread_rad: float = 0.05):
    """A `Design` batch (B on every leaf): the vehicle's design with initial roll spread
    over +-``spread_rad`` (every lane its own trajectory; the cost does not depend on it)."""
    import jax
    import jax.numpy as jnp

    base = sim.default_design()
    rolls = jnp.linspace(-spread_rad, spread_rad, batch).astype(base.height.dtype)
    return jax.vmap(lambda a: base.replace(attitude=base.attitude.at[0].set(a)))(rolls)


def _round_steps(sim, steps: int) -> int:
    every = sim.sample_every
    return max(every, steps // every * every)


# --------------------------------------------------------------------------- 1. rollout


def mjx_rollout_row(sim, batch: int, steps: int, repeat: int = 2, devices=None) -> dict:
    """Forward MJX rollout of ``batch`` vehicles for ``steps`` steps (vmap, sharded over
    ``devices``): one table row (batch rounded up to a multiple of the device count).

    Returns: batch, devices, steps, compile_s, run_s, steps_per_s (vehicle-steps / s),
    vehicle_s_per_s (simulated vehicle-seconds per wall second), final_pos (B, 3) numpy.
    """
    import jax

    devs = list(jax.local_devices()[:1] if devices is None else devices)
    nd = len(devs)
    gb = -(-int(batch) // nd) * nd
    steps = _round_steps(sim, steps)
    designs = batch_designs(sim, gb)

    def f(d):
        tr = jax.vmap(lambda x: sim.rollout(x, n_steps=steps))(d)
        return tr.pos[:, -1]

    from hphjax.model.api import shard_batch

    f, put = shard_batch(f, devs)
    designs = put(designs)
    c, r, out = _timed(f, designs, repeat=repeat)
    return {"batch": gb, "devices": nd, "steps": steps, "compile_s": c, "run_s": r,
            "steps_per_s": gb * steps / r, "vehicle_s_per_s": gb * steps * sim.dt / r,
            "per_device_batch": gb // nd, "final_pos": np.asarray(out)}


def mjx_bare_row(sim, batch: int, steps: int, repeat: int = 2, devices=None) -> dict:
    """Diagnostic: the MJX step of the same model with no applied loads (no BEMT, ground or
    PID; MJX's own Euler), as `mjx_rollout_row`: what the multibody step alone costs."""
    import jax

    from hphjax.model._mjx import mjx

    devs = list(jax.local_devices()[:1] if devices is None else devices)
    nd = len(devs)
    gb = -(-int(batch) // nd) * nd
    designs = batch_designs(sim, gb)

    def one(d):
        mx, _ = sim.model(d)
        data = sim.init_state(mx, d).data

        def body(x, _):
            x = mjx.fwd_velocity(mx, mjx.fwd_position(mx, x))
            x = mjx.fwd_acceleration(mx, mjx.fwd_actuation(mx, x))
            return mjx.euler(mx, x.replace(qacc=x.qacc_smooth)), None

        data, _ = jax.lax.scan(body, data, None, length=steps)
        return data.qpos[:3]

    from hphjax.model.api import shard_batch

    f, put = shard_batch(jax.vmap(one), devs)
    c, r, _ = _timed(f, put(designs), repeat=repeat)
    return {"batch": gb, "devices": nd, "steps": steps, "compile_s": c, "run_s": r,
            "steps_per_s": gb * steps / r, "vehicle_s_per_s": gb * steps * sim.dt / r}


def rollout_throughput(sim, batches: Sequence[int], steps: int = 2000, repeat: int = 2,
                       devices=None, progress: Callable[[str], None] | None = None) -> dict:
    """Rollout throughput vs batch (suite 1). Returns {"table": [rows], "dt", "dtype",
    "best"}: rows as `mjx_rollout_row` (without positions); ``best`` the row of most
    steps/s."""
    rows = []
    for b in batches:
        row = mjx_rollout_row(sim, b, steps, repeat, devices)
        row.pop("final_pos")
        rows.append(row)
        if progress:
            progress(f"rollout: batch {row['batch']} on {row['devices']} device(s): "
                     f"{row['steps_per_s']:,.0f} steps/s, {row['vehicle_s_per_s']:,.1f} "
                     f"vehicle-s/s (compile {row['compile_s']:.1f} s)")
    best = max(rows, key=lambda r: r["steps_per_s"]) if rows else None
    return {"table": rows, "dt": sim.dt, "dtype": str(sim.default_design().height.dtype),
            "best": best}


# --------------------------------------------------------------------------- 2. peers

# Tolerance of the C peer's trajectory against the MJX rollout, max |qpos| difference (m,
# rad) after ``check_steps`` (200) steps, float64: the numpy and XLA programs evaluate the
# same formulas in another order and with other libm routines (arctan2, exp, sqrt: a few
# ulp), i.e. ~1e-16 relative per force per step; the spin-up dynamics amplify it at most
# ~100x over 200 steps on the Gamera (measured: 1.4e-14). 1e-10 leaves four decades of
# margin and is still eight decades below a real modelling difference (one step of lag in
# the loads moves qpos by ~1e-3 within 200 steps).
PEER_TOL = 1e-10


def check_c_peer(sim, steps: int = 200, batch: int = 2) -> dict:
    """The C peer (naive loop, numpy loads) against the MJX rollout, step by step.

    Returns: max_abs_qpos_diff (over ``steps`` steps and ``batch`` designs), tol
    (`PEER_TOL`), ok, moved (m, the carrier's largest displacement: the check means
    something only if the vehicle moved), lockstep_max_abs_diff (final qpos)."""
    import jax

    from hphjax import bench_peers as bp

    designs = batch_designs(sim, batch)
    q0, v0, pid0 = bp.initial_states(sim, designs)
    loads = bp.numpy_loads(sim)
    f = jax.jit(jax.vmap(lambda d: sim.rollout(d, n_steps=steps, sample_every=1,
                                               checkpoint=False).qpos))
    qj = np.asarray(f(designs))  # (B, steps + 1, nq)
    err = 0.0
    for b in range(batch):
        r = bp.naive_rollout(sim, loads, q0[b], v0[b], (pid0[0][b], pid0[1][b]), steps,
                             record=True)
        err = max(err, float(np.abs(r["qpos_steps"] - qj[b, 1:]).max()))
    ls = bp.lockstep_rollout(sim, loads, q0, v0, pid0, steps)
    err_ls = float(np.abs(ls["qpos"] - qj[:, -1]).max())
    moved = float(np.abs(qj[:, -1, :3] - qj[:, 0, :3]).max()) if sim.index.carrier_free \
        else float(np.abs(qj[:, -1] - qj[:, 0]).max())
    return {"steps": steps, "batch": batch, "max_abs_qpos_diff": err,
            "lockstep_max_abs_diff": err_ls, "tol": PEER_TOL,
            "ok": bool(err < PEER_TOL and err_ls < PEER_TOL), "moved": moved}


def peers(sim, batch: int = 64, steps: int = 2000, repeat: int = 2, devices=None,
          naive_steps: int | None = None, check_steps: int = 200, bare_mjx: bool = True,
          progress: Callable[[str], None] | None = None) -> dict:
    """MJX vs the plain-C peers at one batch, side by side in one run (suite 2).

    The naive peer runs one vehicle (its rate per vehicle does not depend on the batch);
    the lockstep peers (numpy; numba when installed, in both layouts of
    `hphjax.bench_peers.numba_lockstep_rollout` with numba's threads and with one thread:
    ``numba`` holds each variant's compile time and final-position differences, the best
    variant and the threading layer, or why it was skipped) and ``mujoco.rollout``
    (no aero) run ``batch`` vehicles; MJX runs
    ``batch`` vehicles on ``devices``. Rates are simulated vehicle-seconds per wall second.
    Returns rows per peer, ``ratios`` (MJX / peer) and the trajectory ``check``; with
    ``bare_mjx`` also the diagnostic row ``mjx_no_aero`` (`mjx_bare_row`) and
    ``mjx_loads_fraction`` (1 - its time / the full step's time).
    """
    from hphjax import bench_peers as bp

    steps = _round_steps(sim, steps)
    dt = sim.dt
    out: dict = {"batch": batch, "steps": steps, "dt": dt,
                 "load_average_before": os.getloadavg() if hasattr(os, "getloadavg") else None}
    f64 = str(sim.default_design().height.dtype) == "float64"
    out["check"] = (check_c_peer(sim, check_steps) if check_steps and f64 else
                    {"skipped": "the check needs float64 (the numpy peer is float64)"}
                    if check_steps else None)
    if progress and out["check"] and "skipped" not in out["check"]:
        c = out["check"]
        progress(f"peers: C peer vs MJX over {c['steps']} steps: max |dqpos| "
                 f"{c['max_abs_qpos_diff']:.2e} (tol {c['tol']:.0e})")
    mjx = mjx_rollout_row(sim, batch, steps, repeat, devices)
    final = mjx.pop("final_pos")
    B = mjx["batch"]
    designs = batch_designs(sim, B)
    q0, v0, pid0 = bp.initial_states(sim, designs)
    loads = bp.numpy_loads(sim)
    ns = steps if naive_steps is None else int(naive_steps)
    naive = min((bp.naive_rollout(sim, loads, q0[0], v0[0], (pid0[0][0], pid0[1][0]), ns)
                 for _ in range(max(1, repeat))), key=lambda r: r["wall_s"])
    lock = min((bp.lockstep_rollout(sim, loads, q0, v0, pid0, steps)
                for _ in range(max(1, repeat))), key=lambda r: r["wall_s"])
    numba_runs: dict[str, dict] = {}
    if importlib.util.find_spec("numba") is None:
        out["numba"] = {"skipped": "numba is not installed (pip install 'hphjax[bench]')"}
    else:
        try:
            nl = bp.numba_loads(loads)
        except ValueError as e:
            out["numba"] = {"skipped": str(e)}
        else:
            import numba

            out["numba"] = {"threading_layer": None, "variants": {}}
            for layout in bp.NUMBA_LAYOUTS:
                for th in dict.fromkeys((numba.config.NUMBA_NUM_THREADS, 1)):
                    nb = min((bp.numba_lockstep_rollout(sim, loads, q0, v0, pid0, steps,
                                                        nl=nl, layout=layout, threads=th)
                              for _ in range(max(1, repeat))), key=lambda r: r["wall_s"])
                    name = f"c_lockstep_numba_{layout}_{nb['threads']}t"
                    numba_runs[name] = nb
                    out["numba"]["variants"][name] = {
                        "layout": layout, "threads": nb["threads"],
                        "compile_s": nb["compile_s"],
                        "final_pos_mjx_vs_numba": float(np.abs(nb["qpos"][:, :3] - final)
                                                        .max())
                        if sim.index.carrier_free else None,
                        "final_qpos_numpy_vs_numba": float(np.abs(nb["qpos"] - lock["qpos"])
                                                           .max())}
            try:
                out["numba"]["threading_layer"] = numba.threading_layer()
            except ValueError:  # no parallel region ran
                pass
    # the lockstep peer ran the same vehicles as MJX: same final positions
    final_diff = float(np.abs(lock["qpos"][:, :3] - final).max()) if sim.index.carrier_free \
        else None
    prof = bp.lockstep_profile(sim, loads, q0, v0, pid0, max(1, steps // 4))
    bare = bp.bare_rollout(sim, q0, v0, steps)
    mjx_bare = mjx_bare_row(sim, B, steps, repeat, devices) if bare_mjx else None

    def row(name, vehicles, n, wall, **kw):
        return {"peer": name, "vehicles": vehicles, "steps": n, "wall_s": wall,
                "steps_per_s": vehicles * n / wall,
                "vehicle_s_per_s": vehicles * n * dt / wall, **kw}

    rows = [row("mjx", B, steps, mjx["run_s"], devices=mjx["devices"],
                compile_s=mjx["compile_s"]),
            row("c_naive_numpy", 1, ns, naive["wall_s"]),
            row("c_lockstep_numpy", B, steps, lock["wall_s"])]
    for name, nb in numba_runs.items():
        rows.append(row(name, B, steps, nb["wall_s"], threads=nb["threads"],
                        layout=nb["layout"]))
    if bare is not None:
        rows.append(row("c_mujoco_rollout_no_aero", B, steps, bare["wall_s"],
                        nthread=bare["nthread"]))
    if mjx_bare is not None:
        rows.append(row("mjx_no_aero", B, steps, mjx_bare["run_s"], devices=mjx_bare["devices"],
                        compile_s=mjx_bare["compile_s"]))
    by = {r["peer"]: r for r in rows}
    ratios = {f"mjx_over_{k}": by["mjx"]["vehicle_s_per_s"] / r["vehicle_s_per_s"]
              for k, r in by.items() if k != "mjx"}
    if numba_runs:  # the strongest C peer with loads: the fastest numba variant
        best = min(numba_runs, key=lambda k: numba_runs[k]["wall_s"])
        out["numba"]["best"] = best
        ratios["mjx_over_c_lockstep_numba_best"] = (by["mjx"]["vehicle_s_per_s"]
                                                    / by[best]["vehicle_s_per_s"])
    if "mjx_no_aero" in by:  # the share of the MJX step that is the loads (BEMT + ground + PID)
        out["mjx_loads_fraction"] = 1.0 - by["mjx_no_aero"]["wall_s"] / by["mjx"]["wall_s"]
    out["load_average_after"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    out["cpu_count"] = os.cpu_count()
    out.update(rows=rows, ratios=ratios, final_pos_mjx_vs_lockstep=final_diff,
               lockstep_profile=prof,
               targets={"mjx_over_c_naive_numpy": 60.0, "mjx_over_c_lockstep_numpy": 8.0})
    if progress:
        for r in rows:
            progress(f"peers: {r['peer']:<26} {r['vehicles']:>6} vehicles "
                     f"{r['steps_per_s']:>12,.0f} steps/s {r['vehicle_s_per_s']:>10,.1f} "
                     "vehicle-s/s")
        progress("peers: ratios " + ", ".join(f"{k} {v:.1f}x" for k, v in ratios.items()))
    return out


# --------------------------------------------------------------------------- 3. map


def _bmap(fused: bool):
    import jax

    return jax.vmap if fused else (lambda f: lambda x: jax.lax.map(f, x))


def _lax_map(f: Callable) -> Callable:
    """f over the leading axis of its arguments with ``lax.map`` (one cell at a time)."""
    import jax

    return lambda *args: jax.lax.map(lambda t: f(*t), args)


def map_stages(sim, grid_specs: Sequence[str], analysis=None, batch: int | None = None,
               devices=None, repeat: int = 1, id_forms: Sequence[str] | None = None,
               end_to_end: bool = True, progress: Callable[[str], None] | None = None
               ) -> dict:
    """A stability map with the time split by stage (suite 3).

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
    import jax
    import jax.numpy as jnp

    from hphjax import sweep
    from hphjax.analysis import linalg, orbit, sysid, sysid_data
    from hphjax.sweep.store import _atomic_write_npz

    analysis = sweep.Analysis(thumb_samples=0) if analysis is None else analysis
    grid = sweep.make_grid(list(grid_specs))
    devices = tuple(jax.local_devices() if devices is None else devices)
    if batch is None:  # as `hphjax.sweep.run`: sized to memory, no more than the grid needs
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
    from hphjax.model.api import shard_batch

    def mesh_f(f, devices):  # the sweep's mesh: shard_map on any device count
        return shard_batch(f, devices, always=True)

    def s_rollout(x):
        designs = jax.vmap(lambda v: sweep._apply_values(sim, ev.base, ev.names, v))(x)
        trs = jax.vmap(sim.rollout)(designs)
        out, u, y = jax.vmap(ev._reduce)(trs, designs)
        return out, u, y

    def hankel(u, y):  # sysid._factor, steps 1 (pre-processing and Hankel rows)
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

    def qr(h):
        return jnp.linalg.qr(h.T, mode="r").T

    def svd(L, m):
        i = i_rows
        l = L.shape[0] // (2 * i) - m
        mi, li = m * i, l * i
        c = 2 * mi + li
        return linalg._svd(L[c:, mi:c])  # as sysid._factor: LAPACK on the CPU, else Jacobi

    def realise(L, U, s, su, sy, ok):
        A, B, C, D, sv = sysid._finish(sysid._Factor(L, U, s, su, sy, ok), order, i_rows)
        return sysid.StateSpace(A, B, C, D, sv, dt=ev.dt_sample)

    def eig(ss, ok):
        valid = sysid.is_valid(ss) & ok
        z = jnp.linalg.eigvals(jnp.where(valid, ss.A, jnp.zeros_like(ss.A)))
        z = z[jnp.argsort(-jnp.abs(z))]
        return jnp.where(valid, jnp.max(jnp.abs(z)), jnp.nan)

    def fl_design(design):
        return design.replace(attitude=jnp.zeros_like(design.attitude),
                              velocity=jnp.zeros_like(design.velocity),
                              rates=jnp.zeros_like(design.rates))

    a = analysis
    fl_opts = orbit.Options(settle_periods=ev.settle_periods, max_iter=a.floquet_newton)
    start = "initial" if ev.settle_periods else "trim"

    def s_orbit(x):
        def one(v):
            d0 = fl_design(sweep._apply_values(sim, ev.base, ev.names, v))
            if ev.settle_periods and a.floquet_start_height is not None and \
                    sim.index.carrier_free:
                d0 = d0.replace(height=jnp.full_like(d0.height, a.floquet_start_height))
            xs, res, k = orbit.solve(sim, d0, ev.steps_fl, orbit.start_state(sim, d0, start),
                                     fl_opts)
            return xs, res, k
        return _bmap(ev.fused)(one)(x)

    def s_monodromy(x, xs, res, k):
        def one(args):
            v, xs, res, k = args
            d0 = fl_design(sweep._apply_values(sim, ev.base, ev.names, v))
            fl = orbit.floquet_at(sim, d0, xs, ev.steps_fl, residual=res, iterations=k,
                                  orbit_tol=a.floquet_residual_tol,
                                  neutral_tol=a.neutral_tol)
            return fl.radius, fl.multipliers
        if ev.fused:
            return jax.vmap(lambda *z: one(z))(x, xs, res, k)
        return jax.lax.map(one, (x, xs, res, k))

    stages: dict[str, dict] = {}

    def run(name, fn, *args, reps=repeat):
        """Compile once (first call), then best-of-``reps`` per device step, summed."""
        st = stages.setdefault(name, {"compile_s": 0.0, "run_s": 0.0, "calls": 0})
        if "c" not in st:
            t0 = time.perf_counter()
            st["c"] = jax.jit(fn).lower(*args).compile()
            st["compile_s"] = time.perf_counter() - t0
            jax.block_until_ready(st["c"](*args))  # warm-up
        best, out = _best_of(st["c"], *args, repeat=reps)
        st["run_s"] += best
        st["calls"] += 1
        return out

    ro, put = mesh_f(s_rollout, list(ev.devices))
    if a.floquet:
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
        if a.floquet:
            xs, r, k = run("orbit_solve", orb, x)
            rfl, mu = run("monodromy", mono, x, xs, r, k)
            res.update(rho_fl=rfl, floquet_mu=mu)
        t0 = time.perf_counter()
        host = {k: np.asarray(v) for k, v in jax.device_get(res).items()}
        st = stages.setdefault("host_transfer", {"compile_s": 0.0, "run_s": 0.0, "calls": 0})
        st["run_s"] += time.perf_counter() - t0
        st["calls"] += 1
        t0 = time.perf_counter()
        _atomic_write_npz(tmp / f"chunk_{s0 // step:05d}.npz", host)
        st = stages.setdefault("store", {"compile_s": 0.0, "run_s": 0.0, "calls": 0})
        st["run_s"] += time.perf_counter() - t0
        st["calls"] += 1
    for st in stages.values():
        st.pop("c", None)
    main_stages = [k for k in stages if "[" not in k]
    total_run = sum(stages[k]["run_s"] for k in main_stages)
    total_compile = sum(stages[k]["compile_s"] for k in main_stages)
    for k, st in stages.items():
        st["fraction_of_run"] = st["run_s"] / total_run if "[" not in k and total_run else None
    res_out = {"grid": list(grid_specs), "cells": n, "cells_padded": n_pad,
               "batch_per_device": ev.batch, "devices": len(ev.devices), "fused": ev.fused,
               "id_forms": list(forms), "floquet": a.floquet, "floquet_steps": ev.steps_fl,
               "n_steps": sim.n_steps, "timing_method": (
                   "each stage a separately jitted function, compiled once "
                   "(jit.lower.compile), then timed per device step with "
                   "jax.block_until_ready (best of repeat), summed over the map's steps"),
               "stages": stages, "stage_run_s": total_run, "stage_compile_s": total_compile,
               "cells_per_s_stages": n / total_run if total_run else None}
    rho_staged = np.concatenate([np.asarray(r) for r in rho_staged])[:n]
    if end_to_end:
        t0 = time.perf_counter()
        r1 = ev.evaluate(values)
        t1 = time.perf_counter()
        r2 = ev.evaluate(values)
        t2 = time.perf_counter()
        t3 = time.perf_counter()
        _atomic_write_npz(tmp / "e2e.npz", r2)
        t4 = time.perf_counter()
        del r1
        both = np.isfinite(rho_staged) & np.isfinite(r2["rho_id"])
        res_out["end_to_end"] = {
            "first_call_s_incl_compile": t1 - t0, "run_s": t2 - t1, "store_s": t4 - t3,
            "cells_per_s": n / (t2 - t1 + t4 - t3),
            "cells_per_s_incl_compile": n / (t1 - t0 + t4 - t3),
            "rho_id_staged_vs_sweep_max_abs": float(np.abs(rho_staged - r2["rho_id"])[both]
                                                    .max()) if both.any() else None}
    for f in tmp.iterdir():
        f.unlink()
    tmp.rmdir()
    if progress:
        progress(f"map: {n} cells, stages " + ", ".join(
            f"{k} {v['run_s']:.3f} s" for k, v in stages.items()))
        e = res_out.get("end_to_end")
        progress(f"map: {res_out['cells_per_s_stages']:.2f} cells/s (stage sum)"
                 + (f", {e['cells_per_s']:.2f} cells/s end to end (first call incl. compile "
                    f"{e['first_call_s_incl_compile']:.1f} s)" if e else ""))
    return res_out


# --------------------------------------------------------------------------- 4. gradient


def grad_cost(sim, cells: int = 2, params: str = "dihedral_deg", newton_iters: int = 8,
              steps: int | None = None, repeat: int = 1, spread: float = 1.0,
              progress: Callable[[str], None] | None = None) -> dict:
    """Batched spectral-radius gradient vs the forward evaluation of the same cells (suite 4).

    Forward: ``vmap(floquet_fn)`` -> max |mu| per cell; gradient: ``vmap(floquet_grad_fn)``
    -> (max |mu|, d max |mu| / d theta) per cell (forward mode + implicit function
    theorem, `hphjax.optimize.gradients`). ``cells`` designs with the parameters spread over
    +-``spread`` (user units) around the vehicle's values. Returns per path compile_s,
    first_run_s (the first call after the compile), run_s (best of ``repeat`` after it),
    XLA temp/argument/output bytes (``compiled.memory_analysis()``), and the
    ratios gradient / forward.
    """
    import jax
    import jax.numpy as jnp

    from hphjax.analysis import orbit
    from hphjax.optimize import gradients

    ps = gradients.parse_params(params, sim.vehicle)
    base = sim.default_design()
    steps = orbit.period_steps(sim, base) if steps is None else int(steps)
    th0 = jnp.asarray(gradients.get_values(base, ps))
    offs = jnp.linspace(-spread, spread, cells) if cells > 1 else jnp.zeros(1)
    thetas = th0[None, :] + offs[:, None].astype(th0.dtype)
    fwd1 = gradients.floquet_fn(sim, ps, steps, newton_iters)
    grd1 = gradients.floquet_grad_fn(sim, ps, steps, newton_iters)

    def fwd(th):
        return jax.vmap(lambda t: fwd1(t, base)[0]["radius"])(th)

    def grd(th):
        def one(t):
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
        best, out = _best_of(c, thetas, repeat=repeat)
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


# --------------------------------------------------------------------------- 5. scaling


def scaling(vehicle, batches: Sequence[int] = (1, 4, 16, 64), steps: int = 1000,
            elements: Sequence[int] = (), step_list: Sequence[int] = (),
            device_counts: Sequence[int] = (), batch: int = 64, repeat: int = 2,
            devices=None, rollout_rows: Sequence[dict] | None = None,
            progress: Callable[[str], None] | None = None) -> dict:
    """Cost curves of the forward rollout (suite 5): run time vs batch (or the rows of
    suite 1), vs elements per blade (``rotors.all.n_elements=N``, the simulator rebuilt),
    vs simulated time (steps) and vs device count (sharded over the first k devices).
    Each curve: rows with the x value, run_s, compile_s and run_s per simulated
    vehicle-second; ``slope`` the log-log least-squares slope of run_s (1 = linear)."""
    import jax

    from hphjax.model import rollout

    devs = list(jax.local_devices()[:1] if devices is None else devices)
    sim = rollout.make_simulator(vehicle)

    def curve(xname, xs, rowf):
        rows = []
        for x in xs:
            r = rowf(x)
            r.pop("final_pos", None)
            r[xname] = x
            r["s_per_vehicle_s"] = r["run_s"] / (r["batch"] * r["steps"] * vehicle.sim.dt)
            rows.append(r)
            if progress:
                progress(f"scaling: {xname}={x}: run {r['run_s']:.3f} s "
                         f"(compile {r['compile_s']:.1f} s)")
        ok = [r for r in rows if r["run_s"] > 0]
        slope = (float(np.polyfit(np.log([r[xname] for r in ok]),
                                  np.log([r["run_s"] for r in ok]), 1)[0])
                 if len({r[xname] for r in ok}) > 1 else None)
        return {"x": xname, "rows": rows, "slope": slope}

    out: dict = {"batch": batch, "steps": steps}
    if rollout_rows:
        rows = [dict(r, s_per_vehicle_s=r["run_s"] / (r["batch"] * r["steps"]
                                                      * vehicle.sim.dt)) for r in rollout_rows]
        ok = [r for r in rows if r["run_s"] > 0]
        slope = (float(np.polyfit(np.log([r["batch"] for r in ok]),
                                  np.log([r["run_s"] for r in ok]), 1)[0])
                 if len(ok) > 1 else None)
        out["batch_curve"] = {"x": "batch", "rows": rows, "slope": slope}
    elif batches:
        out["batch_curve"] = curve("batch", list(batches),
                                   lambda b: mjx_rollout_row(sim, b, steps, repeat, devs))
    if elements:
        def by_el(ne):
            return mjx_rollout_row(rollout.make_simulator(with_elements(vehicle, ne)), batch,
                                   steps, repeat, devs)
        out["elements_curve"] = curve("n_elements", list(elements), by_el)
    if step_list:
        out["time_curve"] = curve("steps", list(step_list),
                                  lambda n: mjx_rollout_row(sim, batch, n, repeat, devs))
        for r in out["time_curve"]["rows"]:
            r["sim_time_s"] = r["steps"] * vehicle.sim.dt
    if device_counts:
        alld = jax.local_devices()
        ks = [k for k in device_counts if k <= len(alld)]
        out["devices_curve"] = curve("devices_used", ks, lambda k: mjx_rollout_row(
            sim, batch, steps, repeat, alld[:k]))
    return out


def with_elements(vehicle, n: int):
    """The vehicle with ``--set rotors.all.n_elements=n`` applied (validated, rebuilt)."""
    from hphjax.vehicle import config

    d = config.apply_overrides(config.to_dict(vehicle), [f"rotors.all.n_elements={int(n)}"])
    return config.vehicle_from_dict(d)


# --------------------------------------------------------------------------- 6. op profile


def _hlo_sources(hlo_text: str) -> dict[str, dict]:
    """Instruction name -> {"sources": the functions its code comes from ("file.py:function",
    the innermost hphjax / mujoco frame of every instruction of its fused computation, or of
    itself, most frequent first; for an instruction without stack frames, its operands'
    sources; [] where there are none), "sources_from": "self" | "operands" | "none", "scope": its
    JAX op name inside the loop body (e.g. ``fwd_position/vmap(jit(cross))/mul``)}, for
    every instruction of an optimized HLO module's text (its FileNames / FunctionNames /
    FileLocations / StackFrames tables and op_name metadata)."""
    import re
    from collections import Counter

    def table(name: str) -> dict[int, str]:
        m = re.search(rf"^{name}\n(.*?)(?:\n\n|\Z)", hlo_text, re.S | re.M)
        return dict(re.findall(r"^(\d+) (.*)$", m.group(1), re.M)) if m else {}

    files = {int(k): v.strip('"') for k, v in table("FileNames").items()}
    funcs = {int(k): v.strip('"') for k, v in table("FunctionNames").items()}
    locs = {int(k): (int(re.search(r"file_name_id=(\d+)", v).group(1)),
                     int(re.search(r"function_name_id=(\d+)", v).group(1)))
            for k, v in table("FileLocations").items()}
    frames = {int(k): (int(re.search(r"file_location_id=(\d+)", v).group(1)),
                       int(m.group(1)) if (m := re.search(r"parent_frame_id=(\d+)", v))
                       else 0)
              for k, v in table("StackFrames").items()}

    def where(frame: int) -> str | None:
        seen = 0
        while frame in frames and seen < 64:  # innermost frame in hphjax or mujoco
            loc, frame = frames[frame][0], frames[frame][1]
            seen += 1
            f, fn = locs.get(loc, (0, 0))
            path = files.get(f, "")
            for pkg in ("hphjax/", "mujoco/"):
                if pkg in path:
                    return f"{path[path.rindex(pkg):]}:{funcs.get(fn, '?')}"
        return None

    comps: dict[str, Counter] = {}
    cur = None
    calls: dict[str, str] = {}
    names: set[str] = set()
    scope: dict[str, str] = {}
    operands: dict[str, list[str]] = {}
    for line in hlo_text.splitlines():
        if m := re.match(r"^(?:ENTRY )?%(\S+) .*\{$", line):
            cur = m.group(1)
            comps[cur] = Counter()
            continue
        if m := re.match(r"^\s+(?:ROOT )?%(\S+) = (.*)", line):
            names.add(m.group(1))
            args = m.group(2).split("), ", 1)[0]  # the operand list (before the attributes)
            operands[m.group(1)] = re.findall(r"%([\w.\-]+)", args)
            if (o := re.search(r'op_name="([^"]*)"', line)):
                scope[m.group(1)] = o.group(1).split("while/body/")[-1]
            if (c := re.search(r"calls=%([\w.\-]+)", line)):
                calls[m.group(1)] = c.group(1)
            if cur is not None and (fr := re.search(r"stack_frame_id=(\d+)", line)):
                w = where(int(fr.group(1)))
                if w:
                    comps[cur][w] += 1
                    comps.setdefault("%" + m.group(1), Counter())[w] += 1

    def own(op: str) -> Counter:
        return comps.get(calls.get(op, ""), Counter()) or comps.get("%" + op, Counter())

    out = {}
    for op in names:
        c, via = own(op), "self"
        if not c:  # e.g. a dot that an XLA pass made without metadata: its operands' sources
            c, via = sum((own(a) for a in operands.get(op, ())), Counter()), "operands"
        out[op] = {"sources": [w for w, _ in c.most_common(4)], "scope": scope.get(op, ""),
                   "sources_from": via if c else "none"}
    return out


def _norm(name: str) -> str:
    return name.replace(".", "_").replace("-", "_")


def step_profile(sim, batch: int = 32, steps: int = 200, top: int | None = 15) -> dict:
    """Where the rollout step's time goes, op by op (suite 6), on one device.

    Runs ``vmap(sim.rollout)`` of ``batch`` designs for ``steps`` steps once under
    ``jax.profiler.trace`` and sums each XLA op's event time (on CPU the thunks of the
    compiled program, on GPU its kernels). Returns ``run_s`` and ``us_per_vehicle_step``
    (best untraced call), ``traced_run_s``, ``op_us_per_vehicle_step`` (the ops' summed
    time under the profiler, which slows them: their shares are what it measures),
    ``ops``: the ``top`` ops by time (every op when ``top`` is None), each with
    ``us_per_vehicle_step`` (traced),
    ``share`` (of the ops' sum), ``calls``, ``sources`` and ``scope`` (`_hlo_sources`),
    and ``by_file``: the shares summed by the first source's file (``other``: none)."""
    import collections
    import glob

    import jax

    steps = _round_steps(sim, steps)
    designs = jax.device_put(batch_designs(sim, batch), jax.local_devices()[0])
    f = jax.jit(lambda d: jax.vmap(lambda x: sim.rollout(x, n_steps=steps))(d).pos[:, -1])
    c = f.lower(designs).compile()
    jax.block_until_ready(c(designs))
    run_s, _ = _best_of(c, designs, repeat=2)  # untraced (the profiler slows the ops down)
    sources = _hlo_sources(c.as_text())
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        with jax.profiler.trace(tmp):
            jax.block_until_ready(c(designs))
        wall = time.perf_counter() - t0
        paths = glob.glob(f"{tmp}/**/*.xplane.pb", recursive=True)
        from jax.profiler import ProfileData

        pdata = ProfileData.from_file(paths[0])
        dur: collections.Counter = collections.Counter()
        n: collections.Counter = collections.Counter()
        # the program's own ops only (not the executor's, Python's or the host's events);
        # GPU kernels are named like their instructions with "." and "-" as "_"
        # (control flow, whose events hold the ops of its body, left out)
        known = {_norm(k): k for k in sources
                 if not k.startswith(("while", "conditional", "call"))}
        for plane in pdata.planes:
            for line in plane.lines:
                for ev in line.events:
                    name = known.get(_norm(ev.name))
                    if name is not None:
                        dur[name] += ev.duration_ns
                        n[name] += 1
    vs = batch * steps
    total = sum(dur.values())
    ops = [{"name": k, "us_per_vehicle_step": v / 1e3 / vs, "share": v / total,
            "calls": n[k], **sources[k]} for k, v in dur.most_common(top)]
    by_file: collections.Counter = collections.Counter()
    for k, v in dur.items():
        src = sources[k]["sources"]
        by_file[src[0].split(":")[0] if src else "other"] += v / total
    return {"batch": batch, "steps": steps, "device": str(jax.local_devices()[0]),
            "run_s": run_s, "us_per_vehicle_step": run_s * 1e6 / vs,
            "traced_run_s": wall, "op_us_per_vehicle_step": total / 1e3 / vs,
            "ops": ops, "by_file": dict(by_file.most_common())}


# --------------------------------------------------------------------------- figures


def plot_suite(res: dict, out_dir: str | Path, prefix: str = "bench") -> list[Path]:
    """PNG figures of a suite result: ``{prefix}_scaling.png`` (log-log cost curves),
    ``{prefix}_peers.png`` (vehicle-seconds per second), ``{prefix}_profile.png`` (the
    step's top ops), ``{prefix}_map_stages.png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    dev = res.get("device", {}).get("device", "")
    sc = res.get("scaling") or {}
    curves = [c for c in (sc.get("batch_curve"), sc.get("elements_curve"),
                          sc.get("time_curve"), sc.get("devices_curve"))
              if c and len(c["rows"]) > 1]
    if not curves and res.get("rollout"):
        rows = res["rollout"]["table"]
        curves = [{"x": "batch", "rows": rows, "slope": None}]
    if curves:
        fig, axs = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.6),
                                squeeze=False)
        labels = {"batch": "batch (vehicles)", "n_elements": "elements per blade",
                  "steps": "steps (simulated time / dt)", "devices_used": "devices"}
        for ax, c in zip(axs[0], curves):
            x = np.array([r[c["x"]] for r in c["rows"]], float)
            y = np.array([r["run_s"] for r in c["rows"]], float)
            ax.loglog(x, y, "o-", label="run time (s)")
            if c["x"] in ("batch", "devices_used"):
                yv = np.array([r.get("s_per_vehicle_s", np.nan) for r in c["rows"]], float)
                ax.loglog(x, yv, "s--", label="s per vehicle-second")
            ax.set_xlabel(labels.get(c["x"], c["x"]))
            sl = c.get("slope")
            ax.set_title(f"slope {sl:.2f}" if sl is not None else "")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"hphjax rollout cost, {dev}")
        fig.tight_layout()
        p = out_dir / f"{prefix}_scaling.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    pe = res.get("peers")
    if pe and pe.get("rows"):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        names = [r["peer"] for r in pe["rows"]]
        ax.barh(names, [r["vehicle_s_per_s"] for r in pe["rows"]])
        ax.set_xscale("log")
        ax.set_xlabel("simulated vehicle-seconds per wall second")
        ax.set_title(f"batch {pe['batch']}, {pe['steps']} steps, {dev}")
        fig.tight_layout()
        p = out_dir / f"{prefix}_peers.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    pr = res.get("profile")
    if pr and pr.get("ops"):
        ops = pr["ops"][::-1]

        def label(o):  # the hphjax functions, and MJX's stage (op scope) for the step's own
            fns = [x.split(":")[-1].split(".<locals>")[0] for x in o["sources"][:2]]
            stage = o.get("scope", "").removeprefix("closed_call/").split("/")[0]
            if stage.startswith(("fwd_", "euler", "rungekutta")):
                fns = [f"mjx.{stage}", *fns[:1]]
            return f"{o['name']}  ({', '.join(dict.fromkeys(fns))})"

        fig, ax = plt.subplots(figsize=(9.0, 0.32 * len(ops) + 1.6))
        ax.barh([label(o) for o in ops], [100 * o["share"] for o in ops])
        ax.set_xlabel("share of the step's op time (%)")
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"where a step's time goes, op by op (XLA fusions)\nbatch {pr['batch']}, "
                     f"{pr['us_per_vehicle_step']:.1f} us per vehicle-step, {dev}", fontsize=9)
        fig.tight_layout()
        p = out_dir / f"{prefix}_profile.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    mp = res.get("map")
    if mp and mp.get("stages"):
        st = {k: v for k, v in mp["stages"].items() if "[" not in k}
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        ax.barh(list(st), [v["run_s"] for v in st.values()], label="run")
        ax.barh(list(st), [v["compile_s"] for v in st.values()],
                left=[v["run_s"] for v in st.values()], alpha=0.4, label="compile")
        ax.set_xlabel("s")
        ax.set_title(f"map {mp['cells']} cells: time by stage, {dev}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        p = out_dir / f"{prefix}_map_stages.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)
    return files


# --------------------------------------------------------------------------- the suite


def run_suite(vehicle, suites: Sequence[str] = ("rollout",), *, batches=(1, 64, 256),
              steps: int = 2000, repeat: int = 2, devices=None, peer_batch: int = 64,
              naive_steps: int | None = None, check_steps: int = 200,
              map_grid: Sequence[str] = ("dihedral_deg=-5:5:4",), map_analysis=None,
              map_batch: int | None = None, map_id_forms=None, grad_cells: int = 2,
              grad_params: str = "dihedral_deg", grad_newton: int = 8,
              grad_steps: int | None = None, elements: Sequence[int] = (),
              step_list: Sequence[int] = (), device_counts: Sequence[int] = (),
              scale_batch: int = 64, map_vehicle=None, map_end_to_end: bool = True,
              profile_batch: int = 32, progress: Callable[[str], None] | None = None) -> dict:
    """Run the named suites on one vehicle; one dict of every number (JSON-able).

    ``map_vehicle``: the vehicle of the map and gradient suites (default ``vehicle``;
    e.g. with ground contact off, as the thesis maps)."""
    from hphjax.model import rollout

    bad = [s for s in suites if s not in SUITES]
    if bad:
        raise ValueError(f"suite {bad[0]!r}: allowed {', '.join(SUITES)}")
    sim = rollout.make_simulator(vehicle)
    res: dict = {"vehicle": vehicle.name, "device": device_info(devices),
                 "dt": sim.dt, "dtype": str(sim.default_design().height.dtype),
                 "suites": list(suites)}
    t0 = time.perf_counter()
    if "rollout" in suites:
        res["rollout"] = rollout_throughput(sim, batches, steps, repeat, devices,
                                            progress=progress)
    if "peers" in suites:
        res["peers"] = peers(sim, peer_batch, steps, repeat, devices,
                             naive_steps=naive_steps, check_steps=check_steps,
                             progress=progress)
    msim = sim if map_vehicle is None else rollout.make_simulator(map_vehicle)
    if "map" in suites:
        res["map"] = map_stages(msim, map_grid, map_analysis, map_batch, devices, repeat=1,
                                id_forms=map_id_forms, end_to_end=map_end_to_end,
                                progress=progress)
    if "grad" in suites:
        res["grad"] = grad_cost(msim, grad_cells, grad_params, grad_newton, grad_steps,
                                max(1, repeat - 1), progress=progress)
    if "scaling" in suites:
        res["scaling"] = scaling(vehicle, batches, steps, elements, step_list, device_counts,
                                 scale_batch, repeat, devices,
                                 rollout_rows=(res.get("rollout") or {}).get("table"),
                                 progress=progress)
    if "profile" in suites:
        res["profile"] = step_profile(sim, profile_batch, min(steps, 400))
        if progress:
            p = res["profile"]
            progress(f"profile: {p['us_per_vehicle_step']:.2f} us per vehicle-step at batch "
                     f"{p['batch']}; top ops: " + ", ".join(
                         f"{o['name']} {100 * o['share']:.0f} %" for o in p["ops"][:3]))
    res["total_s"] = time.perf_counter() - t0
    return res
