"""``hphjax.model.hover``: the hover equilibrium of a vehicle (`hphjax.trim`), per rotor thrust,
torque, power, CT, CP, FM and kG; the lift/weight curve over the free variable."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import jax

from hphjax.cli.compute import setup_jax
from hphjax.cli.options import EXIT_NO_TRIM, Outcome, load_vehicle, progress
from hphjax.io import plots, results
from hphjax.model import hover as trim
from hphjax.model import rollout
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse


def cmd_trim(args: argparse.Namespace) -> dict:
    if args.height is not None:
        args.set = [*args.set, f"initial.height={args.height}"]
    v = load_vehicle(args)
    free = args.free or ("height" if not v.carrier.fixed else "none")
    if free == "height" and args.height is not None:
        raise ConfigError("--height is invalid with --free height (the height is the "
                          "unknown): allowed with --free collective | rpm")
    if v.carrier.fixed and free != "none":
        raise ConfigError(f"--free={free} is invalid for a fixed carrier (test stand): "
                          "allowed none")
    setup_jax(not args.float32)
    out_dir = results.check_out_dir(args.out)
    sim = rollout.make_simulator(v)
    progress(f"{v.name}: trimming ({free} free), compiling ...")
    t0 = time.perf_counter()
    tr = jax.device_get(jax.jit(lambda d: trim.trim(sim, d, free))(sim.default_design()))
    res = tr.to_dict()
    res.update(vehicle=v.name, seconds=time.perf_counter() - t0)
    progress(f"{res['message']} ({res['seconds']:.1f} s)")
    files = [str(plots.trim_curve(res, out_dir / "trim.png", f"{v.name}\n{res['message']}")),
             str(out_dir / "trim.json")]
    results.write_json(out_dir / "trim.json", res, indent=2)
    res["files"] = files
    if not res["ok"]:  # computed: the result and its files stand, the exit status says so
        raise Outcome(EXIT_NO_TRIM, res["message"], res)
    return res
