"""The forward MJX rollout's cost: one timed row (`mjx_rollout_row`, and the same model
with no applied loads, `mjx_bare_row`), throughput vs batch (`rollout_throughput`, suite
``rollout``) and the cost curves vs batch, elements per blade, simulated time and device
count (`scaling`, suite ``scaling``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import jax
import numpy as np

from hphjax.model import rollout
from hphjax.model._mjx import mjx
from hphjax.model.api import shard_batch
from hphjax.vehicle import config
from hphjax.vehicle.schema import Vehicle
from hphjax_bench.timing import batch_designs, round_steps, timed

if TYPE_CHECKING:
    from hphjax.model.design import Design


def mjx_rollout_row(sim: rollout.Simulator, batch: int, steps: int, repeat: int = 2,
                    devices: Sequence[jax.Device] | None = None) -> dict:
    """Forward MJX rollout of ``batch`` vehicles for ``steps`` steps (vmap, sharded over
    ``devices``): one table row (batch rounded up to a multiple of the device count).

    Returns: batch, devices, steps, compile_s, run_s, steps_per_s (vehicle-steps / s),
    vehicle_s_per_s (simulated vehicle-seconds per wall second), final_pos (B, 3) numpy.
    """
    devs = list(jax.local_devices()[:1] if devices is None else devices)
    nd = len(devs)
    gb = -(-int(batch) // nd) * nd
    steps = round_steps(sim, steps)
    designs = batch_designs(sim, gb)

    def f(d: Design) -> jax.Array:
        tr = jax.vmap(lambda x: sim.rollout(x, n_steps=steps))(d)
        return tr.pos[:, -1]

    f, put = shard_batch(f, devs)
    designs = put(designs)
    c, r, out = timed(f, designs, repeat=repeat)
    return {"batch": gb, "devices": nd, "steps": steps, "compile_s": c, "run_s": r,
            "steps_per_s": gb * steps / r, "vehicle_s_per_s": gb * steps * sim.dt / r,
            "per_device_batch": gb // nd, "final_pos": np.asarray(out)}


def mjx_bare_row(sim: rollout.Simulator, batch: int, steps: int, repeat: int = 2,
                 devices: Sequence[jax.Device] | None = None) -> dict:
    """Diagnostic: the MJX step of the same model with no applied loads (no BEMT, ground or
    PID; MJX's own Euler), as `mjx_rollout_row`: what the multibody step alone costs."""
    devs = list(jax.local_devices()[:1] if devices is None else devices)
    nd = len(devs)
    gb = -(-int(batch) // nd) * nd
    designs = batch_designs(sim, gb)

    def one(d: Design) -> jax.Array:
        mx, _ = sim.model(d)
        data = sim.init_state(mx, d).data

        def body(x: mjx.Data, _: None) -> tuple[mjx.Data, None]:
            x = mjx.fwd_velocity(mx, mjx.fwd_position(mx, x))
            x = mjx.fwd_acceleration(mx, mjx.fwd_actuation(mx, x))
            return mjx.euler(mx, x.replace(qacc=x.qacc_smooth)), None

        data, _ = jax.lax.scan(body, data, None, length=steps)
        return data.qpos[:3]

    f, put = shard_batch(jax.vmap(one), devs)
    c, r, _ = timed(f, put(designs), repeat=repeat)
    return {"batch": gb, "devices": nd, "steps": steps, "compile_s": c, "run_s": r,
            "steps_per_s": gb * steps / r, "vehicle_s_per_s": gb * steps * sim.dt / r}


def rollout_throughput(sim: rollout.Simulator, batches: Sequence[int], steps: int = 2000,
                       repeat: int = 2, devices: Sequence[jax.Device] | None = None,
                       progress: Callable[[str], None] | None = None) -> dict:
    """Rollout throughput vs batch (suite ``rollout``). Returns {"table": [rows], "dt", "dtype",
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


def scaling(vehicle: Vehicle, batches: Sequence[int] = (1, 4, 16, 64), steps: int = 1000,
            elements: Sequence[int] = (), step_list: Sequence[int] = (),
            device_counts: Sequence[int] = (), batch: int = 64, repeat: int = 2,
            devices: Sequence[jax.Device] | None = None, rollout_rows: Sequence[dict] | None = None,
            progress: Callable[[str], None] | None = None) -> dict:
    """Cost curves of the forward rollout (suite ``scaling``): run time vs batch (or the rows
    of suite ``rollout``), vs elements per blade (``rotors.all.n_elements=N``, the simulator
    rebuilt), vs simulated time (steps) and vs device count (sharded over the first k
    devices).
    Each curve: rows with the x value, run_s, compile_s and run_s per simulated
    vehicle-second; ``slope`` the log-log least-squares slope of run_s (1 = linear)."""
    devs = list(jax.local_devices()[:1] if devices is None else devices)
    sim = rollout.make_simulator(vehicle)

    def curve(xname: str, xs: list[int], rowf: Callable[[int], dict]) -> dict:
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
        def by_el(ne: int) -> dict:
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


def with_elements(vehicle: Vehicle, n: int) -> Vehicle:
    """The vehicle with ``--set rotors.all.n_elements=n`` applied (validated, rebuilt)."""
    d = config.apply_overrides(config.to_dict(vehicle), [f"rotors.all.n_elements={int(n)}"])
    return config.vehicle_from_dict(d)
