"""The MJX rollout against the plain-MuJoCo-C peers, side by side in one run (`peers`, suite
``peers``), and the C peer's trajectory checked against the MJX rollout (`check_c_peer`,
within `PEER_TOL`). The peers are `hphjax_bench.peers_c` (numpy loads) and
`hphjax_bench.peers_numba`.

numba is optional (the ``bench`` extra): `peers` imports it where it runs the numba
variants, after checking that it is installed.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable
from typing import TYPE_CHECKING

import jax
import numpy as np

from hphjax_bench.peers_c import (
    bare_rollout,
    initial_states,
    lockstep_profile,
    lockstep_rollout,
    naive_rollout,
)
from hphjax_bench.peers_numba import NUMBA_LAYOUTS, numba_loads, numba_lockstep_rollout
from hphjax_bench.peers_numpy import numpy_loads
from hphjax_bench.throughput import mjx_bare_row, mjx_rollout_row
from hphjax_bench.timing import batch_designs, round_steps

if TYPE_CHECKING:
    from collections.abc import Sequence

    from hphjax.model.rollout import Simulator
    from hphjax_bench.peers_numpy import NumpyLoads

# Tolerance of the C peer's trajectory against the MJX rollout, max |qpos| difference (m,
# rad) after ``check_steps`` (200) steps, float64: the numpy and XLA programs evaluate the
# same formulas in another order and with other libm routines (arctan2, exp, sqrt: a few
# ulp), i.e. ~1e-16 relative per force per step; the spin-up dynamics amplify it at most
# ~100x over 200 steps on the Gamera (measured: 1.4e-14). 1e-10 leaves four decades of
# margin and is still eight decades below a real modelling difference (one step of lag in
# the loads moves qpos by ~1e-3 within 200 steps).
PEER_TOL = 1e-10


def check_c_peer(sim: Simulator, steps: int = 200, batch: int = 2) -> dict:
    """The C peer (naive loop, numpy loads) against the MJX rollout, step by step.

    Returns: max_abs_qpos_diff (over ``steps`` steps and ``batch`` designs), tol
    (`PEER_TOL`), ok, moved (m, the carrier's largest displacement: the check means
    something only if the vehicle moved), lockstep_max_abs_diff (final qpos)."""
    designs = batch_designs(sim, batch)
    q0, v0, pid0 = initial_states(sim, designs)
    loads = numpy_loads(sim)
    f = jax.jit(jax.vmap(lambda d: sim.rollout(d, n_steps=steps, sample_every=1,
                                               checkpoint=False).qpos))
    qj = np.asarray(f(designs))  # (B, steps + 1, nq)
    err = 0.0
    for b in range(batch):
        r = naive_rollout(sim, loads, q0[b], v0[b], (pid0[0][b], pid0[1][b]), steps,
                             record=True)
        err = max(err, float(np.abs(r["qpos_steps"] - qj[b, 1:]).max()))
    ls = lockstep_rollout(sim, loads, q0, v0, pid0, steps)
    err_ls = float(np.abs(ls["qpos"] - qj[:, -1]).max())
    moved = float(np.abs(qj[:, -1, :3] - qj[:, 0, :3]).max()) if sim.index.carrier_free \
        else float(np.abs(qj[:, -1] - qj[:, 0]).max())
    return {"steps": steps, "batch": batch, "max_abs_qpos_diff": err,
            "lockstep_max_abs_diff": err_ls, "tol": PEER_TOL,
            "ok": bool(err < PEER_TOL and err_ls < PEER_TOL), "moved": moved}


def _numba_peers(sim: Simulator, loads: NumpyLoads, q0: np.ndarray, v0: np.ndarray,
                 pid0: tuple[np.ndarray, np.ndarray], steps: int, repeat: int,
                 final: np.ndarray, lock: dict) -> tuple[dict, dict[str, dict]]:
    """The numba lockstep variants (layouts x thread counts): ``(info, runs by row name)``;
    ``info`` says why they were skipped where numba is missing or the loads don't fit."""
    info: dict
    numba_runs: dict[str, dict] = {}
    if importlib.util.find_spec("numba") is None:
        info = {"skipped": "numba is not installed (pip install 'hphjax[bench]')"}
    else:
        try:
            nl = numba_loads(loads)
        except ValueError as e:
            info = {"skipped": str(e)}
        else:
            import numba  # noqa: PLC0415 - optional (see the module docstring)

            info = {"threading_layer": None, "variants": {}}
            for layout in NUMBA_LAYOUTS:
                for th in dict.fromkeys((numba.config.NUMBA_NUM_THREADS, 1)):
                    nb = min((numba_lockstep_rollout(sim, loads, q0, v0, pid0, steps,
                                                     nl=nl, layout=layout, threads=th)
                              for _ in range(max(1, repeat))), key=lambda r: r["wall_s"])
                    name = f"c_lockstep_numba_{layout}_{nb['threads']}t"
                    numba_runs[name] = nb
                    info["variants"][name] = {
                        "layout": layout, "threads": nb["threads"],
                        "compile_s": nb["compile_s"],
                        "final_pos_mjx_vs_numba": float(np.abs(nb["qpos"][:, :3] - final)
                                                        .max())
                        if sim.index.carrier_free else None,
                        "final_qpos_numpy_vs_numba": float(np.abs(nb["qpos"] - lock["qpos"])
                                                           .max())}
            try:
                info["threading_layer"] = numba.threading_layer()
            except ValueError:  # no parallel region ran
                pass
    return info, numba_runs


