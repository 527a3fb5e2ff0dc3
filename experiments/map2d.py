"""A 2-D stability map with its timing: Gamera rotor dihedral x carrier offset (or spacing).

The thesis's fig. 4.14 set-up (Gamera, 50 s from rest, initial roll 5 deg, no ground) on an
n x n factorial grid of rotor dihedral (all rotors) and a second parameter: the carrier's
vertical offset from the hub plane (default) or the rotor spacing. Per cell: the identified
spectral radius (N4SID order 3), status and figures of merit; ``--floquet`` adds the exact
multipliers (a GPU job at n >= 32). The sweep is chunked, sharded over every local device
(on CPU: one host device per core) and resumable (re-run the same command to continue).

Writes to --out: the sweep store, ``stability_map.png`` (+ ``stability_map_floquet.png``),
``thumbnails.png``, and ``map2d.json`` (grid, timing: wall, compile, cells/s, steps/s, the
device; ranges and stable fraction).

    python experiments/map2d.py --n 32 --out runs/map2d [--second rotor_spacing_m]
    python experiments/map2d.py --smoke --out /tmp/map2d
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

SECOND = {"carrier_z_m": (-1.0, 1.0), "rotor_spacing_m": (7.5, 12.0)}


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/map2d")
    p.add_argument("--n", type=int, default=32, help="points per axis (n x n cells)")
    p.add_argument("--dihedral", type=float, nargs=2, default=(-5.0, 5.0), metavar=("LO", "HI"))
    p.add_argument("--second", choices=list(SECOND), default="carrier_z_m")
    p.add_argument("--range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="range of the second parameter (default: -1..1 m / 7.5..12 m)")
    p.add_argument("--preset", default="gamera")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    p.add_argument("--floquet", action="store_true", help="exact multipliers too (slow on CPU)")
    p.add_argument("--thumbs", type=int, default=100,
                   help="samples of the stored thumbnail responses per cell (0: none; a "
                        "256 x 256 map holds 300 MB of them at 100)")
    p.add_argument("--batch", type=int, default=None, help="cells per device")
    p.add_argument("--host-devices", type=int, default=None, help="CPU devices (default: cores)")
    p.add_argument("--smoke", action="store_true", help="4 x 4 cells, 14 s runs at dt 0.01")
    a = p.parse_args(argv)
    if a.smoke:
        a.n = 4
        a.set = [*a.set, "sim.duration=14", "sim.dt=0.01"]
    return a


def main(argv=None) -> int:
    args = parse(argv)
    from hphjax.model.api import configure

    configure(True, host_devices=args.host_devices or None)  # None: one device per core

    from hphjax import ProgressBar, sweep
    from hphjax.io import plots_sweep
    from hphjax.vehicle import config

    sets = ["ground.enabled=false", "initial.roll_deg=5", *args.set]
    v = config.load_vehicle(preset=args.preset, overrides=sets)
    lo2, hi2 = args.range or SECOND[args.second]
    grid = sweep.make_grid([f"dihedral_deg={args.dihedral[0]}:{args.dihedral[1]}:{args.n}",
                            f"{args.second}={lo2}:{hi2}:{args.n}"])
    an = sweep.Analysis(floquet=sweep.FloquetOptions() if args.floquet else None,
                        thumb_samples=args.thumbs)
    out = Path(args.out)
    t0 = time.perf_counter()
    res = sweep.run_sweep(v, grid, out, an, batch=args.batch, resume=True, progress=ProgressBar(),
                          run_meta={"experiment": "map2d", "overrides": sets})
    wall = time.perf_counter() - t0
    figs = plots_sweep.plot_sweep(out, res.arrays, res.meta)
    a, tm = res.arrays, res.meta["timing"]
    steps = v.n_steps
    rho = a["rho_id"]
    report = {
        "grid": res.meta["grid"], "vehicle": v.name, "overrides": sets,
        "n_cells": grid.n_cells, "steps_per_cell": steps, "floquet": args.floquet,
        "device": tm.get("device"), "local_devices": tm.get("local_devices"),
        "batch_per_device": res.meta["batch"], "chunk_size": res.meta["chunk_size"],
        "wall_s": wall, "sweep_wall_s": tm.get("wall_s"),
        "first_chunk_s_incl_compile": tm.get("first_chunk_s_incl_compile"),
        "cells_computed": tm.get("cells_computed"), "cells_per_s": tm.get("cells_per_s"),
        "sim_steps_per_s": (tm["cells_per_s"] * steps) if tm.get("cells_per_s") else None,
        "resumed": tm.get("resumed"),
        "status": res.meta["status_counts"],
        "rho_id_range": [float(np.nanmin(rho)), float(np.nanmax(rho))],
        "stable_fraction_identified": float(np.mean(a["stable_id"])),
        "figures": [str(f) for f in figs],
    }
    if args.floquet:
        report["rho_fl_range"] = [float(np.nanmin(a["rho_fl"])), float(np.nanmax(a["rho_fl"]))]
        report["stable_fraction_floquet"] = float(np.mean(a["floquet_verdict"] == 0))
    from hphjax.io.results import write_json

    write_json(out / "map2d.json", report)
    print(json.dumps({k: report[k] for k in ("n_cells", "device", "local_devices", "wall_s",
                                             "cells_per_s", "sim_steps_per_s", "status",
                                             "rho_id_range")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
