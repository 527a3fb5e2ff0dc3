"""`run_suite`: the named suites (`hphjax_bench.SUITES`) on one vehicle, one dict of every
number (JSON-able): what ``hphjax bench`` runs."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from hphjax.model import rollout
from hphjax_bench import SUITES
from hphjax_bench.grad import grad_cost
from hphjax_bench.map_stages import map_stages
from hphjax_bench.op_profile import step_profile
from hphjax_bench.peers import peers
from hphjax_bench.throughput import rollout_throughput, scaling
from hphjax_bench.timing import device_info

if TYPE_CHECKING:
    import jax

    from hphjax.sweep import Analysis
    from hphjax.vehicle.schema import Vehicle


def run_suite(vehicle: Vehicle, suites: Sequence[str] = ("rollout",), *,
              batches: Sequence[int] = (1, 64, 256), steps: int = 2000, repeat: int = 2,
              devices: Sequence[jax.Device] | None = None, peer_batch: int = 64,
              naive_steps: int | None = None, check_steps: int = 200,
              map_grid: Sequence[str] = ("dihedral_deg=-5:5:4",),
              map_analysis: Analysis | None = None, map_batch: int | None = None,
              map_id_forms: Sequence[str] | None = None, grad_cells: int = 2,
              grad_params: str = "dihedral_deg", grad_newton: int = 8,
              grad_steps: int | None = None, elements: Sequence[int] = (),
              step_list: Sequence[int] = (), device_counts: Sequence[int] = (),
              scale_batch: int = 64, map_vehicle: Vehicle | None = None,
              map_end_to_end: bool = True,
              profile_batch: int = 32, progress: Callable[[str], None] | None = None) -> dict:
    """Run the named suites on one vehicle; one dict of every number (JSON-able).

    ``map_vehicle``: the vehicle of the map and gradient suites (default ``vehicle``;
    e.g. with ground contact off, as the thesis maps)."""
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