def peers(sim: Simulator, batch: int = 64, steps: int = 2000, repeat: int = 2,
          devices: Sequence[jax.Device] | None = None,
          naive_steps: int | None = None, check_steps: int = 200, bare_mjx: bool = True,
          progress: Callable[[str], None] | None = None) -> dict:
    """MJX vs the plain-C peers at one batch, side by side in one run (suite ``peers``).

    The naive peer runs one vehicle (its rate per vehicle does not depend on the batch);
    the lockstep peers (numpy; numba when installed, in both layouts of
    `hphjax_bench.peers_numba.numba_lockstep_rollout` with numba's threads and with one thread:
    ``numba`` holds each variant's compile time and final-position differences, the best
    variant and the threading layer, or why it was skipped) and ``mujoco.rollout``
    (no aero) run ``batch`` vehicles; MJX runs
    ``batch`` vehicles on ``devices``. Rates are simulated vehicle-seconds per wall second.
    Returns rows per peer, ``ratios`` (MJX / peer) and the trajectory ``check``; with
    ``bare_mjx`` also the diagnostic row ``mjx_no_aero`` (`mjx_bare_row`) and
    ``mjx_loads_fraction`` (1 - its time / the full step's time).
    """
    steps = round_steps(sim, steps)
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
    q0, v0, pid0 = initial_states(sim, designs)
    loads = numpy_loads(sim)
    ns = steps if naive_steps is None else int(naive_steps)
    naive = min((naive_rollout(sim, loads, q0[0], v0[0], (pid0[0][0], pid0[1][0]), ns)
                 for _ in range(max(1, repeat))), key=lambda r: r["wall_s"])
    lock = min((lockstep_rollout(sim, loads, q0, v0, pid0, steps)
                for _ in range(max(1, repeat))), key=lambda r: r["wall_s"])
    out["numba"], numba_runs = _numba_peers(sim, loads, q0, v0, pid0, steps, repeat, final,
                                            lock)
    # the lockstep peer ran the same vehicles as MJX: same final positions
    final_diff = float(np.abs(lock["qpos"][:, :3] - final).max()) if sim.index.carrier_free \
        else None
    prof = lockstep_profile(sim, loads, q0, v0, pid0, max(1, steps // 4))
    bare = bare_rollout(sim, q0, v0, steps)
    mjx_bare = mjx_bare_row(sim, B, steps, repeat, devices) if bare_mjx else None

    def row(name: str, vehicles: int, n: int, wall: float, **kw: object) -> dict:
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
