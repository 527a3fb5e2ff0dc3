"""``hphjax.model.hover``: the hover equilibrium of a vehicle (`hphjax.trim`), per rotor thrust,
torque, power, CT, CP, FM and kG; the lift/weight curve over the free variable."""

from __future__ import annotations

import time

from hphjax.cli import EXIT_NO_TRIM, Outcome, add_vehicle_args, load_vehicle, progress, setup_jax
from hphjax.vehicle.errors import ConfigError


def register(sub) -> None:
    s = sub.add_parser("trim", help="hover equilibrium: free height, collective or rpm")
    add_vehicle_args(s)
    s.add_argument("--free", default=None, choices=("height", "collective", "rpm", "none"),
                   help="the unknown (default: height; none for a fixed carrier): "
                        "collective and rpm keep the design's height (--height)")
    s.add_argument("--height", type=float, default=None,
                   help="m, hub-plane height above the ground for --free collective | rpm "
                        "(default: the vehicle's initial.height)")
    s.add_argument("--out", default="runs/trim", help="output folder")
    s.set_defaults(func=cmd_trim)


def cmd_trim(args) -> dict:
    from hphjax.io import results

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
    import jax

    from hphjax.io import plots
    from hphjax.model import hover as trim
    from hphjax.model import rollout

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
